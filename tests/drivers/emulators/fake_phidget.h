// An in-process PhidgetBridge 1046 behind the HidChannel seam (no uhid/hidraw on CI machines): answers the
// output report, produces input reports at the data interval from a bridge ratio, injects faults.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <vector>

#include "drivers/phidget_bridge/phidget_protocol.h"
#include "drivers/transport/hid_channel.h"

namespace metabench::testing {

// State shared between the test and the channel objects it hands out (one per open()).
struct PhidgetDeviceState {
  std::mutex mutex;
  double v_per_v = 0;  // bridge output of the emulated load cell
  std::atomic<bool> unplugged{false};
  std::atomic<bool> silent{false};                // no reports (a firmware hang)
  std::atomic<bool> malformed{false};             // short reports
  std::vector<std::vector<std::uint8_t>> writes;  // output reports received, including the id byte
  int enabled = 0;
  std::array<int, drivers::phidget::kChannels> gain{1, 1, 1, 1};
  int interval_ms = 8;
};

class FakePhidgetChannel final : public drivers::transport::HidChannel {
 public:
  explicit FakePhidgetChannel(std::shared_ptr<PhidgetDeviceState> state);
  drivers::Status writeReport(const std::uint8_t* report, std::size_t size) override;
  drivers::Result<std::size_t> readReport(std::uint8_t* buffer, std::size_t max, int timeout_ms) override;
  std::string describe() const override { return "fake PhidgetBridge"; }

  // Raw 24-bit code for a bridge ratio at a gain (inverse of phidget::voltsPerVolt), clamped.
  static std::int32_t encodeRaw(double v_per_v, int gain);

 private:
  std::shared_ptr<PhidgetDeviceState> s_;
  std::chrono::steady_clock::time_point next_;
};

}  // namespace metabench::testing
