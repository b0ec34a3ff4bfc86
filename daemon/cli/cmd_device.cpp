// CLI commands of this group (see commands.h). Commands are added as their libraries land.
#include "daemon/cli/commands.h"

namespace metabench::cli {

void registerDeviceCommands(CLI::App& app, Context& ctx) {
  (void)app;
  (void)ctx;
}

}  // namespace metabench::cli
