// `metabench jog`, `retract`, `home`: supervised recovery motion through the daemon (and so through its
// safety supervisor), for getting a stage off a specimen after a trip or positioning it between runs.
#include <iomanip>
#include <iostream>

#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"

namespace metabench::cli {

namespace {

void report(const Context& ctx, const nlohmann::json& out) {
  if (ctx.json) {
    std::cout << out.dump(2) << std::endl;
    return;
  }
  std::cout << out["operation"].get<std::string>() << ": stage at " << std::fixed << std::setprecision(3)
            << out["position_mm"].get<double>() << " mm, force " << out["force_n"].get<double>() << " N"
            << (out["overload"].get<bool>() ? " (overload)" : "") << "\n";
}

// Long enough for the longest recovery move the daemon accepts at the slowest sensible speed.
constexpr double kMotionTimeoutS = 600;

}  // namespace

void registerMotionCommands(CLI::App& app, Context& ctx) {
  static double jog_distance = 0, jog_speed = 0, retract_distance = 5, retract_speed = 0;

  auto* jog = app.add_subcommand(
      "jog",
      "move the stage by DISTANCE_MM (signed), slowly, through the safety supervisor; while a "
      "specimen is loaded only moves that unload it are allowed");
  jog->add_option("distance_mm", jog_distance, "signed distance in mm (negative: down the axis)")->required();
  jog->add_option("--speed", jog_speed, "mm/s (default and maximum: [safety] jog_speed_mm_s)");
  jog->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  jog->callback([&ctx] {
    guarded(ctx, [&] {
      nlohmann::json body{{"distance_mm", jog_distance}};
      if (jog_speed > 0) body["speed_mm_s"] = jog_speed;
      report(ctx, Client(ctx).post("/jog", body, kMotionTimeoutS));
    });
  });

  auto* retract = app.add_subcommand(
      "retract", "move the stage off the specimen (the direction that unloads it) by --distance mm");
  retract->add_option("--distance", retract_distance, "mm (default 5; clipped to the travel)");
  retract->add_option("--speed", retract_speed, "mm/s (default and maximum: [safety] jog_speed_mm_s)");
  retract->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  retract->callback([&ctx] {
    guarded(ctx, [&] {
      nlohmann::json body{{"distance_mm", retract_distance}};
      if (retract_speed > 0) body["speed_mm_s"] = retract_speed;
      report(ctx, Client(ctx).post("/retract", body, kMotionTimeoutS));
    });
  });

  auto* home =
      app.add_subcommand("home", "seek the stage's home reference (refused while a specimen is loaded)");
  home->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  home->callback([&ctx] {
    guarded(ctx, [&] { report(ctx, Client(ctx).post("/home", nlohmann::json::object(), kMotionTimeoutS)); });
  });
}

}  // namespace metabench::cli
