// Mark-10 Series 4/5/7 serial protocol (GCL2 command language): commands, reading replies, units. No I/O.
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace metabench::drivers::mark10 {

enum class Unit { kLbf, kOzf, kKgf, kGf, kN, kMn, kKn };

// "lbF", "ozF", "kgF", "gF", "N", "mN", "kN" (case-insensitive; "MN" is millinewton, there is no meganewton).
std::optional<Unit> parseUnit(std::string_view text);
const char* unitName(Unit unit);  // as the gauge prints it
double newtonsPer(Unit unit);     // 1 lbF = 4.4482216152605 N (exact by definition), 1 kgF = 9.80665 N
// The command that switches the gauge to `unit` ("N", "LB", ...). The gauge does not acknowledge it.
std::string unitCommand(Unit unit);

// Commands, each terminated by CR (the gauge ignores LF).
inline constexpr std::string_view kCurrentReading = "?C\r";
inline constexpr std::string_view kDisplayedReading = "?\r";
inline constexpr std::string_view kZero = "Z\r";          // tare (zero display, clear peaks)
inline constexpr std::string_view kWithUnits = "FULL\r";  // readings carry their unit
// The serial number (the command table's `RS`, with `RN` name, `RM` model, `RV` firmware: Series 5 / DFG55 /
// 7i manuals). A gauge without it answers *10.
inline constexpr std::string_view kSerialNumber = "RS\r";
// Auto-transmit `per_s` readings per second; 0 stops it. The 7i lists 1,2,5,10,25,50,125,250.
std::string autoOutputCommand(int per_s);

// One reply line (terminator removed).
struct Reply {
  enum class Kind {
    kReading,  // value [unit]
    kError,    // "*10" illegal command, "*11" not applicable, "*12" invalid specifier, "*22" value too large
    kInvalid,  // anything else: garbage, a truncated line, an unknown unit
  };
  Kind kind = Kind::kInvalid;
  double value = 0;          // in `unit`; tension negative, compression positive
  std::optional<Unit> unit;  // absent when the gauge is in NUM format
  int error_code = 0;        // for kError
  std::string problem;       // for kInvalid: why
};

Reply parseReply(std::string_view line);
// The serial number in a reply to RS: the line without surrounding blanks; nullopt for an error (*10 ...), a
// reading with its unit (a late or streamed one, in FULL format), an empty line, or one with control
// characters or over 40 characters. A bare number is a serial number.
std::optional<std::string> parseSerialNumber(std::string_view line);
std::string describeError(int code);

}  // namespace metabench::drivers::mark10
