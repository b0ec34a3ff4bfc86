// Conformance suites: one TEST_P per contract (ForceGauge, LinearStage) over every implementation: the sim
// drivers, every driver on its emulator, and real hardware when METABENCH_HIL_CONFIG names a bench config
// (roles "gauge" and "stage"; skipped cleanly otherwise).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <functional>

#include "config/bench_config.h"
#include "drivers/motion/arrival.h"
#include "drivers/phidget_bridge/phidget_gauge.h"
#include "drivers/sim/sim_gauge.h"
#include "drivers/sim/sim_stage.h"
#include "sim/world.h"
#include "tests/drivers/emulators/fake_phidget.h"
#include "tests/drivers/emulators/grbl_emulator.h"
#include "tests/drivers/emulators/imada_emulator.h"
#include "tests/drivers/emulators/mark10_emulator.h"
#include "tests/drivers/emulators/zaber_emulator.h"
#include "tests/drivers/fixtures.h"
#if defined(METABENCH_WITH_MODBUS)
#include "tests/drivers/emulators/az_emulator.h"
#include "tests/drivers/emulators/indicator_emulator.h"
#endif

namespace metabench::testing {
namespace {

using drivers::DeviceState;
using drivers::Errc;

// A specimen that pushes back with a set force whenever it is touched (for a known load on the sim gauge).
class ConstantForceSpecimen final : public sim::SpecimenModel {
 public:
  explicit ConstantForceSpecimen(double f) : f_(f) {}
  double force(double d, double) override { return d > 0 ? f_ : 0; }
  double peekForce(double d, double) const override { return d > 0 ? f_ : 0; }
  void reset() override {}
  std::map<std::string, double> truth() const override { return {{"force_n", f_}}; }

 private:
  double f_;
};

// ---- Gauges ----
struct GaugeRig {
  virtual ~GaugeRig() = default;
  std::unique_ptr<drivers::ForceGauge> gauge;
  // Applies a known load, when the rig can (emulators, the sim); real hardware cannot.
  std::function<void(double)> set_load_n;
  double tolerance_n = 0.01;
};

struct GaugeCase {
  std::string name;
  std::function<std::unique_ptr<GaugeRig>()> make;
};

template <class Emu>
struct EmulatedGaugeRig : GaugeRig {
  sim::RealClock clock;
  std::unique_ptr<Emu> emu;
};

const char* hilConfig() {
  const char* p = std::getenv("METABENCH_HIL_CONFIG");
  return p && *p ? p : nullptr;
}

std::vector<GaugeCase> gaugeCases() {
  std::vector<GaugeCase> cases;
  cases.push_back({"sim", [] {
                     struct Rig : GaugeRig {
                       sim::SimClock clock;
                       sim::World world{clock, {.frame_compliance_mm_per_n = 0, .seed = 3}};
                     };
                     auto rig = std::make_unique<Rig>();
                     drivers::SimGaugeConfig c;
                     c.noise_n = 0;
                     c.capacity_n = 100;
                     rig->gauge = std::make_unique<drivers::SimGauge>("gauge", c, rig->world);
                     auto* w = &rig->world;
                     rig->set_load_n = [w](double f) {
                       w->mount(std::make_shared<ConstantForceSpecimen>(f), -1.0);
                     };
                     rig->set_load_n(0);
                     rig->tolerance_n = 0.001;
                     return std::unique_ptr<GaugeRig>(std::move(rig));
                   }});
  cases.push_back({"mark10", [] {
                     auto rig = std::make_unique<EmulatedGaugeRig<Mark10Emulator>>();
                     rig->emu = std::make_unique<Mark10Emulator>(drivers::mark10::Unit::kLbf);
                     rig->gauge = makeDevice<drivers::ForceGauge>(
                         "mark10", "port = " + quoted(rig->emu->path()), rig->clock);
                     auto* e = rig->emu.get();
                     rig->set_load_n = [e](double f) { e->setForceN(f); };
                     rig->tolerance_n = 0.001;
                     return std::unique_ptr<GaugeRig>(std::move(rig));
                   }});
  cases.push_back({"imada", [] {
                     auto rig = std::make_unique<EmulatedGaugeRig<ImadaEmulator>>();
                     rig->emu = std::make_unique<ImadaEmulator>();
                     rig->gauge = makeDevice<drivers::ForceGauge>(
                         "imada", "port = " + quoted(rig->emu->path()), rig->clock);
                     auto* e = rig->emu.get();
                     rig->set_load_n = [e](double f) { e->setForceN(f); };
                     rig->tolerance_n = 0.006;
                     return std::unique_ptr<GaugeRig>(std::move(rig));
                   }});
#if defined(METABENCH_WITH_MODBUS)
  cases.push_back({"modbus-indicator", [] {
                     auto rig = std::make_unique<EmulatedGaugeRig<IndicatorEmulator>>();
                     rig->emu = std::make_unique<IndicatorEmulator>(true, 1000.0);
                     rig->gauge = makeDevice<drivers::ForceGauge>(
                         "modbus-indicator",
                         "address = " + quoted(rig->emu->server().address()) +
                             "\nmap = \"laumas-w100\"\nnewtons_per_count = 0.001\n",
                         rig->clock);
                     auto* e = rig->emu.get();
                     rig->set_load_n = [e](double f) { e->setForceN(f); };
                     rig->tolerance_n = 0.0011;
                     return std::unique_ptr<GaugeRig>(std::move(rig));
                   }});
#endif
  cases.push_back({"phidget-bridge", [] {
                     struct Rig : GaugeRig {
                       sim::RealClock clock;
                       std::shared_ptr<PhidgetDeviceState> state = std::make_shared<PhidgetDeviceState>();
                     };
                     auto rig = std::make_unique<Rig>();
                     drivers::PhidgetBridgeConfig c;
                     c.gain = 128;
                     c.newtons_per_v_per_v = 50.0 / 0.002;
                     c.capacity_n = 50;
                     auto s = rig->state;
                     rig->gauge = std::make_unique<drivers::PhidgetBridgeGauge>(
                         "gauge", c, rig->clock, [s] { return std::make_unique<FakePhidgetChannel>(s); });
                     rig->set_load_n = [s](double f) {
                       std::lock_guard lock(s->mutex);
                       s->v_per_v = f / (50.0 / 0.002);
                     };
                     rig->tolerance_n = 0.001;
                     return std::unique_ptr<GaugeRig>(std::move(rig));
                   }});
  cases.push_back({"hardware", []() -> std::unique_ptr<GaugeRig> {
                     const char* path = hilConfig();
                     if (!path) return nullptr;
                     struct Rig : GaugeRig {
                       sim::RealClock clock;
                       std::unique_ptr<drivers::Device> device;
                     };
                     auto rig = std::make_unique<Rig>();
                     auto bench = config::loadBenchConfig(path);
                     auto it = bench.devices.find("gauge");
                     if (it == bench.devices.end()) return nullptr;
                     auto device = drivers::createDevice(it->second, {rig->clock, nullptr});
                     rig->gauge.reset(dynamic_cast<drivers::ForceGauge*>(device.release()));
                     rig->tolerance_n = 0;
                     return std::unique_ptr<GaugeRig>(std::move(rig));
                   }});
  return cases;
}

class GaugeConformance : public ::testing::TestWithParam<GaugeCase> {
 protected:
  void SetUp() override {
    rig = GetParam().make();
    if (!rig || !rig->gauge) GTEST_SKIP() << "no such device here (set METABENCH_HIL_CONFIG for hardware)";
  }
  drivers::ForceGauge& g() { return *rig->gauge; }
  std::unique_ptr<GaugeRig> rig;
};

TEST_P(GaugeConformance, RefusesCallsWhenNotOpen) {
  EXPECT_EQ(g().state(), DeviceState::kClosed);
  EXPECT_EQ(g().read().error().code, Errc::kNotReady);
  EXPECT_EQ(g().tare().error().code, Errc::kNotReady);
  EXPECT_GT(g().capacityN(), 0);
  EXPECT_GT(g().maxRateHz(), 0);
}

TEST_P(GaugeConformance, ReadsFiniteTimestampedSamples) {
  g().open();
  EXPECT_EQ(g().state(), DeviceState::kReady);
  double last_t = -1;
  for (int i = 0; i < 5; ++i) {
    auto r = g().read();
    ASSERT_TRUE(r) << r.error().describe();
    EXPECT_TRUE(std::isfinite(r.value().force_n));
    EXPECT_GE(r.value().t.mono_s, last_t);
    EXPECT_GT(r.value().t.wall_ms, 1600000000000LL);
    last_t = r.value().t.mono_s;
  }
}

TEST_P(GaugeConformance, ReportsAKnownLoadInNewtonsWithPolarity) {
  if (!rig->set_load_n) GTEST_SKIP() << "cannot apply a known load to this device";
  g().open();
  for (double f : {12.5, -7.25, 0.0}) {  // compression positive, tension negative
    rig->set_load_n(f);
    auto r = g().read();
    ASSERT_TRUE(r) << r.error().describe();
    EXPECT_NEAR(r.value().force_n, f, rig->tolerance_n) << "load " << f;
  }
}

TEST_P(GaugeConformance, TareZeroesThePresentLoad) {
  if (!rig->set_load_n) GTEST_SKIP() << "cannot apply a known load to this device";
  g().open();
  rig->set_load_n(3.0);
  ASSERT_TRUE(g().read());
  ASSERT_TRUE(g().tare());
  // Some gauges do not acknowledge the tare: the first readings may precede it. It must take within 0.5 s.
  bool zeroed = eventually([&] {
    auto r = g().read();
    return r && std::abs(r.value().force_n) <= rig->tolerance_n;
  });
  EXPECT_TRUE(zeroed);
  rig->set_load_n(4.0);
  auto r = g().read();
  ASSERT_TRUE(r);
  EXPECT_NEAR(r.value().force_n, 1.0, rig->tolerance_n);
}

TEST_P(GaugeConformance, LifecycleCloseReopenAndFaulted) {
  g().open();
  g().open();  // no-op from Ready
  g().close();
  EXPECT_EQ(g().state(), DeviceState::kClosed);
  EXPECT_EQ(g().read().error().code, Errc::kNotReady);
  g().open();
  ASSERT_TRUE(g().read());
  g().markFaulted({Errc::kIo, "test"});
  EXPECT_EQ(g().state(), DeviceState::kFaulted);
  EXPECT_EQ(g().read().error().code, Errc::kNotReady);
  EXPECT_THROW(g().open(), drivers::DeviceSetupError);
  g().close();
  g().open();
  EXPECT_TRUE(g().read());
}

INSTANTIATE_TEST_SUITE_P(AllGauges, GaugeConformance, ::testing::ValuesIn(gaugeCases()),
                         [](const auto& info) {
                           std::string n = info.param.name;
                           for (auto& c : n) c = std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
                           return n;
                         });

// ---- Stages ----
struct StageRig {
  virtual ~StageRig() = default;
  virtual sim::Clock& clock() = 0;
  std::unique_ptr<drivers::LinearStage> stage;
  double tolerance_mm = 0.002;
};

struct StageCase {
  std::string name;
  std::function<std::unique_ptr<StageRig>()> make;
};

template <class Emu>
struct EmulatedStageRig : StageRig {
  sim::Clock& clock() override { return real; }
  sim::RealClock real;
  std::unique_ptr<Emu> emu;
};

std::vector<StageCase> stageCases() {
  std::vector<StageCase> cases;
  cases.push_back({"sim", [] {
                     struct Rig : StageRig {
                       sim::Clock& clock() override { return sim_clock; }
                       sim::SimClock sim_clock;
                       sim::World world{sim_clock, {}};
                     };
                     auto rig = std::make_unique<Rig>();
                     drivers::SimStageConfig c;
                     c.max_mm = 25;
                     c.max_speed_mm_s = 200;
                     c.homed_at_start = false;
                     rig->stage = std::make_unique<drivers::SimStage>("stage", c, rig->world);
                     rig->tolerance_mm = 0.0002;
                     return std::unique_ptr<StageRig>(std::move(rig));
                   }});
  cases.push_back({"zaber", [] {
                     auto rig = std::make_unique<EmulatedStageRig<ZaberEmulator>>();
                     rig->emu = std::make_unique<ZaberEmulator>(1, 25000);
                     rig->stage = makeDevice<drivers::LinearStage>(
                         "zaber",
                         "port = " + quoted(rig->emu->path()) +
                             "\nmm_per_step = 0.001\nmax_mm = 25\nmax_speed_mm_s = 200\n",
                         rig->real);
                     return std::unique_ptr<StageRig>(std::move(rig));
                   }});
  cases.push_back({"grbl", [] {
                     auto rig = std::make_unique<EmulatedStageRig<GrblEmulator>>();
                     rig->emu = std::make_unique<GrblEmulator>(25, true);
                     rig->stage = makeDevice<drivers::LinearStage>(
                         "grbl",
                         "port = " + quoted(rig->emu->path()) + "\nmax_mm = 25\nmax_speed_mm_s = 200\n",
                         rig->real);
                     rig->tolerance_mm = 0.001;
                     return std::unique_ptr<StageRig>(std::move(rig));
                   }});
#if defined(METABENCH_WITH_MODBUS)
  for (bool tcp : {true, false}) {
    cases.push_back({tcp ? "oriental-az-tcp" : "oriental-az-rtu", [tcp] {
                       auto rig = std::make_unique<EmulatedStageRig<AzEmulator>>();
                       rig->emu = std::make_unique<AzEmulator>(tcp);
                       std::string where = tcp ? "address = " + quoted(rig->emu->server().address())
                                               : "port = " + quoted(rig->emu->server().path());
                       rig->stage = makeDevice<drivers::LinearStage>(
                           "oriental-az",
                           where + "\nsteps_per_mm = 1000\nmax_mm = 25\nmax_speed_mm_s = 200\n", rig->real);
                       return std::unique_ptr<StageRig>(std::move(rig));
                     }});
  }
#endif
  cases.push_back({"hardware", []() -> std::unique_ptr<StageRig> {
                     const char* path = hilConfig();
                     if (!path) return nullptr;
                     struct Rig : StageRig {
                       sim::Clock& clock() override { return real; }
                       sim::RealClock real;
                     };
                     auto rig = std::make_unique<Rig>();
                     auto bench = config::loadBenchConfig(path);
                     auto it = bench.devices.find("stage");
                     if (it == bench.devices.end()) return nullptr;
                     auto device = drivers::createDevice(it->second, {rig->real, nullptr});
                     rig->stage.reset(dynamic_cast<drivers::LinearStage*>(device.release()));
                     rig->tolerance_mm = 0.01;
                     return std::unique_ptr<StageRig>(std::move(rig));
                   }});
  return cases;
}

class StageConformance : public ::testing::TestWithParam<StageCase> {
 protected:
  void SetUp() override {
    rig = GetParam().make();
    if (!rig || !rig->stage) GTEST_SKIP() << "no such device here (set METABENCH_HIL_CONFIG for hardware)";
  }
  drivers::LinearStage& s() { return *rig->stage; }
  drivers::motion::ArrivalOptions at(double mm, double timeout_s = 5) {
    drivers::motion::ArrivalOptions o;
    o.target_mm = mm;
    o.tolerance_mm = rig->tolerance_mm;
    o.timeout_s = timeout_s;
    return o;
  }
  void homeAndWait() {
    ASSERT_TRUE(s().home());
    drivers::motion::ArrivalOptions o;
    o.timeout_s = 60;
    auto r = drivers::motion::waitForArrival(s(), o, rig->clock());
    ASSERT_TRUE(r) << r.error().describe();
    ASSERT_TRUE(r.value().homed);
  }
  std::unique_ptr<StageRig> rig;
};

TEST_P(StageConformance, RefusesCallsWhenNotOpenAndHasSaneLimits) {
  EXPECT_EQ(s().home().error().code, Errc::kNotReady);
  EXPECT_EQ(s().moveTo(1, 1).error().code, Errc::kNotReady);
  EXPECT_EQ(s().status().error().code, Errc::kNotReady);
  s().stop();  // always allowed, never throws
  auto t = s().travel();
  EXPECT_LT(t.min_mm, t.max_mm);
  EXPECT_GT(t.max_speed_mm_s, 0);
}

TEST_P(StageConformance, RefusesMovesOutsideTravelOrSpeed) {
  s().open();
  auto t = s().travel();
  double mid = (t.min_mm + t.max_mm) / 2;
  EXPECT_EQ(s().moveTo(t.max_mm + 0.1, t.max_speed_mm_s / 2).error().code, Errc::kOutOfRange);
  EXPECT_EQ(s().moveTo(t.min_mm - 0.1, t.max_speed_mm_s / 2).error().code, Errc::kOutOfRange);
  EXPECT_EQ(s().moveTo(mid, t.max_speed_mm_s * 1.01).error().code, Errc::kOutOfRange);
  EXPECT_EQ(s().moveTo(mid, 0).error().code, Errc::kOutOfRange);
  EXPECT_EQ(s().moveTo(NAN, 1).error().code, Errc::kOutOfRange);
  auto st = s().status();
  ASSERT_TRUE(st);
  EXPECT_FALSE(st.value().moving) << "a refused move must not start anything";
}

TEST_P(StageConformance, HomesAndArrivesAtTargets) {
  s().open();
  homeAndWait();
  auto t = s().travel();
  double speed = std::min(100.0, t.max_speed_mm_s);
  for (double f : {0.2, 0.05}) {
    double target = t.min_mm + f * (t.max_mm - t.min_mm);
    ASSERT_TRUE(s().moveTo(target, speed));
    auto r = drivers::motion::waitForArrival(s(), at(target), rig->clock());
    ASSERT_TRUE(r) << r.error().describe();
    EXPECT_NEAR(r.value().position_mm, target, rig->tolerance_mm);
    EXPECT_FALSE(r.value().moving);
    EXPECT_FALSE(r.value().alarm);
  }
}

TEST_P(StageConformance, StopBringsAMoveToRestShortOfItsTarget) {
  s().open();
  homeAndWait();
  auto t = s().travel();
  double target = t.min_mm + 0.9 * (t.max_mm - t.min_mm);
  double speed = std::min(50.0, t.max_speed_mm_s);
  ASSERT_TRUE(s().moveTo(target, speed));
  // Let it travel a little (a tenth of the way), then stop.
  double until = rig->clock().now_s() + 0.1 * (target - t.min_mm) / speed;
  while (rig->clock().now_s() < until) rig->clock().sleepFor(0.002);
  s().stop();
  drivers::motion::ArrivalOptions o;
  o.timeout_s = 5;
  auto r = drivers::motion::waitForArrival(s(), o, rig->clock());
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_FALSE(r.value().moving);
  EXPECT_LT(r.value().position_mm, target - 1.0);
  EXPECT_FALSE(r.value().alarm) << "a stop is not an alarm";
  // The stage accepts a new move after a stop.
  ASSERT_TRUE(s().moveTo(t.min_mm + 0.01 * (t.max_mm - t.min_mm), speed));
  auto back = drivers::motion::waitForArrival(s(), at(t.min_mm + 0.01 * (t.max_mm - t.min_mm)), rig->clock());
  EXPECT_TRUE(back) << back.error().describe();
}

TEST_P(StageConformance, LifecycleCloseReopen) {
  s().open();
  ASSERT_TRUE(s().status());
  s().close();
  EXPECT_EQ(s().state(), DeviceState::kClosed);
  EXPECT_EQ(s().status().error().code, Errc::kNotReady);
  s().open();
  EXPECT_TRUE(s().status());
  s().markFaulted({Errc::kIo, "test"});
  EXPECT_THROW(s().open(), drivers::DeviceSetupError);
  s().close();
  s().open();
  EXPECT_TRUE(s().status());
}

INSTANTIATE_TEST_SUITE_P(AllStages, StageConformance, ::testing::ValuesIn(stageCases()),
                         [](const auto& info) {
                           std::string n = info.param.name;
                           for (auto& c : n) c = std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
                           return n;
                         });

}  // namespace
}  // namespace metabench::testing
