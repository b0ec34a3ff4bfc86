// Zaber ASCII encoding and parsing.
#include "drivers/zaber/zaber_protocol.h"

#include <cctype>
#include <charconv>
#include <cstdio>

namespace metabench::drivers::zaber {
namespace {

std::vector<std::string_view> splitSpaces(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && s[i] == ' ') ++i;
    std::size_t j = i;
    while (j < s.size() && s[j] != ' ') ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

bool parseInt(std::string_view s, int& out) {
  if (s.empty() || s.size() > 9) return false;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && p == s.data() + s.size();
}

int hexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

ParseResult fail(std::string problem) {
  return {std::nullopt, std::move(problem)};
}

}  // namespace

std::uint8_t checksum(std::string_view body) {
  unsigned sum = 0;
  for (char c : body) sum += static_cast<unsigned char>(c);
  return static_cast<std::uint8_t>((0x100 - (sum & 0xFF)) & 0xFF);
}

std::string encodeCommand(int device, int axis, std::optional<int> id, std::string_view command,
                          bool with_checksum) {
  std::string body = std::to_string(device) + " " + std::to_string(axis);
  if (id) body += " " + std::to_string(*id);
  if (!command.empty()) body += " " + std::string(command);
  std::string out = "/" + body;
  if (with_checksum) {
    char cc[4];
    std::snprintf(cc, sizeof cc, ":%02X", checksum(body));
    out += cc;
  }
  out += "\n";
  return out;
}

ParseResult parseMessage(std::string_view line, bool with_id, bool require_checksum) {
  while (!line.empty() && (line.back() == '\r' || line.back() == '\n')) line.remove_suffix(1);
  if (line.size() < 4) return fail("too short");
  if (line.size() > 200) return fail("too long");
  char type = line[0];
  if (type != '@' && type != '#' && type != '!') return fail("unknown message type");
  std::string_view body = line.substr(1);
  // Checksum: the last ':' followed by exactly two hex digits at the end.
  if (body.size() >= 3 && body[body.size() - 3] == ':') {
    int hi = hexValue(body[body.size() - 2]), lo = hexValue(body[body.size() - 1]);
    if (hi < 0 || lo < 0) return fail("malformed checksum");
    std::string_view covered = body.substr(0, body.size() - 3);
    if (checksum(covered) != hi * 16 + lo) return fail("checksum mismatch");
    body = covered;
  } else if (require_checksum) {
    return fail("checksum missing");
  }
  Message m;
  m.type = type;
  if (!body.empty() && body.back() == '\\') {
    m.more = true;
    body.remove_suffix(1);
  }
  auto f = splitSpaces(body);
  std::size_t k = 0;
  if (f.size() < 2 || f[0].size() != 2 || !parseInt(f[0], m.device) || !parseInt(f[1], m.axis)) {
    return fail("bad address fields");
  }
  k = 2;
  if (with_id && type != '!') {
    int id = 0;
    if (k >= f.size()) return fail("missing message id");
    if (f[k] != "--") {
      if (!parseInt(f[k], id) || id < 0 || id > 99) return fail("bad message id");
      m.id = id;
    }
    ++k;
  }
  if (type == '#') {  // info: free text
    for (; k < f.size(); ++k) m.data += (m.data.empty() ? "" : " ") + std::string(f[k]);
    return {m, {}};
  }
  if (type == '@') {
    if (k >= f.size()) return fail("missing reply flag");
    if (f[k] == "OK") {
      m.rejected = false;
    } else if (f[k] == "RJ") {
      m.rejected = true;
    } else {
      return fail("reply flag is neither OK nor RJ");
    }
    ++k;
  }
  if (k >= f.size()) return fail("missing status");
  if (f[k] == "BUSY") {
    m.busy = true;
  } else if (f[k] != "IDLE") {
    return fail("status is neither BUSY nor IDLE");
  }
  ++k;
  if (k >= f.size() || f[k].size() != 2) return fail("missing warning flag");
  m.warning = std::string(f[k]);
  if (m.warning != "--" && (!std::isupper(static_cast<unsigned char>(m.warning[0])) ||
                            !std::isupper(static_cast<unsigned char>(m.warning[1])))) {
    return fail("malformed warning flag");
  }
  ++k;
  if (type == '@') {
    if (k >= f.size()) return fail("missing data");
    for (; k < f.size(); ++k) m.data += (m.data.empty() ? "" : " ") + std::string(f[k]);
  }
  return {m, {}};
}

std::string describeFlag(std::string_view flag) {
  struct Entry {
    const char* flag;
    const char* text;
  };
  static const Entry kFlags[] = {
      {"FF", "critical system error"},
      {"FN", "peripheral not supported"},
      {"FZ", "peripheral inactive"},
      {"FH", "hardware emergency stop"},
      {"FV", "over- or undervoltage"},
      {"FO", "driver disabled"},
      {"FD", "driver disabled"},
      {"FC", "current inrush"},
      {"FM", "motor temperature"},
      {"FQ", "encoder error"},
      {"FI", "index error"},
      {"FA", "analog encoder sync"},
      {"FR", "overdrive limit"},
      {"FS", "stalled and stopped"},
      {"FB", "stream bounds"},
      {"FP", "interpolated path deviation"},
      {"FE", "limit error"},
      {"FT", "excessive twist"},
      {"WL", "unexpected limit trigger"},
      {"WV", "voltage out of range"},
      {"WT", "controller temperature high"},
      {"WS", "stalled with recovery"},
      {"WM", "displaced when stationary"},
      {"WP", "invalid calibration type"},
      {"WR", "no reference position (not homed)"},
      {"WH", "device not homed"},
      {"NC", "manual control"},
      {"NI", "movement interrupted"},
      {"ND", "stream discontinuity"},
      {"NR", "value rounded"},
      {"NT", "value truncated"},
      {"NU", "setting update pending"},
      {"NJ", "joystick calibrating"},
      {"NB", "firmware update mode"},
  };
  for (const auto& e : kFlags) {
    if (flag == e.flag) return std::string(e.flag) + " " + e.text;
  }
  return std::string(flag) + " (unknown flag)";
}

std::vector<std::string> parseWarningList(std::string_view data) {
  auto f = splitSpaces(data);
  int count = 0;
  if (f.empty() || !parseInt(f[0], count) || count < 0 || static_cast<std::size_t>(count) != f.size() - 1)
    return {};
  std::vector<std::string> flags;
  for (std::size_t i = 1; i < f.size(); ++i) {
    if (f[i].size() != 2) return {};
    flags.emplace_back(f[i]);
  }
  return flags;
}

}  // namespace metabench::drivers::zaber
