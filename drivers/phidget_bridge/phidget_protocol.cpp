// PhidgetBridge 1046 report encoding and decoding.
#include "drivers/phidget_bridge/phidget_protocol.h"

#include <cmath>

namespace metabench::drivers::phidget {

std::optional<int> gainCode(int gain) {
  switch (gain) {
    case 1:
      return 0x0;
    case 8:
      return 0x3;
    case 16:
      return 0x4;
    case 32:
      return 0x5;
    case 64:
      return 0x6;
    case 128:
      return 0x7;
    default:
      return std::nullopt;
  }
}

std::optional<int> gainFromCode(int code) {
  switch (code) {
    case 0x0:
      return 1;
    case 0x3:
      return 8;
    case 0x4:
      return 16;
    case 0x5:
      return 32;
    case 0x6:
      return 64;
    case 0x7:
      return 128;
    default:
      return std::nullopt;
  }
}

std::optional<InputReport> decodeInput(const std::uint8_t* d, std::size_t size) {
  if (size < kInputReportSize) return std::nullopt;
  InputReport r;
  r.enabled = d[0] & 0x0F;
  r.new_data = (d[0] >> 4) & 0x0F;
  r.error = d[1] & 0x0F;
  const int codes[kChannels] = {d[2] >> 4, d[2] & 0x0F, d[3] >> 4, d[3] & 0x0F};
  for (int i = 0; i < kChannels; ++i) {
    auto g = gainFromCode(codes[i]);
    if (!g) return std::nullopt;
    r.gain[i] = *g;
    const std::uint8_t* s = d + 6 + 3 * i;
    r.raw[i] = (static_cast<std::int32_t>(s[0]) << 16) | (s[1] << 8) | s[2];
  }
  return r;
}

double voltsPerVolt(std::int32_t raw, int gain) {
  return (static_cast<double>(raw - 0x800000) / 0x800000) / gain;
}

bool saturated(std::int32_t raw, int gain) {
  double limit = gain > 1 ? 0.995 / gain : 1.0;
  double v = voltsPerVolt(raw, gain);
  return std::abs(v) >= limit || raw <= 0 || raw >= 0xFFFFFF;
}

std::optional<std::array<std::uint8_t, kOutputReportSize>> encodeOutput(
    std::uint8_t enable_mask, const std::array<int, kChannels>& gains, int interval_ms) {
  if (interval_ms < 8 || interval_ms > 1000) return std::nullopt;
  int codes[kChannels];
  for (int i = 0; i < kChannels; ++i) {
    auto c = gainCode(gains[i]);
    if (!c) return std::nullopt;
    codes[i] = *c;
  }
  int units = interval_ms / 8;
  std::array<std::uint8_t, kOutputReportSize> out{};
  out[0] = enable_mask & 0x0F;
  out[1] = static_cast<std::uint8_t>((codes[0] << 4) | codes[1]);
  out[2] = static_cast<std::uint8_t>((codes[2] << 4) | codes[3]);
  out[3] = static_cast<std::uint8_t>(units & 0xFF);
  out[4] = static_cast<std::uint8_t>((units >> 8) & 0x03);
  return out;
}

}  // namespace metabench::drivers::phidget
