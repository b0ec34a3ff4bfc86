// CLI commands that talk to metabenchd.
#include "daemon/cli/commands.h"

namespace metabench::cli {

void registerDaemonCommands(CLI::App& app, Context& ctx) {
  (void)app;
  (void)ctx;
}

}  // namespace metabench::cli
