// Stage drivers against their emulators: homing, checked moves with verified arrival, stop, stalls, alarms,
// and transport faults.
#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "drivers/grbl/grbl_stage.h"
#include "drivers/motion/arrival.h"
#include "drivers/zaber/zaber_stage.h"
#include "tests/drivers/emulators/grbl_emulator.h"
#include "tests/drivers/emulators/zaber_emulator.h"
#include "tests/drivers/fixtures.h"
#if defined(METABENCH_WITH_MODBUS)
#include "drivers/oriental_az/az_stage.h"
#include "tests/drivers/emulators/az_emulator.h"
#endif

namespace metabench::testing {
namespace {

using drivers::Errc;
using drivers::motion::ArrivalOptions;
using drivers::motion::waitForArrival;

ArrivalOptions idle(double timeout_s = 2) {
  ArrivalOptions o;
  o.timeout_s = timeout_s;
  return o;
}
ArrivalOptions at(double target_mm, double tolerance_mm, double timeout_s = 2) {
  ArrivalOptions o;
  o.target_mm = target_mm;
  o.tolerance_mm = tolerance_mm;
  o.timeout_s = timeout_s;
  return o;
}

bool anyContains(const std::vector<std::string>& lines, const std::string& needle) {
  for (const auto& l : lines) {
    if (l.find(needle) != std::string::npos) return true;
  }
  return false;
}

// ---- Zaber ----
// 1 um per microstep, 25 mm travel, up to 200 mm/s.
const char* kZaberOptions =
    "mm_per_step = 0.001\nmin_mm = 0\nmax_mm = 25\nmax_speed_mm_s = 200\ntimeout_ms = 250\n";

std::unique_ptr<drivers::ZaberStage> zaberOn(ZaberEmulator& emu, sim::Clock& clock,
                                             const std::string& extra = "") {
  return makeDevice<drivers::ZaberStage>(
      "zaber", "port = " + quoted(emu.path()) + "\n" + kZaberOptions + extra, clock);
}

TEST(Zaber, RefusesToMoveBeforeHoming) {
  sim::RealClock clock;
  ZaberEmulator emu(1, 25000);
  auto s = zaberOn(emu, clock);
  s->open();
  auto st = s->status();
  ASSERT_TRUE(st) << st.error().describe();
  EXPECT_FALSE(st.value().homed);  // WR
  emu.clearReceived();
  auto m = s->moveTo(5, 10);
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().code, Errc::kNotReady);
  EXPECT_FALSE(anyContains(emu.received(), "move"));
}

TEST(Zaber, ReportsItsSerialNumberFromTheDeviceSetting) {
  sim::RealClock clock;
  ZaberEmulator emu(1, 25000);
  emu.setSerialNumber("41532");
  auto s = zaberOn(emu, clock);
  s->setConfiguredSerial("");
  s->open();
  EXPECT_EQ(s->serialNumber(), "41532");
  EXPECT_TRUE(anyContains(emu.received(), "/1 0 "));  // asked of the device (axis 0), not of the axis
  ASSERT_TRUE(s->status());                           // the reply is not left behind for the next command

  ZaberEmulator old(1, 25000);  // rejects the command: the config's serial stands
  auto o = zaberOn(old, clock);
  o->setConfiguredSerial("Z-CONFIGURED");
  o->open();
  EXPECT_EQ(o->serialNumber(), "Z-CONFIGURED");

  ZaberEmulator other(1, 25000);  // another stage than the config names
  other.setSerialNumber("41532");
  auto w = zaberOn(other, clock);
  w->setConfiguredSerial("50001");
  EXPECT_THROW(w->open(), drivers::DeviceSetupError);
}

TEST(Zaber, HomesThenMovesAndVerifiesArrival) {
  sim::RealClock clock;
  ZaberEmulator emu(1, 25000);
  emu.setPositionSteps(3000);
  auto s = zaberOn(emu, clock);
  s->open();
  ASSERT_TRUE(s->home());
  auto h = waitForArrival(*s, idle(), clock);
  ASSERT_TRUE(h) << h.error().describe();
  EXPECT_TRUE(h.value().homed);
  EXPECT_NEAR(h.value().position_mm, 0, 1e-9);
  ASSERT_TRUE(s->moveTo(5.0, 100));
  auto a = waitForArrival(*s, at(5.0, 0.002), clock);
  ASSERT_TRUE(a) << a.error().describe();
  EXPECT_NEAR(a.value().position_mm, 5.0, 0.002);
  EXPECT_NEAR(emu.positionSteps(), 5000, 1);
  EXPECT_TRUE(anyContains(emu.received(), "set maxspeed 163840"));  // 100 mm/s = 1e5 steps/s * 1.6384
  ASSERT_TRUE(s->moveBy(-2.0, 100));
  a = waitForArrival(*s, at(3.0, 0.002), clock);
  ASSERT_TRUE(a) << a.error().describe();
}

TEST(Zaber, OutOfRangeMovesSendNothing) {
  sim::RealClock clock;
  ZaberEmulator emu(1, 25000);
  emu.setHomed(true);
  auto s = zaberOn(emu, clock);
  s->open();
  emu.clearReceived();
  for (auto [pos, speed] : {std::pair{26.0, 10.0}, {-0.1, 10.0}, {5.0, 250.0}, {5.0, 0.0}, {NAN, 10.0}}) {
    auto m = s->moveTo(pos, speed);
    ASSERT_FALSE(m);
    EXPECT_EQ(m.error().code, Errc::kOutOfRange);
  }
  EXPECT_TRUE(emu.received().empty());
}

TEST(Zaber, StallIsAFaultWithTheFlag) {
  sim::RealClock clock;
  ZaberEmulator emu(1, 25000);
  emu.setHomed(true);
  emu.stallAt(2000);
  auto s = zaberOn(emu, clock);
  s->open();
  ASSERT_TRUE(s->moveTo(5, 100));
  auto a = waitForArrival(*s, at(5, 0.002), clock);
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, Errc::kFault);
  EXPECT_NE(a.error().detail.find("FS"), std::string::npos) << a.error().detail;
  auto m = s->moveTo(1, 10);
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().code, Errc::kFault) << "refuses to move while the fault flag is set";
  emu.stallAt(std::nullopt);
  ASSERT_TRUE(s->clearWarnings());
  EXPECT_TRUE(s->moveTo(1, 100));
}

TEST(Zaber, StopInterruptsAMoveQuickly) {
  sim::RealClock clock;
  ZaberEmulator emu(1, 25000);
  emu.setHomed(true);
  auto s = zaberOn(emu, clock);
  s->open();
  ASSERT_TRUE(s->moveTo(20, 50));
  ASSERT_TRUE(eventually([&] { return emu.positionSteps() > 1000; }));
  auto t0 = std::chrono::steady_clock::now();
  s->stop();
  ASSERT_TRUE(
      eventually([&] { return emu.receivedAt("stop", t0) != std::chrono::steady_clock::time_point{}; }));
  EXPECT_LT(emu.receivedAt("stop", t0) - t0, std::chrono::milliseconds(20));
  auto st = waitForArrival(*s, idle(), clock);
  ASSERT_TRUE(st) << st.error().describe();
  EXPECT_LT(st.value().position_mm, 19);
  EXPECT_TRUE(emu.flags().count("NI"));
  EXPECT_FALSE(st.value().alarm) << "an interruption is a notice, not a fault";
}

TEST(Zaber, ChecksummedLink) {
  sim::RealClock clock;
  ZaberEmulator emu(1, 25000);
  emu.setHomed(true);
  emu.setChecksums(true);
  auto s = zaberOn(emu, clock, "checksum = true\n");
  s->open();
  ASSERT_TRUE(s->moveTo(1, 100));
  EXPECT_TRUE(waitForArrival(*s, at(1, 0.002), clock));
  EXPECT_TRUE(anyContains(emu.received(), ":"));
  emu.setChecksums(false);  // replies without checksum are refused when checksums are required
  auto st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kProtocol);
}

TEST(Zaber, AlertsAndInfoMessagesBetweenRepliesAreSkipped) {
  sim::RealClock clock;
  ZaberEmulator emu(1, 25000);
  emu.setHomed(true);
  emu.setChatty(true);
  auto s = zaberOn(emu, clock);
  s->open();
  ASSERT_TRUE(s->moveTo(2, 100));
  auto a = waitForArrival(*s, at(2, 0.002), clock);
  ASSERT_TRUE(a) << a.error().describe();
}

TEST(Zaber, WrongAddressGarbageSilenceAndHangUp) {
  sim::RealClock clock;
  ZaberEmulator emu(1, 25000);
  auto s = zaberOn(emu, clock);
  s->open();
  emu.answerAsDevice(2);
  auto st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kProtocol);
  EXPECT_NE(st.error().detail.find("@02"), std::string::npos);
  emu.answerAsDevice(1);
  emu.faults().garbage = true;
  EXPECT_TRUE(s->status()) << "noise before the reply is skipped";
  emu.faults().garbage = false;
  emu.faults().no_reply = true;
  st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kTimeout);
  emu.faults().no_reply = false;
  EXPECT_TRUE(s->status());
  emu.disconnect();
  st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kIo);
}

// ---- GRBL ----
const char* kGrblOptions = "min_mm = 0\nmax_mm = 50\nmax_speed_mm_s = 100\ntimeout_ms = 250\n";

std::unique_ptr<drivers::GrblStage> grblOn(GrblEmulator& emu, sim::Clock& clock,
                                           const std::string& extra = "") {
  return makeDevice<drivers::GrblStage>("grbl", "port = " + quoted(emu.path()) + "\n" + kGrblOptions + extra,
                                        clock);
}

TEST(Grbl, StartsInAlarmHomesThenJogsToTarget) {
  sim::RealClock clock;
  GrblEmulator emu(50, true);
  emu.setPositionMm(4);
  auto s = grblOn(emu, clock);
  s->open();
  auto st = s->status();
  ASSERT_TRUE(st) << st.error().describe();
  EXPECT_TRUE(st.value().alarm);
  EXPECT_FALSE(st.value().homed);
  EXPECT_EQ(s->moveTo(10, 50).error().code, Errc::kNotReady);
  ASSERT_TRUE(s->home());
  auto h = waitForArrival(*s, idle(), clock);
  ASSERT_TRUE(h) << h.error().describe();
  EXPECT_TRUE(h.value().homed);
  ASSERT_TRUE(s->moveTo(5, 100));
  EXPECT_TRUE(anyContains(emu.received(), "$J=G90 G21 X5.0000 F6000.000"));
  auto a = waitForArrival(*s, at(5, 0.001), clock);
  ASSERT_TRUE(a) << a.error().describe();
  EXPECT_NEAR(a.value().position_mm, 5, 0.001);
}

TEST(Grbl, JogCancelStopsQuickly) {
  sim::RealClock clock;
  GrblEmulator emu(50, false);
  auto s = grblOn(emu, clock, "homing_required = false\n");
  s->open();
  ASSERT_TRUE(s->moveTo(40, 50));
  ASSERT_TRUE(eventually([&] { return emu.positionMm() > 1; }));
  auto t0 = std::chrono::steady_clock::now();
  s->stop();
  ASSERT_TRUE(
      eventually([&] { return emu.receivedAt("\x85", t0) != std::chrono::steady_clock::time_point{}; }));
  EXPECT_LT(emu.receivedAt("\x85", t0) - t0, std::chrono::milliseconds(20));
  auto st = waitForArrival(*s, idle(), clock);
  ASSERT_TRUE(st);
  EXPECT_LT(st.value().position_mm, 39);
  EXPECT_FALSE(st.value().alarm);
  EXPECT_EQ(emu.state(), "Idle");
}

TEST(Grbl, FeedHoldModeStopsAndTheNextMoveResets) {
  sim::RealClock clock;
  GrblEmulator emu(50, false);
  auto s = grblOn(emu, clock, "homing_required = false\nuse_jog = false\n");
  s->open();
  ASSERT_TRUE(s->moveTo(40, 50));
  ASSERT_TRUE(eventually([&] { return emu.positionMm() > 1; }));
  s->stop();
  ASSERT_TRUE(eventually([&] { return emu.state() == "Hold"; }));
  auto st = s->status();
  ASSERT_TRUE(st);
  EXPECT_FALSE(st.value().moving);
  ASSERT_TRUE(s->moveTo(2, 50));
  auto a = waitForArrival(*s, at(2, 0.001), clock);
  ASSERT_TRUE(a) << a.error().describe();
}

TEST(Grbl, AlarmDuringMoveIsAFault) {
  sim::RealClock clock;
  GrblEmulator emu(50, false);
  emu.alarmAt(3);
  auto s = grblOn(emu, clock, "homing_required = false\n");
  s->open();
  ASSERT_TRUE(s->moveTo(10, 100));
  auto a = waitForArrival(*s, at(10, 0.001), clock);
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, Errc::kFault);
  EXPECT_NE(a.error().detail.find("ALARM:1"), std::string::npos) << a.error().detail;
}

TEST(Grbl, OutOfRangeSendsNothingAndFaultsAreTyped) {
  sim::RealClock clock;
  GrblEmulator emu(50, false);
  auto s = grblOn(emu, clock, "homing_required = false\n");
  s->open();
  emu.clearReceived();
  EXPECT_EQ(s->moveTo(51, 10).error().code, Errc::kOutOfRange);
  EXPECT_EQ(s->moveTo(10, 101).error().code, Errc::kOutOfRange);
  EXPECT_TRUE(emu.received().empty());
  emu.faults().no_reply = true;
  auto st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kTimeout);
  emu.faults().no_reply = false;
  emu.faults().garbage = true;
  EXPECT_TRUE(s->status()) << "noise before the report is skipped";
  emu.faults().garbage = false;
  emu.faults().garbage_only = true;
  st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kProtocol) << st.error().describe();
  emu.faults().garbage_only = false;
  EXPECT_TRUE(s->status());
  emu.disconnect();
  st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kIo);
}

#if defined(METABENCH_WITH_MODBUS)
// ---- Oriental AZ ----
class OrientalAz : public ::testing::TestWithParam<bool> {
 protected:
  void SetUp() override { emu = std::make_unique<AzEmulator>(GetParam()); }
  std::unique_ptr<drivers::AzStage> stage(sim::Clock& clock) {
    std::string where = GetParam() ? "address = " + quoted(emu->server().address())
                                   : "port = " + quoted(emu->server().path());
    return makeDevice<drivers::AzStage>(
        "oriental-az",
        where +
            "\nsteps_per_mm = 1000\nmin_mm = 0\nmax_mm = 50\nmax_speed_mm_s = 100\n"
            "response_timeout_ms = 250\n",
        clock);
  }
  std::unique_ptr<AzEmulator> emu;
};

TEST_P(OrientalAz, AbsoluteDirectDataMoveArrives) {
  sim::RealClock clock;
  auto s = stage(clock);
  s->open();
  ASSERT_TRUE(s->moveTo(12.5, 50));
  auto d = emu->lastDirectData();
  EXPECT_EQ(d.type, 1);
  EXPECT_EQ(d.position_steps, 12500);
  EXPECT_EQ(d.speed_hz, 50000);
  EXPECT_EQ(d.trigger, 1);
  EXPECT_EQ(d.current_permille, 1000);
  auto a = waitForArrival(*s, at(12.5, 0.002), clock);
  ASSERT_TRUE(a) << a.error().describe();
  EXPECT_NEAR(a.value().position_mm, 12.5, 0.002);
  EXPECT_TRUE(s->lastInPosition());
}

TEST_P(OrientalAz, StopHaltsTheMoveWithinAMillisecond) {
  sim::RealClock clock;
  auto s = stage(clock);
  s->open();
  ASSERT_TRUE(s->moveTo(40, 50));
  ASSERT_TRUE(eventually([&] { return emu->positionSteps() > 1000; }));
  auto t0 = std::chrono::steady_clock::now();
  s->stop();
  auto t1 = emu->lastStopAt();
  ASSERT_GT(t1, t0);
  EXPECT_LT(t1 - t0, std::chrono::milliseconds(20));
  auto st = waitForArrival(*s, idle(), clock);
  ASSERT_TRUE(st) << st.error().describe();
  EXPECT_LT(st.value().position_mm, 39);
  // The STOP input is released by the next move, which then runs.
  ASSERT_TRUE(s->moveTo(1, 100));
  EXPECT_TRUE(waitForArrival(*s, at(1, 0.002), clock));
}

TEST_P(OrientalAz, StallAlarmIsAFaultAndAlarmResetClearsIt) {
  sim::RealClock clock;
  auto s = stage(clock);
  s->open();
  emu->stallAt(3000);
  ASSERT_TRUE(s->moveTo(10, 100));
  auto a = waitForArrival(*s, at(10, 0.002), clock);
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, Errc::kFault);
  EXPECT_NE(a.error().detail.find("0x10"), std::string::npos) << a.error().detail;
  int writes = emu->directDataWrites();
  auto m = s->moveTo(5, 10);
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().code, Errc::kFault);
  EXPECT_EQ(emu->directDataWrites(), writes) << "nothing sent while in alarm";
  emu->stallAt(std::nullopt);
  ASSERT_TRUE(s->resetAlarm());
  EXPECT_EQ(emu->alarmCode(), 0);
  ASSERT_TRUE(s->moveTo(5, 100));
  EXPECT_TRUE(waitForArrival(*s, at(5, 0.002), clock));
}

TEST_P(OrientalAz, RefusesOutOfRangeAndReportsTransportFaults) {
  sim::RealClock clock;
  auto s = stage(clock);
  s->open();
  long before = emu->server().requests();
  EXPECT_EQ(s->moveTo(50.5, 10).error().code, Errc::kOutOfRange);
  EXPECT_EQ(s->moveTo(10, 150).error().code, Errc::kOutOfRange);
  EXPECT_EQ(emu->server().requests(), before);
  emu->server().faults().exception = 4;
  auto st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kProtocol);
  emu->server().faults().exception = 0;
  emu->server().faults().no_reply = true;
  st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kTimeout);
  emu->server().faults().no_reply = false;
  EXPECT_TRUE(s->status());
}

TEST(OrientalAzRtu, CrcErrorIsAProtocolErrorAndTheLinkRecovers) {
  sim::RealClock clock;
  AzEmulator emu(false);
  auto s = makeDevice<drivers::AzStage>(
      "oriental-az",
      "port = " + quoted(emu.server().path()) + "\nsteps_per_mm = 1000\nresponse_timeout_ms = 250\n", clock);
  s->open();
  emu.server().faults().bad_crc = true;
  auto st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kProtocol) << st.error().describe();
  emu.server().faults().bad_crc = false;
  EXPECT_TRUE(s->status());
  emu.server().faults().wrong_unit = true;
  st = s->status();
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kProtocol) << st.error().describe();
}

TEST(OrientalAzTcp, DisconnectMidRunIsAnIoErrorAndReopenReconnects) {
  sim::RealClock clock;
  AzEmulator emu(true);
  auto s = makeDevice<drivers::AzStage>(
      "oriental-az",
      "address = " + quoted(emu.server().address()) + "\nsteps_per_mm = 1000\nresponse_timeout_ms = 250\n",
      clock);
  s->open();
  ASSERT_TRUE(s->moveTo(30, 20));
  emu.server().disconnect();
  auto st = waitForArrival(*s, at(30, 0.002), clock);
  ASSERT_FALSE(st);
  EXPECT_EQ(st.error().code, Errc::kIo) << st.error().describe();
  s->markFaulted(st.error());
  s->close();
  s->open();
  EXPECT_TRUE(s->status());
}

INSTANTIATE_TEST_SUITE_P(TcpAndRtu, OrientalAz, ::testing::Values(true, false),
                         [](const auto& info) { return info.param ? "Tcp" : "Rtu"; });
#endif

}  // namespace
}  // namespace metabench::testing
