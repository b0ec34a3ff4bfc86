// Oriental AZ direct-data encoding and status decoding.
#include "drivers/oriental_az/az_protocol.h"

#include <cstdio>

namespace metabench::drivers::az {

std::int32_t joinHighFirst(const std::uint16_t* regs) {
  return static_cast<std::int32_t>((static_cast<std::uint32_t>(regs[0]) << 16) | regs[1]);
}

void splitHighFirst(std::int32_t value, std::uint16_t* regs) {
  auto u = static_cast<std::uint32_t>(value);
  regs[0] = static_cast<std::uint16_t>(u >> 16);
  regs[1] = static_cast<std::uint16_t>(u & 0xFFFF);
}

std::array<std::uint16_t, kDirectDataCount> encodeDirectData(const DirectData& d) {
  std::array<std::uint16_t, kDirectDataCount> r{};
  const std::int32_t fields[8] = {d.data_no, d.type,  d.position_steps,   d.speed_hz,
                                  d.accel,   d.decel, d.current_permille, d.trigger};
  for (int i = 0; i < 8; ++i) splitHighFirst(fields[i], &r[2 * i]);
  return r;
}

DirectData decodeDirectData(const std::uint16_t* regs) {
  DirectData d;
  d.data_no = joinHighFirst(regs + 0);
  d.type = joinHighFirst(regs + 2);
  d.position_steps = joinHighFirst(regs + 4);
  d.speed_hz = joinHighFirst(regs + 6);
  d.accel = joinHighFirst(regs + 8);
  d.decel = joinHighFirst(regs + 10);
  d.current_permille = joinHighFirst(regs + 12);
  d.trigger = joinHighFirst(regs + 14);
  return d;
}

DriveStatus decodeStatus(std::uint16_t w) {
  DriveStatus s;
  s.ready = w & kOutReady;
  s.alarm = w & kOutAlarm;
  s.busy = w & kOutSysBusy;
  s.moving = w & kOutMove;
  s.in_position = w & kOutInPosition;
  return s;
}

std::string describeAlarm(int code) {
  // A few common codes of the AZ alarm list (function manual, "Alarm list"); others are shown in hex.
  const char* text = nullptr;
  switch (code) {
    case 0x10:
      text = "excessive position deviation (stall or overload)";
      break;
    case 0x20:
      text = "overcurrent";
      break;
    case 0x21:
      text = "main circuit overheat";
      break;
    case 0x22:
      text = "overvoltage";
      break;
    case 0x25:
      text = "undervoltage";
      break;
    case 0x30:
      text = "overload";
      break;
    case 0x42:
      text = "absolute position error";
      break;
    case 0x60:
      text = "+/- limit switch (LS) detected";
      break;
    case 0x66:
      text = "hardware overtravel";
      break;
    case 0x67:
      text = "software overtravel";
      break;
    default:
      break;
  }
  char buf[80];
  std::snprintf(buf, sizeof buf, "alarm 0x%02X%s%s", code, text ? " " : "", text ? text : "");
  return buf;
}

}  // namespace metabench::drivers::az
