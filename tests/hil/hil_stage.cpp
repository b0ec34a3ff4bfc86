// Hardware harness: homes the stage of a bench config, moves to three points inside its travel, verifies
// arrival, and measures how fast a stop takes effect. Usage: hil_stage BENCH.toml [ROLE=stage]. Not run by
// ctest. Keep the specimen space clear: the stage moves.
#include <cstdio>
#include <string>

#include "config/bench_config.h"
#include "drivers/motion/arrival.h"
#include "drivers/registry.h"
#include "sim/clock.h"

using namespace metabench;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s BENCH.toml [ROLE]\n", argv[0]);
    return 2;
  }
  std::string role = argc > 2 ? argv[2] : "stage";
  try {
    auto bench = config::loadBenchConfig(argv[1]);
    auto it = bench.devices.find(role);
    if (it == bench.devices.end()) throw std::runtime_error("no device '" + role + "'");
    sim::RealClock clock;
    auto device = drivers::createDevice(it->second, {clock, nullptr});
    auto* stage = dynamic_cast<drivers::LinearStage*>(device.get());
    if (!stage) throw std::runtime_error(role + " is not a linear stage");
    stage->open();
    auto limits = stage->travel();
    std::printf("opened %s (%s), travel [%.3f, %.3f] mm, max %.3f mm/s\n", role.c_str(),
                stage->driver().c_str(), limits.min_mm, limits.max_mm, limits.max_speed_mm_s);
    if (auto s = stage->home(); !s) throw std::runtime_error("home: " + s.error().describe());
    drivers::motion::ArrivalOptions home_wait;
    home_wait.timeout_s = 120;
    if (auto r = drivers::motion::waitForArrival(*stage, home_wait, clock); !r) {
      throw std::runtime_error("homing: " + r.error().describe());
    }
    double span = limits.max_mm - limits.min_mm;
    double speed = limits.max_speed_mm_s * 0.5;
    for (double f : {0.25, 0.5, 0.1}) {
      double target = limits.min_mm + f * span;
      if (auto s = stage->moveTo(target, speed); !s)
        throw std::runtime_error("move: " + s.error().describe());
      drivers::motion::ArrivalOptions w;
      w.target_mm = target;
      w.timeout_s = span / speed * 2 + 5;
      auto r = drivers::motion::waitForArrival(*stage, w, clock);
      if (!r) throw std::runtime_error("arrival: " + r.error().describe());
      std::printf("arrived at %.4f mm (target %.4f)\n", r.value().position_mm, target);
    }
    // Stop test: start a move, stop half-way, report where it came to rest.
    double target = limits.min_mm + 0.9 * span;
    if (auto s = stage->moveTo(target, speed); !s) throw std::runtime_error("move: " + s.error().describe());
    clock.sleepFor(span * 0.3 / speed);
    double t0 = clock.now_s();
    stage->stop();
    double t1 = clock.now_s();
    drivers::motion::ArrivalOptions idle;
    idle.timeout_s = 10;
    auto r = drivers::motion::waitForArrival(*stage, idle, clock);
    std::printf("stop sent in %.3f ms; at rest at %.4f mm\n", (t1 - t0) * 1e3,
                r ? r.value().position_mm : -1.0);
    stage->close();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hil_stage: %s\n", e.what());
    return 1;
  }
}
