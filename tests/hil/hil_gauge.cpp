// Hardware harness: opens the force gauge of a bench config, tares, and prints readings with their rate.
// Usage: hil_gauge BENCH.toml [ROLE=gauge] [COUNT=50]. Not run by ctest.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "config/bench_config.h"
#include "drivers/registry.h"
#include "sim/clock.h"

using namespace metabench;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s BENCH.toml [ROLE] [COUNT]\n", argv[0]);
    return 2;
  }
  std::string role = argc > 2 ? argv[2] : "gauge";
  int count = argc > 3 ? std::atoi(argv[3]) : 50;
  try {
    auto bench = config::loadBenchConfig(argv[1]);
    auto it = bench.devices.find(role);
    if (it == bench.devices.end())
      throw std::runtime_error("no device '" + role + "' in " + std::string(argv[1]));
    sim::RealClock clock;
    auto device = drivers::createDevice(it->second, {clock, nullptr});
    auto* gauge = dynamic_cast<drivers::ForceGauge*>(device.get());
    if (!gauge) throw std::runtime_error(role + " is not a force gauge");
    gauge->open();
    std::printf("opened %s (%s), capacity %.3f N\n", role.c_str(), gauge->driver().c_str(),
                gauge->capacityN());
    if (auto s = gauge->tare(); !s) std::printf("tare failed: %s\n", s.error().describe().c_str());
    int ok = 0, failed = 0;
    double t0 = clock.now_s();
    for (int i = 0; i < count; ++i) {
      auto r = gauge->read();
      if (r) {
        ++ok;
        std::printf("%8.4f s  %10.4f N%s\n", r.value().t.mono_s - t0, r.value().force_n,
                    r.value().overload ? "  OVERLOAD" : "");
      } else {
        ++failed;
        std::printf("error: %s\n", r.error().describe().c_str());
      }
    }
    double dt = clock.now_s() - t0;
    std::printf("%d readings, %d errors, %.1f readings/s\n", ok, failed, ok / (dt > 0 ? dt : 1));
    gauge->close();
    return failed == 0 ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hil_gauge: %s\n", e.what());
    return 1;
  }
}
