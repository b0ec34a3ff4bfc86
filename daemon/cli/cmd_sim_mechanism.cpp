// CLI commands of this group (see commands.h). Commands are added as their libraries land.
#include "daemon/cli/commands.h"

namespace metabench::cli {

void registerSimMechanismCommands(CLI::App& sim, Context& ctx) {
  (void)sim;
  (void)ctx;
}

}  // namespace metabench::cli
