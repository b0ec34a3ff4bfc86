// Force-gauge drivers against their emulators: units, polarity, tare, streaming, and every fault.
#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "drivers/imada/imada_gauge.h"
#include "drivers/mark10/mark10_gauge.h"
#include "drivers/phidget_bridge/phidget_gauge.h"
#include "tests/drivers/emulators/fake_phidget.h"
#include "tests/drivers/emulators/imada_emulator.h"
#include "tests/drivers/emulators/mark10_emulator.h"
#include "tests/drivers/fixtures.h"
#if defined(METABENCH_WITH_MODBUS)
#include "drivers/modbus_indicator/indicator_gauge.h"
#include "tests/drivers/emulators/indicator_emulator.h"
#endif

namespace metabench::testing {
namespace {

using drivers::Errc;
using drivers::mark10::Unit;

// Readings are quantised by the emulated display (3 decimals in the gauge's unit).
constexpr double kMark10Quantum = 0.0005 * 4.4482216152605;

std::unique_ptr<drivers::Mark10Gauge> mark10On(const std::string& path, sim::Clock& clock,
                                               const std::string& extra = "") {
  return makeDevice<drivers::Mark10Gauge>("mark10", "port = " + quoted(path) + "\ntimeout_ms = 250\n" + extra,
                                          clock);
}

TEST(Mark10, SwitchesAnyStartUnitToNewtonsAndReadsPolarity) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kLbf);
  emu.setForceN(-12.5);  // tension
  auto g = mark10On(emu.path(), clock);
  g->open();
  EXPECT_EQ(emu.unit(), Unit::kN);
  auto r = g->read();
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_NEAR(r.value().force_n, -12.5, 0.0005);
  emu.setForceN(30.0);
  r = g->read();
  ASSERT_TRUE(r);
  EXPECT_NEAR(r.value().force_n, 30.0, 0.0005);
  EXPECT_FALSE(r.value().overload);
  EXPECT_GT(r.value().t.mono_s, 0);
}

TEST(Mark10, ReportsItsSerialNumberWhenItKnowsRs) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  emu.setSerialNumber("5123456");
  auto g = mark10On(emu.path(), clock);
  g->setConfiguredSerial("FROM-CONFIG");
  EXPECT_EQ(g->serialNumber(), "FROM-CONFIG");  // until the gauge says otherwise
  g->setConfiguredSerial("");
  g->open();
  EXPECT_EQ(g->serialNumber(), "5123456");
  EXPECT_TRUE(g->read());  // the reply to RS is not taken for a reading, nor left behind

  Mark10Emulator old(Unit::kN);  // answers *10: the config's serial stands
  auto h = mark10On(old.path(), clock);
  h->setConfiguredSerial("M5-CONFIGURED");
  h->open();
  EXPECT_EQ(h->serialNumber(), "M5-CONFIGURED");
}

TEST(Mark10, AnotherInstrumentThanTheConfigNamesIsASetupError) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  emu.setSerialNumber("5123456");
  auto g = mark10On(emu.path(), clock);
  g->setConfiguredSerial("5000001");
  try {
    g->open();
    FAIL() << "opened a gauge whose serial is not the configured one";
  } catch (const drivers::DeviceSetupError& e) {
    EXPECT_NE(std::string(e.what()).find("5123456"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("5000001"), std::string::npos) << e.what();
  }
  EXPECT_EQ(g->state(), drivers::DeviceState::kClosed);
}

TEST(Mark10, ConvertsWhenTheGaugeIgnoresTheUnitCommand) {
  sim::RealClock clock;
  for (Unit u : {Unit::kLbf, Unit::kKgf, Unit::kOzf, Unit::kGf, Unit::kMn, Unit::kKn}) {
    Mark10Emulator emu(u);
    emu.ignoreUnitCommands(true);
    emu.setForceN(u == Unit::kMn ? 0.25 : 44.0);
    auto g = mark10On(emu.path(), clock);
    g->open();
    ASSERT_EQ(emu.unit(), u);
    auto r = g->read();
    ASSERT_TRUE(r) << r.error().describe();
    double expected = u == Unit::kMn ? 0.25 : 44.0;
    double quantum = 0.0005 * drivers::mark10::newtonsPer(u);
    EXPECT_NEAR(r.value().force_n, expected, quantum) << drivers::mark10::unitName(u);
  }
}

TEST(Mark10, UnknownUnitIsAProtocolError) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  auto g = mark10On(emu.path(), clock);
  g->open();
  emu.sendUnitText("kip");
  auto r = g->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kProtocol);
  EXPECT_NE(r.error().detail.find("kip"), std::string::npos);
  emu.sendUnitText("");
  EXPECT_TRUE(g->read());
}

TEST(Mark10, TareSendsZAndLaterReadingsAreRelative) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  emu.setForceN(5.0);
  auto g = mark10On(emu.path(), clock);
  g->open();
  ASSERT_TRUE(g->tare());
  // Z is not acknowledged: wait until the gauge has applied it before changing the load.
  ASSERT_TRUE(eventually([&] { return emu.tareN() != 0; }));
  emu.setForceN(7.0);
  auto r = g->read();
  ASSERT_TRUE(r);
  EXPECT_NEAR(r.value().force_n, 2.0, 0.0005);
  EXPECT_NEAR(emu.tareN(), 5.0, 1e-12);
}

TEST(Mark10, OverloadIsFlagged) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  emu.setForceN(-600);
  auto g = mark10On(emu.path(), clock, "capacity_n = 500\n");
  g->open();
  auto r = g->read();
  ASSERT_TRUE(r);
  EXPECT_TRUE(r.value().overload);
}

TEST(Mark10, NoReplyAtOpenIsASetupError) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  emu.faults().no_reply = true;
  auto g = mark10On(emu.path(), clock);
  EXPECT_THROW(g->open(), drivers::DeviceSetupError);
  EXPECT_EQ(g->state(), drivers::DeviceState::kClosed);
}

TEST(Mark10, FaultsGiveTypedErrorsAndTheGaugeRecovers) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  emu.setForceN(1.0);
  auto g = mark10On(emu.path(), clock);
  g->open();
  struct Case {
    const char* name;
    std::atomic<bool>* flag;
    Errc expected;
  };
  Case cases[] = {{"no reply", &emu.faults().no_reply, Errc::kTimeout},
                  {"garbage instead of the reply", &emu.faults().garbage_only, Errc::kProtocol},
                  {"partial line", &emu.faults().partial, Errc::kTimeout},
                  {"overlong line", &emu.faults().overlong, Errc::kProtocol}};
  for (auto& c : cases) {
    *c.flag = true;
    auto t0 = std::chrono::steady_clock::now();
    auto r = g->read();
    EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(800))
        << c.name << " must not hang";
    ASSERT_FALSE(r) << c.name;
    EXPECT_EQ(r.error().code, c.expected) << c.name << ": " << r.error().describe();
    *c.flag = false;
    auto ok = g->read();
    ASSERT_TRUE(ok) << "after " << c.name << ": " << ok.error().describe();
    EXPECT_NEAR(ok.value().force_n, 1.0, 0.0005);
  }
  EXPECT_GE(g->rejectedLines(), 2);
  // Noise right before a valid reply is skipped (and counted), the reading is taken.
  long rejected = g->rejectedLines();
  emu.faults().garbage = true;
  auto r = g->read();
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_NEAR(r.value().force_n, 1.0, 0.0005);
  EXPECT_EQ(g->rejectedLines(), rejected + 1);
}

TEST(Mark10, SlowReplyWithinTimeoutIsFineBeyondItTimesOut) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  emu.setForceN(2.0);
  auto g = mark10On(emu.path(), clock);
  g->open();
  emu.faults().delay_ms = 40;
  EXPECT_TRUE(g->read());
  emu.faults().delay_ms = 400;
  auto r = g->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kTimeout);
  emu.faults().delay_ms = 0;
  std::this_thread::sleep_for(
      std::chrono::milliseconds(200));  // let the late reply arrive: it must be discarded
  auto ok = g->read();
  ASSERT_TRUE(ok) << ok.error().describe();
  EXPECT_NEAR(ok.value().force_n, 2.0, 0.0005);
}

TEST(Mark10, DisconnectIsAnIoErrorAndReopenOnANewPortWorks) {
  sim::RealClock clock;
  auto emu = std::make_unique<Mark10Emulator>(Unit::kN);
  auto path = std::make_shared<std::string>(emu->path());
  drivers::Mark10Config config;
  config.timeout_ms = 250;
  drivers::Mark10Gauge g("gauge", config, clock, [path] {
    drivers::transport::SerialOptions o;
    o.path = *path;
    return drivers::transport::openSerial(o);
  });
  g.open();
  emu->disconnect();
  auto r = g.read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kIo) << r.error().describe();
  g.markFaulted(r.error());
  EXPECT_EQ(g.read().error().code, Errc::kNotReady);
  // The adapter comes back (as a new pty here): close + open reconnects.
  emu = std::make_unique<Mark10Emulator>(Unit::kKgf);
  emu->setForceN(9.80665);
  *path = emu->path();
  g.close();
  g.open();
  auto ok = g.read();
  ASSERT_TRUE(ok) << ok.error().describe();
  EXPECT_NEAR(ok.value().force_n, 9.80665, 0.0005);
}

TEST(Mark10, StreamingReadSlowerThanTheStreamReturnsTheNewestReading) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  emu.setForce([](double t) { return 10 * t; });  // rising 10 N/s
  auto g = mark10On(emu.path(), clock, "stream_per_s = 250\n");
  g->open();
  ASSERT_TRUE(g->streaming());
  EXPECT_TRUE(eventually([&] { return emu.aoutRate() == 250; }));
  auto first = g->read();
  ASSERT_TRUE(first) << first.error().describe();
  auto t_first = std::chrono::steady_clock::now();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // ~75 lines queue up meanwhile
  auto second = g->read();
  ASSERT_TRUE(second) << second.error().describe();
  double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_first).count();
  // The next queued line would be 1/250 s newer (+0.04 N); the newest is ~0.3 s newer (+3 N).
  EXPECT_GT(second.value().force_n - first.value().force_n, 10 * (waited - 0.05));
  EXPECT_GT(g->skippedLines(), 50);
  g->close();
}

TEST(Mark10, StreamingReadsAreInOrderAndPacedByTheGauge) {
  sim::RealClock clock;
  Mark10Emulator emu(Unit::kN);
  emu.setForce([](double t) { return 10 * t; });  // rising
  auto g = mark10On(emu.path(), clock, "stream_per_s = 250\n");
  g->open();
  ASSERT_TRUE(g->streaming());
  EXPECT_TRUE(eventually([&] { return emu.aoutRate() == 250; }));
  EXPECT_DOUBLE_EQ(g->maxRateHz(), 250);
  double last = -1;
  int n = 0;
  auto t0 = std::chrono::steady_clock::now();
  while (n < 50) {
    auto r = g->read();
    ASSERT_TRUE(r) << r.error().describe();
    EXPECT_GE(r.value().force_n, last - 1e-9);
    last = r.value().force_n;
    ++n;
  }
  double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // Every read waits for at least one new line: never faster than the gauge streams.
  EXPECT_GE(dt, 50 / 250.0 - 0.01);
  EXPECT_LT(dt, 50 / 250.0 * 3);
  g->close();
  EXPECT_TRUE(eventually([&] { return emu.aoutRate() == 0; })) << "close stops the stream";
}

// ---- Imada ----
std::unique_ptr<drivers::ImadaGauge> imadaOn(const std::string& path, sim::Clock& clock) {
  return makeDevice<drivers::ImadaGauge>("imada", "port = " + quoted(path) + "\ntimeout_ms = 250\n", clock);
}

TEST(Imada, OpenSkipsBannerSelectsRealTimeAndNewtons) {
  sim::RealClock clock;
  ImadaEmulator emu;
  emu.setForceN(-45.67);
  auto g = imadaOn(emu.path(), clock);
  g->open();
  EXPECT_EQ(emu.unitLetter(), 'N');
  EXPECT_EQ(emu.modeLetter(), 'T');
  auto r = g->read();
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_NEAR(r.value().force_n, -45.67, 0.005);
  ASSERT_TRUE(g->tare());
  emu.setForceN(-40.67);
  r = g->read();
  ASSERT_TRUE(r);
  EXPECT_NEAR(r.value().force_n, 5.0, 0.005);
  emu.setForceN(600);
  r = g->read();
  ASSERT_TRUE(r);
  EXPECT_TRUE(r.value().overload);  // judgement E
}

TEST(Imada, FaultsGiveTypedErrors) {
  sim::RealClock clock;
  ImadaEmulator emu;
  auto g = imadaOn(emu.path(), clock);
  g->open();
  emu.faults().garbage = true;
  EXPECT_TRUE(g->read()) << "noise before the reply is skipped";
  emu.faults().garbage = false;
  emu.faults().garbage_only = true;
  auto r = g->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kProtocol);
  emu.faults().garbage_only = false;
  emu.faults().no_reply = true;
  r = g->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kTimeout);
  emu.faults().no_reply = false;
  EXPECT_TRUE(g->read());
  emu.disconnect();
  r = g->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kIo);
}

#if defined(METABENCH_WITH_MODBUS)
// ---- Modbus indicator ----
class Indicator : public ::testing::TestWithParam<bool> {};

TEST_P(Indicator, ReadsScaledWeightAndTares) {
  sim::RealClock clock;
  IndicatorEmulator emu(GetParam(), 100.0);  // 100 counts per N (0.01 N display step)
  emu.setForceN(12.34);
  std::string where =
      GetParam() ? "address = " + quoted(emu.server().address()) : "port = " + quoted(emu.server().path());
  auto g = makeDevice<drivers::IndicatorGauge>(
      "modbus-indicator",
      where + "\nmap = \"laumas-w100\"\nnewtons_per_count = 0.01\nresponse_timeout_ms = 250\n", clock);
  g->open();
  auto r = g->read();
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_NEAR(r.value().force_n, 12.34, 0.005);
  ASSERT_TRUE(g->tare());
  EXPECT_EQ(emu.tareCommands(), 1);
  emu.setForceN(13.34);
  r = g->read();
  ASSERT_TRUE(r);
  EXPECT_NEAR(r.value().force_n, 1.0, 0.005);
  emu.server().faults().exception = 2;
  r = g->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kProtocol);
  emu.server().faults().exception = 0;
  emu.server().faults().no_reply = true;
  r = g->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kTimeout);
  emu.server().faults().no_reply = false;
  EXPECT_TRUE(g->read());
}

TEST_P(Indicator, WordOrderAndFormatComeFromConfig) {
  sim::RealClock clock;
  IndicatorEmulator emu(GetParam(), 1.0);
  // A custom map: float32, low word first, at register 12, software tare (no command register).
  float weight = -3.5f;
  std::uint32_t bits;
  std::memcpy(&bits, &weight, 4);
  emu.server().on_tick = nullptr;
  emu.server().set(12, bits & 0xFFFF);
  emu.server().set(13, bits >> 16);
  std::string where =
      GetParam() ? "address = " + quoted(emu.server().address()) : "port = " + quoted(emu.server().path());
  auto g = makeDevice<drivers::IndicatorGauge>("modbus-indicator",
                                               where +
                                                   "\nweight_register = 12\nformat = \"float32\"\nword_order "
                                                   "= \"low-first\"\nnewtons_per_count = 9.80665\n",
                                               clock);
  g->open();
  auto r = g->read();
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_NEAR(r.value().force_n, -3.5 * 9.80665, 1e-5);
  ASSERT_TRUE(g->tare());
  r = g->read();
  ASSERT_TRUE(r);
  EXPECT_NEAR(r.value().force_n, 0.0, 1e-9);
}

INSTANTIATE_TEST_SUITE_P(TcpAndRtu, Indicator, ::testing::Values(true, false),
                         [](const auto& info) { return info.param ? "Tcp" : "Rtu"; });
#endif

// ---- PhidgetBridge ----
struct PhidgetRig {
  explicit PhidgetRig(int gain = 128) {
    state = std::make_shared<PhidgetDeviceState>();
    drivers::PhidgetBridgeConfig c;
    c.channel = 1;
    c.gain = gain;
    c.data_interval_ms = 8;
    c.newtons_per_v_per_v = 50.0 / 0.002;  // a 50 N cell with 2 mV/V rated output
    c.zero_v_per_v = 0.00001;
    c.capacity_n = 50;
    auto s = state;
    gauge = std::make_unique<drivers::PhidgetBridgeGauge>(
        "gauge", c, clock, [s] { return std::make_unique<FakePhidgetChannel>(s); });
  }
  sim::RealClock clock;
  std::shared_ptr<PhidgetDeviceState> state;
  std::unique_ptr<drivers::PhidgetBridgeGauge> gauge;
};

TEST(PhidgetBridge, ConfiguresChannelAndConvertsToNewtons) {
  PhidgetRig rig;
  rig.state->v_per_v = 0.00001 + 0.001;  // zero offset + 25 N
  rig.gauge->open();
  {
    std::lock_guard lock(rig.state->mutex);
    ASSERT_FALSE(rig.state->writes.empty());
    const auto& w = rig.state->writes.front();
    ASSERT_EQ(w.size(), 6u);
    EXPECT_EQ(w[0], 0x00);  // report id
    EXPECT_EQ(w[1], 0x02);  // channel 1 enabled
    EXPECT_EQ(w[2], 0x07);  // ch0 gain 1, ch1 gain 128
    EXPECT_EQ(w[4], 1);     // 8 ms
  }
  auto r = rig.gauge->read();
  ASSERT_TRUE(r) << r.error().describe();
  double lsb_n = 50.0 / 0.002 / (128.0 * 0x800000);  // one code at gain 128
  EXPECT_NEAR(r.value().force_n, 25.0, 2 * lsb_n);
  EXPECT_FALSE(r.value().overload);
  ASSERT_TRUE(rig.gauge->tare());
  r = rig.gauge->read();
  ASSERT_TRUE(r);
  EXPECT_NEAR(r.value().force_n, 0.0, 2 * lsb_n);
  EXPECT_DOUBLE_EQ(rig.gauge->maxRateHz(), 125);
}

TEST(PhidgetBridge, SaturationIsAnOverloadReading) {
  PhidgetRig rig;
  rig.gauge->open();
  rig.state->v_per_v = 0.01;  // beyond 0.995/128 V/V
  auto r = rig.gauge->read();
  ASSERT_TRUE(r);
  EXPECT_TRUE(r.value().overload);
}

TEST(PhidgetBridge, FaultsGiveTypedErrors) {
  PhidgetRig rig;
  rig.gauge->open();
  rig.state->malformed = true;
  auto r = rig.gauge->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kProtocol);
  rig.state->malformed = false;
  rig.state->silent = true;
  r = rig.gauge->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kTimeout);
  rig.state->silent = false;
  EXPECT_TRUE(rig.gauge->read());
  rig.state->unplugged = true;
  r = rig.gauge->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kIo);
  rig.gauge->markFaulted(r.error());
  rig.gauge->close();
  rig.state->unplugged = false;
  rig.gauge->open();  // reconnect
  EXPECT_TRUE(rig.gauge->read());
}

}  // namespace
}  // namespace metabench::testing
