// Protocol modules byte for byte: Mark-10, Imada, Zaber, GRBL, Oriental AZ, weighing indicators,
// PhidgetBridge.
#include <gtest/gtest.h>

#include <cmath>

#include "drivers/grbl/grbl_protocol.h"
#include "drivers/imada/imada_protocol.h"
#include "drivers/mark10/mark10_protocol.h"
#include "drivers/modbus_indicator/indicator_protocol.h"
#include "drivers/oriental_az/az_protocol.h"
#include "drivers/phidget_bridge/phidget_protocol.h"
#include "drivers/zaber/zaber_protocol.h"

namespace metabench::drivers {
namespace {

// ---- Mark-10 ----
struct Mark10Case {
  const char* line;
  mark10::Reply::Kind kind;
  double value;
  std::optional<mark10::Unit> unit;
};

class Mark10Parse : public ::testing::TestWithParam<Mark10Case> {};

TEST_P(Mark10Parse, Line) {
  const auto& c = GetParam();
  mark10::Reply r = mark10::parseReply(c.line);
  EXPECT_EQ(r.kind, c.kind) << c.line << ": " << r.problem;
  if (c.kind == mark10::Reply::Kind::kReading) {
    EXPECT_DOUBLE_EQ(r.value, c.value);
    EXPECT_EQ(r.unit, c.unit);
  }
}

using K = mark10::Reply::Kind;
using U = mark10::Unit;
INSTANTIATE_TEST_SUITE_P(
    Lines, Mark10Parse,
    ::testing::Values(
        Mark10Case{"-18.78 lbF", K::kReading, -18.78, U::kLbf},  // manual example: tension
        Mark10Case{"4.285 N", K::kReading, 4.285, U::kN},        // compression
        Mark10Case{"4.285 N\r", K::kReading, 4.285, U::kN}, Mark10Case{"12.5 mN", K::kReading, 12.5, U::kMn},
        Mark10Case{"0.5 kN", K::kReading, 0.5, U::kKn}, Mark10Case{"100 gF", K::kReading, 100, U::kGf},
        Mark10Case{"3.2 kgF", K::kReading, 3.2, U::kKgf}, Mark10Case{"7.0 ozF", K::kReading, 7.0, U::kOzf},
        Mark10Case{"12.34", K::kReading, 12.34, std::nullopt},  // NUM format
        Mark10Case{"*10", K::kError, 0, std::nullopt}, Mark10Case{"", K::kInvalid, 0, std::nullopt},
        Mark10Case{"12.3 kip", K::kInvalid, 0, std::nullopt},  // unknown unit
        Mark10Case{"1.2.3 N", K::kInvalid, 0, std::nullopt}, Mark10Case{"-", K::kInvalid, 0, std::nullopt},
        Mark10Case{"+4.0 N", K::kInvalid, 0, std::nullopt},  // the gauge never sends '+'
        Mark10Case{"4.0N", K::kInvalid, 0, std::nullopt}, Mark10Case{"4e3 N", K::kInvalid, 0, std::nullopt},
        Mark10Case{"\x01\xfe#~", K::kInvalid, 0, std::nullopt},
        Mark10Case{"*1x", K::kInvalid, 0, std::nullopt}));

TEST(Mark10, UnitsConvertToNewtons) {
  EXPECT_DOUBLE_EQ(mark10::newtonsPer(U::kLbf), 4.4482216152605);
  EXPECT_DOUBLE_EQ(mark10::newtonsPer(U::kOzf) * 16, 4.4482216152605);
  EXPECT_DOUBLE_EQ(mark10::newtonsPer(U::kKgf), 9.80665);
  EXPECT_DOUBLE_EQ(mark10::newtonsPer(U::kGf), 0.00980665);
  EXPECT_DOUBLE_EQ(mark10::newtonsPer(U::kMn), 0.001);
  EXPECT_DOUBLE_EQ(mark10::newtonsPer(U::kKn), 1000);
  EXPECT_EQ(mark10::parseUnit("LBF"), U::kLbf);
  EXPECT_EQ(mark10::parseUnit("MN"), U::kMn);  // no meganewton on a gauge
  EXPECT_FALSE(mark10::parseUnit("lb"));
}

TEST(Mark10, CommandsAreCrTerminated) {
  EXPECT_EQ(mark10::unitCommand(U::kN), "N\r");
  EXPECT_EQ(mark10::unitCommand(U::kLbf), "LB\r");
  EXPECT_EQ(mark10::unitCommand(U::kMn), "MN\r");
  EXPECT_EQ(mark10::autoOutputCommand(250), "AOUT250\r");
  EXPECT_EQ(mark10::autoOutputCommand(0), "AOUT0\r");
  EXPECT_EQ(mark10::kCurrentReading, "?C\r");
  EXPECT_EQ(mark10::describeError(10), "*10 illegal command");
  EXPECT_EQ(mark10::kSerialNumber, "RS\r");
}

TEST(Mark10, SerialNumberReplies) {
  EXPECT_EQ(mark10::parseSerialNumber("5123456"), "5123456");
  EXPECT_EQ(mark10::parseSerialNumber("  M5-200-0042 "), "M5-200-0042");
  EXPECT_FALSE(mark10::parseSerialNumber("*10"));      // a gauge without RS
  EXPECT_FALSE(mark10::parseSerialNumber("4.285 N"));  // a reading, not a serial
  EXPECT_FALSE(mark10::parseSerialNumber("-18.78 lbF"));
  EXPECT_FALSE(mark10::parseSerialNumber(""));
  EXPECT_FALSE(
      mark10::parseSerialNumber("12\x01"
                                "34"));
  EXPECT_FALSE(mark10::parseSerialNumber(std::string(41, '7')));
}

// ---- Imada ----
TEST(Imada, ParsesDisplayData) {
  auto r = imada::parseReply("+123.4NTO");
  ASSERT_EQ(r.kind, imada::Reply::Kind::kReading) << r.problem;
  EXPECT_DOUBLE_EQ(r.reading.value, 123.4);
  EXPECT_EQ(r.reading.unit, imada::Unit::kNewton);
  EXPECT_EQ(r.reading.mode, imada::Mode::kRealTime);
  EXPECT_EQ(r.reading.judgement, imada::Judgement::kOk);
  r = imada::parseReply("-0.52KPE\r");
  ASSERT_EQ(r.kind, imada::Reply::Kind::kReading) << r.problem;
  EXPECT_DOUBLE_EQ(r.reading.value, -0.52);
  EXPECT_EQ(r.reading.unit, imada::Unit::kKgf);
  EXPECT_EQ(r.reading.mode, imada::Mode::kPeak);
  EXPECT_EQ(r.reading.judgement, imada::Judgement::kOverload);
  EXPECT_EQ(imada::parseReply("R").kind, imada::Reply::Kind::kAck);
  EXPECT_EQ(imada::parseReply("E").kind, imada::Reply::Kind::kRefused);
}

TEST(Imada, RejectsMalformed) {
  for (const char* bad : {"123.4NTO", "+123.4XTO", "+123.4NXO", "+123.4NTX", "+NTO", "+1.2.3NTO", "+12.3NT",
                          "Gauge Started.", "+123.4NTOO", ""}) {
    EXPECT_EQ(imada::parseReply(bad).kind, imada::Reply::Kind::kInvalid) << bad;
  }
  EXPECT_DOUBLE_EQ(imada::newtonsPer(imada::Unit::kLbfOrOzf, false), 4.4482216152605);
  EXPECT_DOUBLE_EQ(imada::newtonsPer(imada::Unit::kLbfOrOzf, true), 4.4482216152605 / 16);
}

// ---- Zaber ----
TEST(Zaber, ChecksumMatchesManualExamples) {
  EXPECT_EQ(zaber::checksum("01 tools echo"), 0x8F);  // 143, as in the protocol manual
  EXPECT_EQ(zaber::encodeCommand(1, 0, std::nullopt, "get pos", true), "/1 0 get pos:AD\n");
  auto p = zaber::parseMessage("@01 0 OK IDLE -- 0:8D", false, true);
  ASSERT_TRUE(p.message) << p.problem;
  EXPECT_EQ(p.message->data, "0");
  EXPECT_FALSE(zaber::parseMessage("@01 0 OK IDLE -- 0:8E", false, false).message);  // corrupted
  EXPECT_FALSE(zaber::parseMessage("@01 0 OK IDLE -- 0", false, true).message);      // checksum required
}

TEST(Zaber, EncodesCommandsWithIds) {
  EXPECT_EQ(zaber::encodeCommand(1, 1, 7, "move abs 10000", false), "/1 1 7 move abs 10000\n");
  EXPECT_EQ(zaber::encodeCommand(2, 1, std::nullopt, "", false), "/2 1\n");
}

TEST(Zaber, ParsesReplies) {
  auto p = zaber::parseMessage("@01 1 07 OK BUSY WR 1234\r\n", true, false);
  ASSERT_TRUE(p.message) << p.problem;
  const auto& m = *p.message;
  EXPECT_EQ(m.type, '@');
  EXPECT_EQ(m.device, 1);
  EXPECT_EQ(m.axis, 1);
  EXPECT_EQ(m.id, 7);
  EXPECT_FALSE(m.rejected);
  EXPECT_TRUE(m.busy);
  EXPECT_EQ(m.warning, "WR");
  EXPECT_EQ(m.data, "1234");
  p = zaber::parseMessage("@02 1 12 RJ IDLE -- BADDATA", true, false);
  ASSERT_TRUE(p.message);
  EXPECT_TRUE(p.message->rejected);
  EXPECT_EQ(p.message->data, "BADDATA");
  p = zaber::parseMessage("!01 1 IDLE --", true, false);
  ASSERT_TRUE(p.message) << p.problem;
  EXPECT_EQ(p.message->type, '!');
  p = zaber::parseMessage("#01 1 07 some info", true, false);
  ASSERT_TRUE(p.message);
  EXPECT_EQ(p.message->data, "some info");
  p = zaber::parseMessage("@01 1 07 OK IDLE -- 5\\", true, false);
  ASSERT_TRUE(p.message);
  EXPECT_TRUE(p.message->more);
}

TEST(Zaber, RejectsMalformedReplies) {
  for (const char* bad :
       {"@1 1 OK IDLE -- 0", "@01 x OK IDLE -- 0", "@01 1 07 OK IDLE --", "@01 1 07 MAYBE IDLE -- 0",
        "@01 1 07 OK SLEEPY -- 0", "@01 1 07 OK IDLE w 0", "@01 1 777 OK IDLE -- 0", "x", "",
        "$01 1 OK IDLE -- 0", "@01 1 07 OK IDLE -- 0:ZZ"}) {
    EXPECT_FALSE(zaber::parseMessage(bad, true, false).message) << bad;
  }
}

TEST(Zaber, WarningFlags) {
  EXPECT_TRUE(zaber::isFault("FS"));
  EXPECT_FALSE(zaber::isFault("WR"));
  EXPECT_TRUE(zaber::isNotHomed("WR"));
  EXPECT_FALSE(zaber::isNotHomed("NI"));
  EXPECT_EQ(zaber::describeFlag("FS"), "FS stalled and stopped");
  EXPECT_EQ(zaber::parseWarningList("02 WR NI"), (std::vector<std::string>{"WR", "NI"}));
  EXPECT_EQ(zaber::parseWarningList("00"), std::vector<std::string>{});
  EXPECT_TRUE(zaber::parseWarningList("03 WR NI").empty());  // count mismatch
}

// ---- GRBL ----
TEST(Grbl, ParsesStatusReports) {
  auto l = grbl::parseLine("<Idle|MPos:1.000,2.500,-3.000|FS:0,0>");
  ASSERT_EQ(l.kind, grbl::Line::Kind::kStatus) << l.text;
  EXPECT_EQ(l.status.state, "Idle");
  EXPECT_EQ(l.status.substate, -1);
  EXPECT_TRUE(l.status.machine_position);
  EXPECT_DOUBLE_EQ(l.status.position_mm[0], 1.0);
  EXPECT_DOUBLE_EQ(l.status.position_mm[2], -3.0);
  l = grbl::parseLine("<Hold:1|WPos:10.000,0.000,0.000|Bf:15,128|FS:300,0|WCO:5.000,0.000,0.000>\r");
  ASSERT_EQ(l.kind, grbl::Line::Kind::kStatus) << l.text;
  EXPECT_EQ(l.status.state, "Hold");
  EXPECT_EQ(l.status.substate, 1);
  EXPECT_FALSE(l.status.machine_position);
  ASSERT_TRUE(l.status.work_offset_mm);
  EXPECT_DOUBLE_EQ((*l.status.work_offset_mm)[0], 5.0);
  l = grbl::parseLine("<Jog|MPos:1,2,3,4|FS:0,0>");  // a fourth axis is ignored
  EXPECT_EQ(l.kind, grbl::Line::Kind::kStatus) << l.text;
}

TEST(Grbl, ParsesOtherLines) {
  EXPECT_EQ(grbl::parseLine("ok").kind, grbl::Line::Kind::kOk);
  auto e = grbl::parseLine("error:15");
  EXPECT_EQ(e.kind, grbl::Line::Kind::kError);
  EXPECT_EQ(e.code, 15);
  auto a = grbl::parseLine("ALARM:1");
  EXPECT_EQ(a.kind, grbl::Line::Kind::kAlarm);
  EXPECT_EQ(a.code, 1);
  EXPECT_EQ(grbl::parseLine("Grbl 1.1h ['$' for help]").kind, grbl::Line::Kind::kWelcome);
  EXPECT_EQ(grbl::parseLine("[MSG:Caution: Unlocked]").kind, grbl::Line::Kind::kMessage);
  for (const char* bad : {"<Idle>", "<Flying|MPos:0,0,0>", "<Idle|MPos:0,0>", "<Idle|MPos:a,0,0>",
                          "error:", "error:x", "oops", "<Idle|MPos:0,0,0", "", "<Hold:x|MPos:0,0,0>"}) {
    EXPECT_EQ(grbl::parseLine(bad).kind, grbl::Line::Kind::kInvalid) << bad;
  }
}

TEST(Grbl, EncodesMoves) {
  EXPECT_EQ(grbl::encodeJog('X', 12.5, 600), "$J=G90 G21 X12.5000 F600.000\n");
  EXPECT_EQ(grbl::encodeLinearMove('Z', -1, 60), "G90 G21 G1 Z-1.0000 F60.000\n");
  EXPECT_EQ(grbl::kJogCancel, 0x85);
  EXPECT_EQ(grbl::kSoftReset, 0x18);
}

// ---- Oriental AZ ----
TEST(OrientalAz, DirectDataBlockIsUpperWordFirstWithTriggerLast) {
  az::DirectData d;
  d.type = az::kAbsolute;
  d.position_steps = -2;  // 0xFFFFFFFE
  d.speed_hz = 70000;     // 0x00011170
  d.accel = 1000;
  d.decel = 2000;
  d.current_permille = 1000;
  d.trigger = 1;
  auto r = az::encodeDirectData(d);
  const std::array<std::uint16_t, 16> expected = {0, 0,    0, 1,    0xFFFF, 0xFFFE, 0x0001, 0x1170,
                                                  0, 1000, 0, 2000, 0,      1000,   0,      1};
  EXPECT_EQ(r, expected);
  az::DirectData back = az::decodeDirectData(r.data());
  EXPECT_EQ(back.position_steps, -2);
  EXPECT_EQ(back.speed_hz, 70000);
  EXPECT_EQ(az::kDirectDataStart, 0x58);
}

TEST(OrientalAz, StatusBits) {
  auto s = az::decodeStatus((1u << 5) | (1u << 14));
  EXPECT_TRUE(s.ready);
  EXPECT_TRUE(s.in_position);
  EXPECT_FALSE(s.moving);
  EXPECT_FALSE(s.alarm);
  s = az::decodeStatus((1u << 7) | (1u << 13));
  EXPECT_TRUE(s.alarm);
  EXPECT_TRUE(s.moving);
  EXPECT_EQ(az::describeAlarm(0x10), "alarm 0x10 excessive position deviation (stall or overload)");
  EXPECT_EQ(az::describeAlarm(0xEE), "alarm 0xEE");
}

// ---- Weighing indicators ----
TEST(Indicator, DecodesFormatsAndWordOrders) {
  using transport::WordOrder;
  const std::uint16_t neg[2] = {0xFFFF, 0xFF38};  // -200 high word first
  EXPECT_DOUBLE_EQ(indicator::decode(neg, indicator::Format::kInt32, WordOrder::kHighFirst), -200);
  const std::uint16_t swapped[2] = {0xFF38, 0xFFFF};
  EXPECT_DOUBLE_EQ(indicator::decode(swapped, indicator::Format::kInt32, WordOrder::kLowFirst), -200);
  const std::uint16_t one_f[2] = {0x3F80, 0x0000};  // 1.0f
  EXPECT_FLOAT_EQ(indicator::decode(one_f, indicator::Format::kFloat32, WordOrder::kHighFirst), 1.0f);
  const std::uint16_t i16[1] = {0xFFFE};
  EXPECT_DOUBLE_EQ(indicator::decode(i16, indicator::Format::kInt16, WordOrder::kHighFirst), -2);
  EXPECT_DOUBLE_EQ(indicator::decode(i16, indicator::Format::kUint16, WordOrder::kHighFirst), 65534);
  auto laumas = indicator::preset("laumas-w100");
  ASSERT_TRUE(laumas);
  EXPECT_EQ(laumas->weight_address, 7);   // 40008
  EXPECT_EQ(laumas->command_address, 5);  // 40006
  EXPECT_EQ(laumas->tare_command, 130);
  EXPECT_FALSE(indicator::preset("acme"));
}

// ---- PhidgetBridge ----
TEST(Phidget, DecodesInputReport) {
  std::uint8_t r[18] = {};
  r[0] = 0x11;  // ch0 enabled, new data on ch0
  r[2] = 0x70;  // ch0 gain 128, ch1 gain 1
  r[3] = 0x34;  // ch2 gain 8, ch3 gain 16
  r[6] = 0xC0;  // ch0 raw 0xC00000: +0.5 / gain
  auto rep = phidget::decodeInput(r, sizeof r);
  ASSERT_TRUE(rep);
  EXPECT_EQ(rep->enabled, 0x1);
  EXPECT_EQ(rep->new_data, 0x1);
  EXPECT_EQ(rep->gain[0], 128);
  EXPECT_EQ(rep->gain[1], 1);
  EXPECT_EQ(rep->gain[2], 8);
  EXPECT_EQ(rep->gain[3], 16);
  EXPECT_EQ(rep->raw[0], 0xC00000);
  EXPECT_DOUBLE_EQ(phidget::voltsPerVolt(rep->raw[0], 128), 0.5 / 128);
  EXPECT_FALSE(phidget::saturated(0x800100, 128));
  EXPECT_TRUE(phidget::saturated(0xFFFFFF, 128));
  EXPECT_FALSE(phidget::decodeInput(r, 17));
  r[2] = 0x10;  // gain code 1 does not exist
  EXPECT_FALSE(phidget::decodeInput(r, sizeof r));
}

TEST(Phidget, EncodesOutputReport) {
  auto out = phidget::encodeOutput(0x1, {128, 1, 8, 16}, 800);  // 100 units of 8 ms
  ASSERT_TRUE(out);
  const std::array<std::uint8_t, 5> expected = {0x01, 0x70, 0x34, 100, 0};
  EXPECT_EQ(*out, expected);
  auto slow = phidget::encodeOutput(0xF, {1, 1, 1, 1}, 1000);
  ASSERT_TRUE(slow);
  EXPECT_EQ((*slow)[3], 125);
  EXPECT_FALSE(phidget::encodeOutput(0x1, {3, 1, 1, 1}, 8));
  EXPECT_FALSE(phidget::encodeOutput(0x1, {1, 1, 1, 1}, 4));
}

}  // namespace
}  // namespace metabench::drivers
