// `metabench`: the command-line client of metabenchd, plus offline tools that call the libraries directly.
#include <cstdlib>
#include <iostream>

#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include "daemon/cli/commands.h"

int main(int argc, char** argv) {
  using metabench::cli::Context;
  // What the libraries log (a bench opened for a simulated calibration) goes to stderr, warnings and worse
  // only: stdout carries the command's output, which scripts parse.
  auto log = spdlog::stderr_logger_mt("metabench");
  log->set_level(spdlog::level::warn);
  spdlog::set_default_logger(log);
  Context ctx;
  if (const char* s = std::getenv("METABENCH_SERVER")) ctx.server = s;
  if (ctx.server.empty()) ctx.server = "http://127.0.0.1:18080";
  if (const char* t = std::getenv("METABENCH_TOKEN_FILE")) ctx.token_file = t;

  CLI::App app{"metabench: test-bench controller for 3D-printed metamaterial cells"};
  app.require_subcommand(1);
  app.fallthrough();  // --server, --token-file, --json also after the command: `metabench status --token-file
                      // F`
  app.set_help_all_flag("--help-all", "Show help for every command");
  app.add_option("--server", ctx.server, "daemon URL (default $METABENCH_SERVER or http://127.0.0.1:18080)");
  app.add_option("--token-file", ctx.token_file,
                 "bearer token file (default: the file the daemon names, then /var/lib/metabench/token)");
  app.add_flag("--json", ctx.json, "machine-readable JSON on stdout");

  auto* sim = app.add_subcommand("sim", "predictions without hardware");
  sim->require_subcommand(1);
  metabench::cli::registerDaemonCommands(app, ctx);
  metabench::cli::registerSpecimenEditCommands(*app.get_subcommand("specimen"), ctx);
  metabench::cli::registerSimSpringCommands(*sim, ctx);
  metabench::cli::registerSimFoldCommands(*sim, ctx);
  metabench::cli::registerImportCommands(app, ctx);
  metabench::cli::registerCalibrationCommands(app, ctx);
  metabench::cli::registerInstrumentCommands(app, ctx);
  metabench::cli::registerSimMechanismCommands(*sim, ctx);
  metabench::cli::registerTrackCommands(app, ctx);
  metabench::cli::registerDeviceCommands(app, ctx);
  metabench::cli::registerMotionCommands(app, ctx);
  metabench::cli::registerLabCommands(app, ctx);
  metabench::cli::registerDashboardCommands(app, ctx);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help prints and succeeds; any other parse error (unknown option, a value that is not a number, a
    // missing argument) is bad input: exit code 2 as the README says, not CLI11's own 100+ codes.
    int code = app.exit(e);
    return code == 0 ? 0 : 2;
  } catch (const std::exception& e) {
    std::cerr << "metabench: " << e.what() << "\n";
    return 1;
  }
  return ctx.exit_code;
}
