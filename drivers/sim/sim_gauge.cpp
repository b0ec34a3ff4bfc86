// Simulated force gauge.
#include "drivers/sim/sim_gauge.h"

#include <algorithm>
#include <cmath>

namespace metabench::drivers {

SimGauge::SimGauge(std::string role, SimGaugeConfig config, sim::World& world)
    : ForceGauge(std::move(role), "sim-gauge"),
      config_(config),
      world_(world),
      rng_(config.seed),
      noise_(0.0, config.noise_n > 0 ? config.noise_n : 1e-300) {}

void SimGauge::doOpen() { tare_n_ = 0; }
void SimGauge::doClose() noexcept {}

void SimGauge::injectFault(Errc code, std::string detail) {
  std::lock_guard lock(fault_mutex_);
  fault_ = DeviceError{code, std::move(detail)};
}

void SimGauge::clearFault() {
  std::lock_guard lock(fault_mutex_);
  fault_.reset();
}

double SimGauge::rawForce() {
  double f = world_.forceAt(world_.clock().now_s()) + config_.offset_n;
  if (config_.noise_n > 0) f += noise_(rng_);
  return f;
}

Result<ForceSample> SimGauge::read() {
  if (auto s = requireReady(); !s) return s.error();
  {
    std::lock_guard lock(fault_mutex_);
    if (fault_) return *fault_;
  }
  ForceSample sample;
  double f = rawForce() - tare_n_;
  sample.overload = std::abs(f) > config_.capacity_n;
  f = std::clamp(f, -config_.capacity_n * 1.1, config_.capacity_n * 1.1);  // the display saturates
  sample.force_n = std::round(f / config_.resolution_n) * config_.resolution_n;
  sample.t = {world_.clock().now_s(), world_.clock().wall_ms()};
  return sample;
}

Status SimGauge::tare() {
  if (auto s = requireReady(); !s) return s;
  {
    std::lock_guard lock(fault_mutex_);
    if (fault_) return *fault_;
  }
  tare_n_ = world_.forceAt(world_.clock().now_s()) + config_.offset_n;
  return okStatus();
}

std::unique_ptr<Device> createSimGauge(const std::string& role, config::Section& options, const DriverContext& ctx) {
  if (!ctx.world) throw options.error("driver", "sim-gauge needs the simulated world ([world] in the bench config)");
  SimGaugeConfig c;
  c.capacity_n = options.number("capacity_n", c.capacity_n, 1e-3, 1e6);
  c.resolution_n = options.number("resolution_n", c.resolution_n, 1e-9, 100);
  c.noise_n = options.number("noise_n", c.noise_n, 0, 100);
  c.offset_n = options.number("offset_n", c.offset_n, -1e4, 1e4);
  c.max_rate_hz = options.number("max_rate_hz", c.max_rate_hz, 1, 1e6);
  c.seed = static_cast<std::uint64_t>(options.integer("seed", 7, 0, INT64_MAX));
  return std::make_unique<SimGauge>(role, c, *ctx.world);
}

}  // namespace metabench::drivers
