// Oriental Motor AZ series (AZD-xD drivers) Modbus register map and direct-data encoding. No I/O.
// Map: AZ series function manual HM-60262E, as read in asukiaaa/arduino-OrientalAZ, VJ_OrientalMaster and
// Oriental's oml_mrtu sample (see README.md for what is verified and what conflicts).
#pragma once

#include <array>
#include <cstdint>
#include <string>

namespace metabench::drivers::az {

// 32-bit values occupy two registers, upper word at the lower (even) address.
inline constexpr int kDirectDataStart = 0x0058;  // 16 registers 0x0058..0x0067, trigger last
inline constexpr int kDirectDataCount = 16;
inline constexpr int kInputCommandLow = 0x007D;          // lower word of driver input command 0x007C/0x007D
inline constexpr int kOutputStatus = 0x007E;             // driver output status 0x007E/0x007F
inline constexpr int kPresentAlarm = 0x0080;             // 0x0080/0x0081
inline constexpr int kAlarmReset = 0x0180;               // write 1 then 0 (32-bit)
inline constexpr int kDefaultFeedbackPosition = 0x00CC;  // 0x00CC/0x00CD (oml_mrtu); 0x0120 in other sources

// Driver input command bits (lower word).
inline constexpr std::uint16_t kInStart = 1u << 3;
inline constexpr std::uint16_t kInZhome = 1u << 4;
inline constexpr std::uint16_t kInStop = 1u << 5;
inline constexpr std::uint16_t kInFree = 1u << 6;
inline constexpr std::uint16_t kInAlarmReset = 1u << 7;

// Driver output status bits (lower word, register 0x007F).
inline constexpr std::uint16_t kOutReady = 1u << 5;
inline constexpr std::uint16_t kOutAlarm = 1u << 7;
inline constexpr std::uint16_t kOutSysBusy = 1u << 8;
inline constexpr std::uint16_t kOutMove = 1u << 13;
inline constexpr std::uint16_t kOutInPosition = 1u << 14;

enum OperationType : std::int32_t { kAbsolute = 1, kIncrementalCommand = 2, kIncrementalFeedback = 3 };

struct DirectData {
  std::int32_t data_no = 0;
  std::int32_t type = kAbsolute;
  std::int32_t position_steps = 0;
  std::int32_t speed_hz = 0;
  std::int32_t accel = 1000;  // acceleration rate (initial unit 0.001 kHz/s = 1 Hz/s)
  std::int32_t decel = 1000;
  std::int32_t current_permille = 1000;  // operating current, 1000 = 100 %
  std::int32_t trigger = 1;              // 1: update all fields and start
};

// The 16 registers written with FC 16 from kDirectDataStart, upper words first, trigger last.
std::array<std::uint16_t, kDirectDataCount> encodeDirectData(const DirectData& data);
DirectData decodeDirectData(const std::uint16_t* regs);

struct DriveStatus {
  bool ready = false;
  bool alarm = false;
  bool busy = false;
  bool moving = false;
  bool in_position = false;
};
// `low_word`: register 0x007F.
DriveStatus decodeStatus(std::uint16_t low_word);

std::int32_t joinHighFirst(const std::uint16_t* regs);
void splitHighFirst(std::int32_t value, std::uint16_t* regs);

// Alarm code (register 0x0081) to text; unknown codes are shown in hex.
std::string describeAlarm(int code);

}  // namespace metabench::drivers::az
