// Fake PhidgetBridge HID channel.
#include "tests/drivers/emulators/fake_phidget.h"

#include <algorithm>
#include <cmath>
#include <thread>

namespace metabench::testing {

namespace ph = drivers::phidget;
using drivers::DeviceError;
using drivers::Errc;

FakePhidgetChannel::FakePhidgetChannel(std::shared_ptr<PhidgetDeviceState> state)
    : s_(std::move(state)), next_(std::chrono::steady_clock::now()) {}

std::int32_t FakePhidgetChannel::encodeRaw(double v, int gain) {
  double code = v * gain * 0x800000 + 0x800000;
  return static_cast<std::int32_t>(std::clamp(std::llround(code), 0LL, 0xFFFFFFLL));
}

drivers::Status FakePhidgetChannel::writeReport(const std::uint8_t* r, std::size_t size) {
  if (s_->unplugged) return DeviceError{Errc::kIo, "device disconnected"};
  std::lock_guard lock(s_->mutex);
  s_->writes.emplace_back(r, r + size);
  if (size >= 1 + ph::kOutputReportSize && r[0] == 0) {
    s_->enabled = r[1] & 0x0F;
    const int codes[4] = {r[2] >> 4, r[2] & 0x0F, r[3] >> 4, r[3] & 0x0F};
    for (int i = 0; i < 4; ++i) s_->gain[i] = ph::gainFromCode(codes[i]).value_or(1);
    s_->interval_ms = std::max(8, ((r[4] | ((r[5] & 0x03) << 8)) * 8));
  }
  return drivers::okStatus();
}

drivers::Result<std::size_t> FakePhidgetChannel::readReport(std::uint8_t* buf, std::size_t max,
                                                            int timeout_ms) {
  auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  if (s_->unplugged) return DeviceError{Errc::kIo, "device disconnected"};
  if (s_->silent) {
    std::this_thread::sleep_until(deadline);
    return DeviceError{Errc::kTimeout, "no report"};
  }
  // The device sends one report per data interval.
  if (next_ > deadline) {
    std::this_thread::sleep_until(deadline);
    return DeviceError{Errc::kTimeout, "no report"};
  }
  std::this_thread::sleep_until(next_);
  if (s_->unplugged) return DeviceError{Errc::kIo, "device disconnected"};
  std::lock_guard lock(s_->mutex);
  next_ = std::max(next_ + std::chrono::milliseconds(s_->interval_ms), std::chrono::steady_clock::now());
  std::uint8_t r[ph::kInputReportSize] = {};
  r[0] = static_cast<std::uint8_t>(s_->enabled | (s_->enabled << 4));
  r[2] = static_cast<std::uint8_t>((*ph::gainCode(s_->gain[0]) << 4) | *ph::gainCode(s_->gain[1]));
  r[3] = static_cast<std::uint8_t>((*ph::gainCode(s_->gain[2]) << 4) | *ph::gainCode(s_->gain[3]));
  for (int i = 0; i < ph::kChannels; ++i) {
    std::int32_t raw = (s_->enabled & (1 << i)) ? encodeRaw(s_->v_per_v, s_->gain[i]) : 0x800000;
    r[6 + 3 * i] = static_cast<std::uint8_t>(raw >> 16);
    r[7 + 3 * i] = static_cast<std::uint8_t>(raw >> 8);
    r[8 + 3 * i] = static_cast<std::uint8_t>(raw);
  }
  std::size_t n = s_->malformed ? 7 : sizeof r;
  std::copy(r, r + std::min(n, max), buf);
  return std::min(n, max);
}

}  // namespace metabench::testing
