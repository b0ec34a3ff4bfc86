// Long-running driver measurements against the emulators (not Google Benchmark: they run for wall time).
//   stream SECONDS [LINES_PER_S=250]: Mark-10 AOUT streaming; every line parsed in order, none lost;
//                                     reports lines/s, gaps and the driver's cost per line.
//   stop ITERATIONS: for every stage driver, the time from the stop() decision to the stop command
//                    arriving at the emulator, and how long stop() itself takes.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "drivers/grbl/grbl_stage.h"
#include "drivers/mark10/mark10_gauge.h"
#include "drivers/motion/arrival.h"
#include "drivers/zaber/zaber_stage.h"
#include "tests/drivers/emulators/grbl_emulator.h"
#include "tests/drivers/emulators/mark10_emulator.h"
#include "tests/drivers/emulators/zaber_emulator.h"
#include "tests/drivers/fixtures.h"
#if defined(METABENCH_WITH_MODBUS)
#include "drivers/oriental_az/az_stage.h"
#include "tests/drivers/emulators/az_emulator.h"
#endif

using namespace metabench;
using Steady = std::chrono::steady_clock;

namespace {

double threadCpuS() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + ts.tv_nsec * 1e-9;
}

int stream(double seconds, double lines_per_s) {
  sim::RealClock clock;
  metabench::testing::Mark10Emulator emu(drivers::mark10::Unit::kN);
  auto g = metabench::testing::makeDevice<drivers::Mark10Gauge>(
      "mark10", "port = " + metabench::testing::quoted(emu.path()), clock);
  g->open();
  emu.streamSequence(lines_per_s);
  if (auto s = g->startStreaming(250); !s) {
    std::fprintf(stderr, "%s\n", s.error().describe().c_str());
    return 1;
  }
  long expected = 0, gaps = 0, lost = 0, parsed = 0, errors = 0;
  double cpu0 = threadCpuS();
  auto t0 = Steady::now();
  auto end = t0 + std::chrono::duration<double>(seconds);
  while (Steady::now() < end) {
    auto r = g->read();
    if (!r) {
      ++errors;
      std::fprintf(stderr, "read error: %s\n", r.error().describe().c_str());
      continue;
    }
    long seq = std::lround(r.value().force_n);
    ++parsed;
    if (seq != expected % 1000000) {
      ++gaps;
      long diff = (seq - expected % 1000000 + 1000000) % 1000000;
      lost += diff;
      expected += diff;
    }
    ++expected;
  }
  double wall = std::chrono::duration<double>(Steady::now() - t0).count();
  double cpu = threadCpuS() - cpu0;
  (void)g->stopStreaming();
  std::printf("Mark-10 AOUT stream: %.1f s, emulator rate %.0f lines/s\n", wall, lines_per_s);
  std::printf("  lines parsed %ld (%.0f/s), gaps %ld, lines lost %ld, read errors %ld, rejected lines %ld\n",
              parsed, parsed / wall, gaps, lost, errors, g->rejectedLines());
  std::printf("  driver CPU per line (read + frame + parse + convert): %.2f us\n",
              cpu / std::max(1L, parsed) * 1e6);
  std::printf("  extrapolated to 600 s at this rate: %.0f lines\n", parsed / wall * 600);
  return lost == 0 && errors == 0 ? 0 : 1;
}

struct Stats {
  std::vector<double> arrive_us, call_us;
};

void report(const char* name, Stats& s) {
  if (s.arrive_us.empty()) {
    std::printf("  %-16s no stop arrived\n", name);
    return;
  }
  auto show = [](std::vector<double>& v) {
    std::sort(v.begin(), v.end());
    return std::make_tuple(v[v.size() / 2], v[std::min(v.size() - 1, v.size() * 99 / 100)], v.back());
  };
  auto [am, a99, ax] = show(s.arrive_us);
  auto [cm, c99, cx] = show(s.call_us);
  long under_1ms = std::count_if(s.arrive_us.begin(), s.arrive_us.end(), [](double us) { return us < 1000; });
  std::printf(
      "  %-16s stop() returns: median %6.1f us, p99 %7.1f, max %7.1f | command at the device: median %6.1f "
      "us,"
      " p99 %7.1f, max %7.1f | %ld/%zu under 1 ms\n",
      name, cm, c99, cx, am, a99, ax, under_1ms, s.arrive_us.size());
}

template <class Start, class Arrived>
Stats measureStops(int n, drivers::LinearStage& stage, sim::Clock& clock, Start start, Arrived arrived_at) {
  Stats s;
  for (int i = 0; i < n; ++i) {
    start();
    std::this_thread::sleep_for(std::chrono::milliseconds(3));  // let it be moving
    auto t0 = Steady::now();
    stage.stop();
    auto t1 = Steady::now();
    Steady::time_point at{};
    metabench::testing::eventually([&] { return (at = arrived_at(t0)) != Steady::time_point{}; }, 500);
    if (at == Steady::time_point{}) {
      std::fprintf(stderr, "stop %d never arrived\n", i);
      continue;
    }
    s.call_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    s.arrive_us.push_back(std::chrono::duration<double, std::micro>(at - t0).count());
    drivers::motion::ArrivalOptions idle;
    (void)drivers::motion::waitForArrival(stage, idle, clock);
  }
  return s;
}

int stops(int n) {
  sim::RealClock clock;
  std::printf("stop latency (decision = the stop() call; arrival = the emulator receiving the command):\n");
  {
    metabench::testing::ZaberEmulator emu(1, 1e6);
    emu.setHomed(true);
    auto s = metabench::testing::makeDevice<drivers::ZaberStage>(
        "zaber",
        "port = " + metabench::testing::quoted(emu.path()) +
            "\nmm_per_step = 0.001\nmax_mm = 1000\nmax_speed_mm_s = 100\n",
        clock);
    s->open();
    double target = 500;
    auto st = measureStops(
        n, *s, clock, [&] { (void)s->moveTo(target = target > 400 ? 100 : 900, 100); },
        [&](Steady::time_point t0) { return emu.receivedAt("stop", t0); });
    report("zaber", st);
  }
  {
    metabench::testing::GrblEmulator emu(1000, false);
    auto s = metabench::testing::makeDevice<drivers::GrblStage>(
        "grbl",
        "port = " + metabench::testing::quoted(emu.path()) +
            "\nmax_mm = 1000\nmax_speed_mm_s = 100\nhoming_required = false\n",
        clock);
    s->open();
    double target = 500;
    auto st = measureStops(
        n, *s, clock, [&] { (void)s->moveTo(target = target > 400 ? 100 : 900, 100); },
        [&](Steady::time_point t0) { return emu.receivedAt("\x85", t0); });
    report("grbl", st);
  }
#if defined(METABENCH_WITH_MODBUS)
  for (bool tcp : {true, false}) {
    metabench::testing::AzEmulator emu(tcp);
    std::string where = tcp ? "address = " + metabench::testing::quoted(emu.server().address())
                            : "port = " + metabench::testing::quoted(emu.server().path());
    auto s = metabench::testing::makeDevice<drivers::AzStage>(
        "oriental-az", where + "\nsteps_per_mm = 1000\nmax_mm = 1000\nmax_speed_mm_s = 100\n", clock);
    s->open();
    double target = 500;
    auto st = measureStops(
        n, *s, clock, [&] { (void)s->moveTo(target = target > 400 ? 100 : 900, 100); },
        [&](Steady::time_point t0) {
          auto t = emu.lastStopAt();
          return t >= t0 ? t : Steady::time_point{};
        });
    report(tcp ? "oriental-az tcp" : "oriental-az rtu", st);
  }
#endif
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string what = argc > 1 ? argv[1] : "";
  if (what == "stream")
    return stream(argc > 2 ? std::atof(argv[2]) : 10, argc > 3 ? std::atof(argv[3]) : 250);
  if (what == "stop") return stops(argc > 2 ? std::atoi(argv[2]) : 50);
  std::fprintf(stderr, "usage: %s stream SECONDS [LINES_PER_S] | stop ITERATIONS\n", argv[0]);
  return 2;
}
