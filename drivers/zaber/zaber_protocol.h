// Zaber ASCII protocol: command encoding with optional LRC checksum, reply parsing, warning flags. No I/O.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace metabench::drivers::zaber {

// LRC of the bytes between the type character and ':' : two's complement of their 8-bit sum.
std::uint8_t checksum(std::string_view body);

// "/<device> <axis> <id> <command>[:CC]\n". `id` 0..99 (message ids let replies be matched to commands).
std::string encodeCommand(int device, int axis, std::optional<int> id, std::string_view command,
                          bool with_checksum);

// A reply "@01 1 07 OK IDLE -- 1234", an info "#01 1 07 text" or an alert "!01 1 IDLE --".
struct Message {
  char type = '@';  // '@' reply, '#' info, '!' alert
  int device = 0;
  int axis = 0;
  std::optional<int> id;
  bool rejected = false;  // RJ
  bool busy = false;      // BUSY (else IDLE)
  std::string warning;    // "--" or the highest-priority flag, e.g. "WR"
  std::string data;       // "0", a number, or the rejection reason (BADDATA ...)
  bool more = false;      // trailing '\': continuation packets follow
};

struct ParseResult {
  std::optional<Message> message;
  std::string problem;  // when no message: why
};

// Parses one line without CR LF. A ":CC" suffix is verified; `require_checksum` rejects lines without one.
// `with_id`: the replies carry a message-id field (the command was sent with one).
ParseResult parseMessage(std::string_view line, bool with_id, bool require_checksum);

// Warning flag classes: 'F' fault (motion stopped, needs attention), 'W' warning, 'N' notice.
inline bool isFault(std::string_view flag) {
  return flag.size() == 2 && flag[0] == 'F';
}
inline bool isNotHomed(std::string_view flag) {
  return flag == "WR" || flag == "WH";
}
// Text of a flag, e.g. "FS" -> "stalled and stopped".
std::string describeFlag(std::string_view flag);
// The flags of a `warnings` reply's data: "02 WR NI" -> {"WR","NI"}. Empty on malformed data.
std::vector<std::string> parseWarningList(std::string_view data);

// Zaber speed units: data value = microsteps/s * 1.6384 (ASCII protocol manual, "maxspeed").
inline constexpr double kSpeedUnitsPerMicrostepPerS = 1.6384;

}  // namespace metabench::drivers::zaber
