// PhidgetBridge glue: configure the channel, skip the first (invalid) sample, convert V/V to newtons.
#include "drivers/phidget_bridge/phidget_gauge.h"

#include <chrono>
#include <cmath>

namespace metabench::drivers {

PhidgetBridgeGauge::PhidgetBridgeGauge(std::string role, PhidgetBridgeConfig config, sim::Clock& clock,
                                       Opener opener)
    : ForceGauge(std::move(role), "phidget-bridge"),
      config_(std::move(config)),
      clock_(clock),
      opener_(std::move(opener)) {}

int PhidgetBridgeGauge::timeoutMs() const {
  return config_.timeout_ms > 0 ? config_.timeout_ms : 4 * config_.data_interval_ms + 50;
}

void PhidgetBridgeGauge::doOpen() {
  channel_ = opener_();
  std::array<int, phidget::kChannels> gains{1, 1, 1, 1};
  gains[config_.channel] = config_.gain;
  auto payload = phidget::encodeOutput(static_cast<std::uint8_t>(1u << config_.channel), gains,
                                       config_.data_interval_ms);
  if (!payload) throw DeviceSetupError("phidget-bridge: invalid gain or data interval");
  std::uint8_t report[1 + phidget::kOutputReportSize] = {0x00};  // unnumbered report: id byte 0
  std::copy(payload->begin(), payload->end(), report + 1);
  if (auto s = channel_->writeReport(report, sizeof report); !s) {
    std::string why = s.error().describe();
    channel_.reset();
    throw DeviceSetupError("phidget-bridge: cannot configure the bridge (" + why + ")");
  }
  first_sample_ = true;
  tare_v_per_v_ = 0;
  auto v = nextVoltsPerVolt();
  if (!v && v.error().code != Errc::kFault) {
    std::string why = v.error().describe();
    channel_.reset();
    throw DeviceSetupError("phidget-bridge: no sample after enabling channel " +
                           std::to_string(config_.channel) + " (" + why + ")");
  }
}

void PhidgetBridgeGauge::doClose() noexcept {
  if (channel_) {
    std::uint8_t report[1 + phidget::kOutputReportSize] = {0x00, 0x00, 0x00,
                                                           0x00, 125,  0};  // all channels off
    (void)channel_->writeReport(report, sizeof report);
  }
  channel_.reset();
}

Result<double> PhidgetBridgeGauge::nextVoltsPerVolt() {
  using Steady = std::chrono::steady_clock;
  auto deadline = Steady::now() + std::chrono::milliseconds(timeoutMs());
  std::uint8_t buf[64];
  for (;;) {
    int left = static_cast<int>(
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Steady::now()).count());
    if (left <= 0) {
      return DeviceError{Errc::kTimeout, "no new sample on channel " + std::to_string(config_.channel) +
                                             " within " + std::to_string(timeoutMs()) + " ms"};
    }
    auto n = channel_->readReport(buf, sizeof buf, left);
    if (!n) return n.error();
    auto rep = phidget::decodeInput(buf, n.value());
    if (!rep)
      return DeviceError{Errc::kProtocol, "malformed input report (" + std::to_string(n.value()) + " bytes)"};
    int ch = config_.channel;
    if (!(rep->new_data & (1u << ch))) continue;  // a report without data for our channel
    if (!(rep->enabled & (1u << ch))) return DeviceError{Errc::kProtocol, "channel reports itself disabled"};
    if (rep->gain[ch] != config_.gain) {
      return DeviceError{Errc::kProtocol, "channel gain is " + std::to_string(rep->gain[ch]) +
                                              ", configured " + std::to_string(config_.gain)};
    }
    if (first_sample_) {  // the first sample after enabling a channel is invalid (libphidget quirk)
      first_sample_ = false;
      continue;
    }
    if ((rep->error & (1u << ch)) || phidget::saturated(rep->raw[ch], config_.gain)) {
      return DeviceError{Errc::kFault, "bridge input saturated on channel " + std::to_string(ch)};
    }
    return phidget::voltsPerVolt(rep->raw[ch], config_.gain);
  }
}

Result<ForceSample> PhidgetBridgeGauge::read() {
  if (auto s = requireReady(); !s) return s.error();
  auto v = nextVoltsPerVolt();
  if (!v) {
    if (v.error().code == Errc::kFault) {  // saturation: report an overload reading, not a missing one
      ForceSample s;
      s.force_n = std::copysign(config_.capacity_n, config_.newtons_per_v_per_v);
      s.overload = true;
      s.t = {clock_.now_s(), clock_.wall_ms()};
      return s;
    }
    return v.error();
  }
  ForceSample s;
  s.force_n = (v.value() - config_.zero_v_per_v - tare_v_per_v_) * config_.newtons_per_v_per_v;
  s.overload = std::abs(s.force_n) > config_.capacity_n;
  s.t = {clock_.now_s(), clock_.wall_ms()};
  return s;
}

Status PhidgetBridgeGauge::tare() {
  if (auto s = requireReady(); !s) return s;
  auto v = nextVoltsPerVolt();
  if (!v) return v.error();
  tare_v_per_v_ = v.value() - config_.zero_v_per_v;
  return okStatus();
}

std::unique_ptr<Device> createPhidgetBridge(const std::string& role, config::Section& o,
                                            const DriverContext& ctx) {
  PhidgetBridgeConfig c;
  c.hid.path = o.string("hid_path", "");
  c.hid.vendor_id = static_cast<std::uint16_t>(o.integer("vendor_id", phidget::kVendorId, 0, 0xFFFF));
  c.hid.product_id = static_cast<std::uint16_t>(o.integer("product_id", phidget::kProductId, 0, 0xFFFF));
  c.hid.serial = o.string("serial", "");
  c.channel = static_cast<int>(o.integer("channel", 0, 0, 3));
  c.gain = static_cast<int>(o.integer("gain", 128, 1, 128));
  if (!phidget::gainCode(c.gain)) throw o.error("gain", "must be one of 1, 8, 16, 32, 64, 128");
  c.data_interval_ms = static_cast<int>(o.integer("data_interval_ms", 8, 8, 1000));
  if (c.data_interval_ms % 8 != 0) throw o.error("data_interval_ms", "must be a multiple of 8 ms");
  c.newtons_per_v_per_v = o.requireNumber("newtons_per_v_per_v", -1e12, 1e12);
  if (c.newtons_per_v_per_v == 0) throw o.error("newtons_per_v_per_v", "must not be zero");
  c.zero_v_per_v = o.number("zero_v_per_v", 0, -1, 1);
  c.capacity_n = o.number("capacity_n", c.capacity_n, 1e-3, 1e7);
  c.timeout_ms = static_cast<int>(o.integer("timeout_ms", 0, 0, 60000));
#if defined(METABENCH_WITH_HID)
  auto hid = c.hid;
  return std::make_unique<PhidgetBridgeGauge>(role, c, ctx.clock, [hid] { return transport::openHid(hid); });
#else
  throw o.error("driver", "phidget-bridge needs a build with METABENCH_WITH_HID");
#endif
}

}  // namespace metabench::drivers
