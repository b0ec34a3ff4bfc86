// The `metabench` command line: shared context and the registration function of each command group.
#pragma once

#include <string>

#include <CLI/CLI.hpp>

namespace metabench::cli {

// Options every command shares. Filled by main() before a command's callback runs.
struct Context {
  std::string server;      // daemon URL, from --server or METABENCH_SERVER
  std::string token_file;  // bearer token file, from --token-file or METABENCH_TOKEN_FILE
  bool json = false;       // --json: machine-readable output on stdout
  int exit_code = 0;       // set by a command's callback
};

// Each group adds its subcommands to `app` (or to `sim`, the `metabench sim ...` group).
void registerDaemonCommands(CLI::App& app, Context& ctx);  // status, specimen, run, runs, show, export, ...
void registerSimSpringCommands(CLI::App& sim, Context& ctx);     // sim spring
void registerSimFoldCommands(CLI::App& sim, Context& ctx);       // sim fold
void registerSimMechanismCommands(CLI::App& sim, Context& ctx);  // sim mechanism, sim mechanisms
void registerTrackCommands(CLI::App& app, Context& ctx);         // track
void registerDeviceCommands(CLI::App& app, Context& ctx);        // devices, device read|move|home
void registerMotionCommands(CLI::App& app, Context& ctx);        // jog, retract, home (through the daemon)
void registerImportCommands(CLI::App& app, Context& ctx);        // import (recordings made elsewhere)
void registerCalibrationCommands(CLI::App& app, Context& ctx);   // calibrate, calibration, repredict
void registerLabCommands(CLI::App& app, Context& ctx);           // lab init|migrate|runs|status|push
void registerSpecimenEditCommands(CLI::App& specimen, Context& ctx);  // specimen edit|relabel
void registerDashboardCommands(CLI::App& app, Context& ctx);          // dashboard (a login link)
void registerInstrumentCommands(CLI::App& app, Context& ctx);         // instrument cert add|list

}  // namespace metabench::cli
