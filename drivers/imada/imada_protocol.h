// Imada DST/DSV (and DS2) force-gauge serial protocol: `D` display-data replies such as "+123.4NTO". No I/O.
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace metabench::drivers::imada {

inline constexpr std::string_view kReadDisplay = "D\r";
inline constexpr std::string_view kZero = "Z\r";
inline constexpr std::string_view kUnitNewton = "N\r";
inline constexpr std::string_view kRealTimeMode = "T\r";

enum class Unit { kNewton, kKgf, kLbfOrOzf };          // reply letters N, K, O
enum class Mode { kRealTime, kPeak };                  // T, P
enum class Judgement { kLow, kOk, kHigh, kOverload };  // L, O, H, E (against the set points; E = overload)

struct Reading {
  double value = 0;
  Unit unit = Unit::kNewton;
  Mode mode = Mode::kRealTime;
  Judgement judgement = Judgement::kOk;
};

struct Reply {
  enum class Kind { kReading, kAck, kRefused, kInvalid };  // "R" executed, "E" error
  Kind kind = Kind::kInvalid;
  Reading reading;
  std::string problem;
};

// Parses one CR-terminated line (terminator removed): [+|-]digits[.digits] unit mode judgement.
Reply parseReply(std::string_view line);

// Newtons per display unit. The "O" letter means lbf on most capacities and ozf on the smallest ones, so the
// caller says which (`o_is_ozf`).
double newtonsPer(Unit unit, bool o_is_ozf);

}  // namespace metabench::drivers::imada
