// A load cell on one channel of a PhidgetBridge 1046 (USB HID), calibrated to newtons from config.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "drivers/force_gauge.h"
#include "drivers/phidget_bridge/phidget_protocol.h"
#include "drivers/registry.h"
#include "drivers/transport/hid_channel.h"

namespace metabench::drivers {

struct PhidgetBridgeConfig {
  transport::HidOptions hid;
  int channel = 0;
  int gain = 128;
  int data_interval_ms = 8;
  double newtons_per_v_per_v = 0;  // required: load-cell sensitivity (rated load / rated output in V/V)
  double zero_v_per_v = 0;         // bridge output at no load
  double capacity_n = 100;
  int timeout_ms = 0;  // 0: 4 data intervals + 50 ms
};

// Threads: one caller. read() returns the next new sample of the channel (at the data interval).
class PhidgetBridgeGauge final : public ForceGauge {
 public:
  using Opener = std::function<std::unique_ptr<transport::HidChannel>()>;
  PhidgetBridgeGauge(std::string role, PhidgetBridgeConfig config, sim::Clock& clock, Opener opener);

  Result<ForceSample> read() override;
  Status tare() override;
  double capacityN() const override { return config_.capacity_n; }
  double maxRateHz() const override { return 1000.0 / config_.data_interval_ms; }

 protected:
  void doOpen() override;
  void doClose() noexcept override;

 private:
  Result<double> nextVoltsPerVolt();
  int timeoutMs() const;

  PhidgetBridgeConfig config_;
  sim::Clock& clock_;
  Opener opener_;
  std::unique_ptr<transport::HidChannel> channel_;
  double tare_v_per_v_ = 0;
  bool first_sample_ = true;
};

std::unique_ptr<Device> createPhidgetBridge(const std::string& role, config::Section& options,
                                            const DriverContext& ctx);

}  // namespace metabench::drivers
