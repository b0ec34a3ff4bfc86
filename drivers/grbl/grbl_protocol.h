// GRBL 1.1 serial protocol: line replies (ok, error:N, ALARM:N, status reports), real-time bytes, jogs. No
// I/O.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace metabench::drivers::grbl {

// Real-time commands (single bytes, never buffered; grbl/config.h).
inline constexpr char kStatusQuery = '?';
inline constexpr char kFeedHold = '!';
inline constexpr char kCycleStart = '~';
inline constexpr char kSoftReset = 0x18;
inline constexpr unsigned char kJogCancel = 0x85;

struct StatusReport {
  std::string state;                    // Idle, Run, Hold, Jog, Alarm, Door, Check, Home, Sleep
  int substate = -1;                    // Hold:0 / Hold:1 / Door:n; -1 when absent
  bool machine_position = true;         // MPos (true) or WPos (false)
  std::array<double, 3> position_mm{};  // X, Y, Z
  std::optional<std::array<double, 3>> work_offset_mm;  // WCO, when reported
};

struct Line {
  enum class Kind { kOk, kError, kAlarm, kStatus, kWelcome, kMessage, kInvalid };
  Kind kind = Kind::kInvalid;
  int code = 0;         // error:N, ALARM:N
  StatusReport status;  // kStatus
  std::string text;     // kWelcome (version line), kMessage ([MSG:...]), kInvalid: the problem
};

Line parseLine(std::string_view line);

// "$J=G90 G21 X12.500 F600\n": an absolute jog in mm at mm/min (cancellable with kJogCancel).
std::string encodeJog(char axis, double position_mm, double feed_mm_min);
// "G90 G21 G1 X12.500 F600\n": a planned move.
std::string encodeLinearMove(char axis, double position_mm, double feed_mm_min);

std::string describeError(int code);
std::string describeAlarm(int code);
// Index of axis letter 'X','Y','Z' into StatusReport::position_mm, or -1.
int axisIndex(char axis);

}  // namespace metabench::drivers::grbl
