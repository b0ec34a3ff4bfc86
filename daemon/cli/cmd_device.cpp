// `metabench device read|move|home`: bring-up tools that drive one instrument directly through its driver,
// without the daemon. Motion is checked against travel and speed before anything is sent, and the stage is
// stopped on Ctrl-C or any error.
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "config/error.h"
#include "config/section.h"
#include "daemon/cli/commands.h"
#include "drivers/motion/arrival.h"
#include "drivers/registry.h"
#include "sim/clock.h"
#if defined(METABENCH_WITH_MODBUS)
#include "drivers/oriental_az/az_stage.h"
#endif

namespace metabench::cli {
namespace {

std::atomic<bool> g_interrupted{false};

extern "C" void onInterrupt(int) {
  g_interrupted.store(true);
}

// Ctrl-C / SIGTERM set a flag the motion loops watch (they stop the stage); restored on scope exit.
class InterruptGuard {
 public:
  InterruptGuard() {
    g_interrupted = false;
    struct sigaction sa {};
    sa.sa_handler = onInterrupt;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int_);
    sigaction(SIGTERM, &sa, &old_term_);
  }
  ~InterruptGuard() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  struct sigaction old_int_ {};
  struct sigaction old_term_ {};
};

struct DeviceArgs {
  std::string driver;
  std::string port;
  std::string address;
  int baud = 0;
  int unit = -1;
  std::vector<std::string> set;  // extra driver options, key=value
  double steps_per_mm = 0;
  double min_mm = NAN, max_mm = NAN, max_speed_mm_s = NAN;
};

void addDeviceOptions(CLI::App& cmd, DeviceArgs& a, Context& ctx) {
  cmd.add_option("--driver", a.driver,
                 "registry name: mark10, imada, modbus-indicator, phidget-bridge, zaber, grbl, "
                 "oriental-az, ...")
      ->required();
  cmd.add_option("--port", a.port, "serial port (/dev/ttyUSB0, /dev/serial/by-id/..., a pty)");
  cmd.add_option("--address", a.address, "HOST:PORT of a Modbus TCP device or gateway");
  cmd.add_option("--baud", a.baud, "baud rate (default: the driver's)");
  cmd.add_option("--unit", a.unit, "Modbus unit id, or the Zaber device address");
  cmd.add_option("--set", a.set,
                 "extra driver option KEY=VALUE (repeatable), e.g. --set mm_per_step=0.000047625")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  cmd.add_flag("--json", ctx.json, "machine-readable JSON on stdout");
}

void addStageLimits(CLI::App& cmd, DeviceArgs& a) {
  cmd.add_option("--steps-per-mm", a.steps_per_mm, "motor steps per mm (oriental-az)");
  cmd.add_option("--min-mm", a.min_mm, "travel lower limit in mm (default: the driver's)");
  cmd.add_option("--max-mm", a.max_mm, "travel upper limit in mm (default: the driver's)");
  cmd.add_option("--max-speed-mm-s", a.max_speed_mm_s, "speed limit in mm/s (default: the driver's)");
}

config::Value parseValue(const std::string& text) {
  config::Value v;
  if (text == "true" || text == "false") {
    v.data = text == "true";
    return v;
  }
  try {
    std::size_t used = 0;
    long long i = std::stoll(text, &used);
    if (used == text.size()) {
      v.data = static_cast<std::int64_t>(i);
      return v;
    }
    double d = std::stod(text, &used);
    if (used == text.size()) {
      v.data = d;
      return v;
    }
  } catch (const std::exception&) {
  }
  v.data = text;
  return v;
}

// The driver's options as a config table, exactly as if they came from a bench config.
std::shared_ptr<config::Section> optionsFrom(const DeviceArgs& a) {
  auto s = std::make_shared<config::Section>("command line", "device", 0);
  auto put = [&](const std::string& key, config::Value v) { s->set(key, std::move(v)); };
  if (!a.port.empty()) put("port", config::Value{a.port, 0});
  if (!a.address.empty()) put("address", config::Value{a.address, 0});
  if (a.baud > 0) put("baud", config::Value{static_cast<std::int64_t>(a.baud), 0});
  if (a.unit >= 0)
    put(a.driver == "zaber" ? "device" : "unit", config::Value{static_cast<std::int64_t>(a.unit), 0});
  if (a.steps_per_mm > 0) put("steps_per_mm", config::Value{a.steps_per_mm, 0});
  if (!std::isnan(a.min_mm)) put("min_mm", config::Value{a.min_mm, 0});
  if (!std::isnan(a.max_mm)) put("max_mm", config::Value{a.max_mm, 0});
  if (!std::isnan(a.max_speed_mm_s)) put("max_speed_mm_s", config::Value{a.max_speed_mm_s, 0});
  for (const auto& kv : a.set) {
    auto eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      throw std::runtime_error("--set expects KEY=VALUE, got '" + kv + "'");
    put(kv.substr(0, eq), parseValue(kv.substr(eq + 1)));
  }
  return s;
}

std::unique_ptr<drivers::Device> build(const DeviceArgs& a, drivers::DeviceKind kind, sim::Clock& clock) {
  const drivers::DriverEntry* entry = drivers::findDriver(a.driver);
  if (!entry) {
    std::string names;
    for (const auto& e : drivers::driverTable()) names += (names.empty() ? "" : ", ") + std::string(e.name);
    throw std::runtime_error("unknown driver '" + a.driver + "' (known: " + names + ")");
  }
  if (entry->kind != kind) {
    throw std::runtime_error(a.driver + " is a " + drivers::deviceKindName(entry->kind) +
                             ", this command needs a " + drivers::deviceKindName(kind));
  }
  auto options = optionsFrom(a);
  drivers::DriverContext dctx{clock, nullptr};
  auto device = entry->create("cli", *options, dctx);
  options->finish();  // an option the driver does not know is an error, not silently ignored
  return device;
}

// Closes the device on every exit path (a stage is stopped by close()).
struct Closer {
  drivers::Device* device;
  ~Closer() { device->close(); }
};

// Reports a failure in the chosen format and sets the exit code.
void fail(Context& ctx, const std::string& what, nlohmann::json extra = nlohmann::json::object()) {
  ctx.exit_code = 1;
  if (ctx.json) {
    extra["error"] = what;
    std::cout << extra.dump() << "\n";
  } else {
    std::cerr << "metabench device: " << what << "\n";
  }
}

void runRead(const DeviceArgs& a, int count, double rate_hz, Context& ctx) {
  sim::RealClock clock;
  auto device = build(a, drivers::DeviceKind::kForceGauge, clock);
  auto* gauge = static_cast<drivers::ForceGauge*>(device.get());
  InterruptGuard guard;
  gauge->open();
  Closer closer{gauge};
  nlohmann::json samples = nlohmann::json::array();
  double t0 = clock.now_s();
  for (int i = 0; i < count && !g_interrupted; ++i) {
    if (rate_hz > 0) clock.sleepUntil(t0 + i / rate_hz);
    auto r = gauge->read();
    if (!r) {
      fail(ctx,
           "reading " + std::to_string(i + 1) + " of " + std::to_string(count) + ": " + r.error().describe(),
           {{"samples", samples}});
      return;
    }
    double t_s = r.value().t.mono_s - t0;
    if (ctx.json) {
      samples.push_back({{"t_s", t_s}, {"force_n", r.value().force_n}});
    } else {
      std::printf("%10.4f s  %12.5f N%s\n", t_s, r.value().force_n, r.value().overload ? "  OVERLOAD" : "");
    }
  }
  if (g_interrupted) {
    fail(ctx, "interrupted", {{"samples", samples}});
    return;
  }
  if (ctx.json) std::cout << nlohmann::json{{"samples", samples}}.dump() << "\n";
}

nlohmann::json statusJson(const drivers::StageStatus& s) {
  return {{"position_mm", s.position_mm},
          {"moving", s.moving},
          {"homed", s.homed},
          {"alarm", s.alarm},
          {"alarm_text", s.alarm_text}};
}

void runMove(const DeviceArgs& a, double to_mm, double speed_mm_s, double timeout_s, Context& ctx) {
  sim::RealClock clock;
  auto device = build(a, drivers::DeviceKind::kLinearStage, clock);
  auto* stage = static_cast<drivers::LinearStage*>(device.get());
  // Checked before the port is even opened: nothing reaches the stage when the request is out of range.
  if (auto s = drivers::motion::checkMove(stage->travel(), to_mm, speed_mm_s); !s) {
    fail(ctx, s.error().describe());
    return;
  }
  InterruptGuard guard;
  stage->open();
  Closer closer{stage};
  double t0 = clock.now_s();
  auto start = stage->status();
  if (!start) {
    fail(ctx, "status: " + start.error().describe());
    return;
  }
  if (auto s = stage->moveTo(to_mm, speed_mm_s); !s) {
    stage->stop();
    fail(ctx, "move: " + s.error().describe());
    return;
  }
  drivers::motion::ArrivalOptions w;
  w.target_mm = to_mm;
  w.tolerance_mm = 0.01;
#if defined(METABENCH_WITH_MODBUS)
  auto* az = dynamic_cast<drivers::AzStage*>(stage);
  if (az) w.tolerance_mm = 2.0 / az->stepsPerMm();
#endif
  w.timeout_s = timeout_s > 0 ? timeout_s : std::abs(to_mm - start.value().position_mm) / speed_mm_s * 2 + 10;
  w.cancel = &g_interrupted;
  auto r = drivers::motion::waitForArrival(*stage, w, clock);  // stops the stage on error or Ctrl-C
  if (!r) {
    fail(ctx, r.error().describe());
    return;
  }
  bool in_position = true;
#if defined(METABENCH_WITH_MODBUS)
  if (az) {
    // The AZ reports positioning complete (IN-POS) separately from MOVE: wait for it.
    double deadline = clock.now_s() + 1.0;
    in_position = az->lastInPosition();
    while (!in_position && clock.now_s() < deadline && !g_interrupted) {
      clock.sleepFor(0.005);
      auto st = stage->status();
      if (!st) break;
      r = st;
      in_position = az->lastInPosition();
    }
    if (!in_position) {
      stage->stop();
      fail(ctx, "drive stopped at the target but never reported IN-POS");
      return;
    }
  }
#endif
  double elapsed = clock.now_s() - t0;
  if (ctx.json) {
    auto j = statusJson(r.value());
    j["target_mm"] = to_mm;
    j["speed_mm_s"] = speed_mm_s;
    j["in_position"] = in_position;
    j["elapsed_s"] = elapsed;
    std::cout << j.dump() << "\n";
  } else {
    std::printf("arrived at %.4f mm (target %.4f mm) in %.3f s\n", r.value().position_mm, to_mm, elapsed);
  }
}

void runHome(const DeviceArgs& a, double timeout_s, Context& ctx) {
  sim::RealClock clock;
  auto device = build(a, drivers::DeviceKind::kLinearStage, clock);
  auto* stage = static_cast<drivers::LinearStage*>(device.get());
  InterruptGuard guard;
  stage->open();
  Closer closer{stage};
  if (auto s = stage->home(); !s) {
    stage->stop();
    fail(ctx, "home: " + s.error().describe());
    return;
  }
  drivers::motion::ArrivalOptions w;
  w.timeout_s = timeout_s;
  w.cancel = &g_interrupted;
  auto r = drivers::motion::waitForArrival(*stage, w, clock);
  if (!r) {
    fail(ctx, "homing: " + r.error().describe());
    return;
  }
  if (!r.value().homed) {
    stage->stop();
    fail(ctx, "stage is idle but does not report a home reference");
    return;
  }
  if (ctx.json) {
    std::cout << statusJson(r.value()).dump() << "\n";
  } else {
    std::printf("homed, at %.4f mm\n", r.value().position_mm);
  }
}

// Runs a command body; setup errors become a message and an exit code: 2 for a bad option or value (bad
// input, README "Command line"), 1 for anything else (the device cannot be opened, ...).
template <class F>
void guarded(Context& ctx, F body) {
  try {
    body();
  } catch (const config::ConfigError& e) {
    fail(ctx, e.what());
    ctx.exit_code = 2;
  } catch (const std::exception& e) {
    fail(ctx, e.what());
  }
}

}  // namespace

void registerDeviceCommands(CLI::App& app, Context& ctx) {
  auto* device = app.add_subcommand("device", "drive one instrument directly (bring-up, no daemon)");
  device->require_subcommand(1);

  auto read_args = std::make_shared<DeviceArgs>();
  auto count = std::make_shared<int>(10);
  auto rate = std::make_shared<double>(0);
  auto* read = device->add_subcommand("read", "read N force samples, in newtons");
  addDeviceOptions(*read, *read_args, ctx);
  read->add_option("--count", *count, "number of samples")->check(CLI::Range(1, 10000000));
  read->add_option("--rate", *rate, "samples per second (default: as fast as the gauge answers)")
      ->check(CLI::Range(0.0, 100000.0));
  read->callback(
      [&ctx, read_args, count, rate] { guarded(ctx, [&] { runRead(*read_args, *count, *rate, ctx); }); });

  auto move_args = std::make_shared<DeviceArgs>();
  auto to = std::make_shared<double>(0);
  auto speed = std::make_shared<double>(0);
  auto move_timeout = std::make_shared<double>(0);
  auto* move = device->add_subcommand("move", "absolute move with verified arrival");
  addDeviceOptions(*move, *move_args, ctx);
  addStageLimits(*move, *move_args);
  move->add_option("--to", *to, "target position in mm")->required();
  move->add_option("--speed", *speed, "speed in mm/s")->required();
  move->add_option("--timeout", *move_timeout, "arrival timeout in s (default: from distance and speed)");
  move->callback([&ctx, move_args, to, speed, move_timeout] {
    guarded(ctx, [&] { runMove(*move_args, *to, *speed, *move_timeout, ctx); });
  });

  auto home_args = std::make_shared<DeviceArgs>();
  auto home_timeout = std::make_shared<double>(120);
  auto* home = device->add_subcommand("home", "seek the home reference and wait until done");
  addDeviceOptions(*home, *home_args, ctx);
  addStageLimits(*home, *home_args);
  home->add_option("--timeout", *home_timeout, "homing timeout in s");
  home->callback(
      [&ctx, home_args, home_timeout] { guarded(ctx, [&] { runHome(*home_args, *home_timeout, ctx); }); });
}

}  // namespace metabench::cli
