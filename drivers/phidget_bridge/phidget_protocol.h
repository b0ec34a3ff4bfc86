// PhidgetBridge 1046 (original HID firmware) report layout: 24-bit bridge samples, gains, data interval.
// No I/O. Layout as implemented by libphidget22 src/device/bridgedevice.c (see README.md).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>

namespace metabench::drivers::phidget {

inline constexpr std::uint16_t kVendorId = 0x06C2;
inline constexpr std::uint16_t kProductId = 0x003B;  // unverified (see README)
inline constexpr int kChannels = 4;
inline constexpr std::size_t kInputReportSize = 18;
inline constexpr std::size_t kOutputReportSize = 5;  // payload, without the report-id byte

struct InputReport {
  std::uint8_t enabled = 0;                   // bit i: channel i enabled
  std::uint8_t new_data = 0;                  // bit i: channel i carries a new sample
  std::uint8_t error = 0;                     // bit i: channel i saturated / error
  std::array<int, kChannels> gain{};          // gain factor 1, 8, 16, 32, 64, 128
  std::array<std::int32_t, kChannels> raw{};  // 24-bit offset binary as read (0..0xFFFFFF)
};

// Gain factor <-> code (0x0 x1, 0x3 x8, 0x4 x16, 0x5 x32, 0x6 x64, 0x7 x128).
std::optional<int> gainCode(int gain);
std::optional<int> gainFromCode(int code);

// nullopt for a short report or an invalid gain code.
std::optional<InputReport> decodeInput(const std::uint8_t* data, std::size_t size);
// Bridge ratio in V/V: ((raw - 0x800000) / 0x800000) / gain.
double voltsPerVolt(std::int32_t raw, int gain);
// Outside +-0.995/gain (gain > 1) the amplifier saturates.
bool saturated(std::int32_t raw, int gain);

// Output report payload: enable mask, gain nibbles, data interval in 8 ms units (low byte, high 2 bits).
// nullopt for an invalid gain or an interval outside 8..1000 ms.
std::optional<std::array<std::uint8_t, kOutputReportSize>> encodeOutput(
    std::uint8_t enable_mask, const std::array<int, kChannels>& gains, int interval_ms);

}  // namespace metabench::drivers::phidget
