// GRBL 1.1 parsing and encoding (doc/markdown/interface.md of grbl/grbl).
#include "drivers/grbl/grbl_protocol.h"

#include <charconv>
#include <cmath>
#include <cstdio>

namespace metabench::drivers::grbl {
namespace {

bool parseCode(std::string_view s, int& out) {
  if (s.empty() || s.size() > 4) return false;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && p == s.data() + s.size();
}

bool parseTriple(std::string_view s, std::array<double, 3>& out) {
  // Three (or more, for extra axes) comma-separated numbers; the first three are kept.
  std::size_t start = 0;
  for (int i = 0; i < 3; ++i) {
    std::size_t comma = s.find(',', start);
    std::string_view part =
        s.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    if (part.empty()) return false;
    auto [p, ec] = std::from_chars(part.data(), part.data() + part.size(), out[i]);
    if (ec != std::errc() || p != part.data() + part.size() || !std::isfinite(out[i])) return false;
    if (comma == std::string_view::npos) return i == 2;
    start = comma + 1;
  }
  return true;
}

Line invalid(std::string why) {
  Line l;
  l.kind = Line::Kind::kInvalid;
  l.text = std::move(why);
  return l;
}

}  // namespace

int axisIndex(char axis) {
  switch (axis) {
    case 'X':
      return 0;
    case 'Y':
      return 1;
    case 'Z':
      return 2;
    default:
      return -1;
  }
}

Line parseLine(std::string_view s) {
  while (!s.empty() && (s.back() == '\r' || s.back() == '\n' || s.back() == ' ')) s.remove_suffix(1);
  Line l;
  if (s == "ok") {
    l.kind = Line::Kind::kOk;
    return l;
  }
  if (s.rfind("error:", 0) == 0) {
    if (!parseCode(s.substr(6), l.code)) return invalid("bad error code");
    l.kind = Line::Kind::kError;
    return l;
  }
  if (s.rfind("ALARM:", 0) == 0) {
    if (!parseCode(s.substr(6), l.code)) return invalid("bad alarm code");
    l.kind = Line::Kind::kAlarm;
    return l;
  }
  if (s.rfind("Grbl ", 0) == 0) {
    l.kind = Line::Kind::kWelcome;
    l.text = std::string(s);
    return l;
  }
  if (s.size() >= 2 && s.front() == '[' && s.back() == ']') {
    l.kind = Line::Kind::kMessage;
    l.text = std::string(s.substr(1, s.size() - 2));
    return l;
  }
  if (s.size() < 3 || s.front() != '<' || s.back() != '>') return invalid("not a GRBL reply");
  std::string_view body = s.substr(1, s.size() - 2);
  StatusReport st;
  bool have_pos = false;
  std::size_t start = 0;
  for (int field = 0;; ++field) {
    std::size_t bar = body.find('|', start);
    std::string_view f =
        body.substr(start, bar == std::string_view::npos ? std::string_view::npos : bar - start);
    if (field == 0) {
      std::size_t colon = f.find(':');
      st.state = std::string(f.substr(0, colon));
      if (colon != std::string_view::npos && !parseCode(f.substr(colon + 1), st.substate)) {
        return invalid("bad substate");
      }
      static const char* kStates[] = {"Idle", "Run",   "Hold", "Jog",  "Alarm",
                                      "Door", "Check", "Home", "Sleep"};
      bool known = false;
      for (const char* k : kStates) known = known || st.state == k;
      if (!known) return invalid("unknown machine state '" + st.state + "'");
    } else if (f.rfind("MPos:", 0) == 0 || f.rfind("WPos:", 0) == 0) {
      st.machine_position = f[0] == 'M';
      if (!parseTriple(f.substr(5), st.position_mm)) return invalid("bad position field");
      have_pos = true;
    } else if (f.rfind("WCO:", 0) == 0) {
      std::array<double, 3> wco{};
      if (!parseTriple(f.substr(4), wco)) return invalid("bad WCO field");
      st.work_offset_mm = wco;
    }  // Bf, FS, F, Ov, Pn, Ln, A: not needed here
    if (bar == std::string_view::npos) break;
    start = bar + 1;
  }
  if (!have_pos) return invalid("status report without position");
  l.kind = Line::Kind::kStatus;
  l.status = st;
  return l;
}

std::string encodeJog(char axis, double position_mm, double feed_mm_min) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "$J=G90 G21 %c%.4f F%.3f\n", axis, position_mm, feed_mm_min);
  return buf;
}

std::string encodeLinearMove(char axis, double position_mm, double feed_mm_min) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "G90 G21 G1 %c%.4f F%.3f\n", axis, position_mm, feed_mm_min);
  return buf;
}

std::string describeError(int code) {
  switch (code) {
    case 1:
      return "error:1 G-code word without a letter";
    case 2:
      return "error:2 bad number format";
    case 3:
      return "error:3 unsupported $ statement";
    case 5:
      return "error:5 homing cycle not enabled";
    case 8:
      return "error:8 command needs the Idle state";
    case 9:
      return "error:9 G-code locked out during alarm or jog";
    case 15:
      return "error:15 jog target exceeds machine travel";
    case 16:
      return "error:16 invalid jog command";
    case 20:
      return "error:20 unsupported G-code";
    default:
      return "error:" + std::to_string(code);
  }
}

std::string describeAlarm(int code) {
  switch (code) {
    case 1:
      return "ALARM:1 hard limit triggered";
    case 2:
      return "ALARM:2 soft limit: target exceeds travel";
    case 3:
      return "ALARM:3 reset while in motion (position lost)";
    case 6:
      return "ALARM:6 homing failed: reset during cycle";
    case 8:
      return "ALARM:8 homing failed: could not clear limit switch";
    case 9:
      return "ALARM:9 homing failed: limit switch not found";
    default:
      return "ALARM:" + std::to_string(code);
  }
}

}  // namespace metabench::drivers::grbl
