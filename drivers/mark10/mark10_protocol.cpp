// Mark-10 reply parsing and command encoding.
#include "drivers/mark10/mark10_protocol.h"

#include <array>
#include <cctype>
#include <charconv>
#include <cmath>

namespace metabench::drivers::mark10 {
namespace {

struct UnitInfo {
  Unit unit;
  const char* name;
  const char* command;
  double newtons;
};

// Conversion factors: NIST SP 811 (lbf = 4.4482216152605 N, ozf = lbf/16, kgf = 9.80665 N).
constexpr std::array<UnitInfo, 7> kUnits = {{
    {Unit::kLbf, "lbF", "LB", 4.4482216152605},
    {Unit::kOzf, "ozF", "OZ", 4.4482216152605 / 16.0},
    {Unit::kKgf, "kgF", "KG", 9.80665},
    {Unit::kGf, "gF", "G", 9.80665e-3},
    {Unit::kN, "N", "N", 1.0},
    {Unit::kMn, "mN", "MN", 1e-3},
    {Unit::kKn, "kN", "KN", 1e3},
}};

bool equalsIgnoreCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) != std::tolower(static_cast<unsigned char>(b[i]))) {
      return false;
    }
  }
  return true;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r' || s.front() == '\n')) {
    s.remove_prefix(1);
  }
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r' || s.back() == '\n')) {
    s.remove_suffix(1);
  }
  return s;
}

Reply invalid(std::string problem) {
  Reply r;
  r.kind = Reply::Kind::kInvalid;
  r.problem = std::move(problem);
  return r;
}

}  // namespace

std::optional<Unit> parseUnit(std::string_view text) {
  for (const auto& u : kUnits) {
    if (equalsIgnoreCase(text, u.name)) return u.unit;
  }
  return std::nullopt;
}

const char* unitName(Unit unit) {
  return kUnits[static_cast<int>(unit)].name;
}
double newtonsPer(Unit unit) {
  return kUnits[static_cast<int>(unit)].newtons;
}
std::string unitCommand(Unit unit) {
  return std::string(kUnits[static_cast<int>(unit)].command) + "\r";
}

std::string autoOutputCommand(int per_s) {
  return "AOUT" + std::to_string(per_s) + "\r";
}

std::string describeError(int code) {
  switch (code) {
    case 10: return "*10 illegal command";
    case 11: return "*11 command not applicable";
    case 12: return "*12 invalid specifier";
    case 22: return "*22 value too large";
    default: return "*" + std::to_string(code) + " gauge error";
  }
}

Reply parseReply(std::string_view raw) {
  std::string_view line = trim(raw);
  if (line.empty()) return invalid("empty line");
  if (line.size() > 40) return invalid("line too long for a reading");
  if (line.front() == '*') {
    int code = 0;
    auto [p, ec] = std::from_chars(line.data() + 1, line.data() + line.size(), code);
    if (ec != std::errc() || p != line.data() + line.size()) return invalid("malformed error reply");
    Reply r;
    r.kind = Reply::Kind::kError;
    r.error_code = code;
    return r;
  }
  // Number: optional '-', digits with at most one '.', at least one digit. No exponent, no '+'.
  std::size_t i = 0;
  if (line[i] == '-') ++i;
  std::size_t digits = 0, dots = 0;
  for (; i < line.size() && (std::isdigit(static_cast<unsigned char>(line[i])) || line[i] == '.'); ++i) {
    if (line[i] == '.') {
      ++dots;
    } else {
      ++digits;
    }
  }
  if (digits == 0 || dots > 1) return invalid("no number in reply");
  double value = 0;
  auto [p, ec] = std::from_chars(line.data(), line.data() + i, value);
  if (ec != std::errc() || p != line.data() + i || !std::isfinite(value)) return invalid("bad number");
  Reply r;
  r.kind = Reply::Kind::kReading;
  r.value = value;
  std::string_view rest = line.substr(i);
  if (rest.empty()) return r;  // NUM format
  if (rest.front() != ' ') return invalid("number not followed by a space and a unit");
  rest = trim(rest);
  auto unit = parseUnit(rest);
  if (!unit) return invalid("unknown unit '" + std::string(rest) + "'");
  r.unit = unit;
  return r;
}

std::optional<std::string> parseSerialNumber(std::string_view line) {
  while (!line.empty() && (line.front() == ' ' || line.front() == '\t')) line.remove_prefix(1);
  while (!line.empty() && (line.back() == ' ' || line.back() == '\t')) line.remove_suffix(1);
  if (line.empty() || line.size() > 40 || line.front() == '*') return std::nullopt;
  for (char c : line)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7e) return std::nullopt;
  // A bare number may well be a serial number; a reading carries its unit (the driver has sent FULL).
  const Reply reply = parseReply(line);
  if (reply.kind == Reply::Kind::kReading && reply.unit) return std::nullopt;
  return std::string(line);
}

}  // namespace metabench::drivers::mark10
