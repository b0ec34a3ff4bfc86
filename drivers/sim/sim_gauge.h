// A simulated force gauge: reads the world's specimen force with noise, quantisation, capacity and tare.
#pragma once

#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>

#include "drivers/force_gauge.h"
#include "drivers/registry.h"

namespace metabench::drivers {

struct SimGaugeConfig {
  double capacity_n = 50;
  double resolution_n = 0.001;   // display quantisation
  double noise_n = 0.003;        // standard deviation of white noise
  double offset_n = 0.0;         // zero offset before tare
  double max_rate_hz = 20000;
  std::uint64_t seed = 7;
};

class SimGauge final : public ForceGauge {
 public:
  SimGauge(std::string role, SimGaugeConfig config, sim::World& world);

  Result<ForceSample> read() override;
  Status tare() override;
  double capacityN() const override { return config_.capacity_n; }
  double maxRateHz() const override { return config_.max_rate_hz; }

  void injectFault(Errc code, std::string detail);
  void clearFault();

 protected:
  void doOpen() override;
  void doClose() noexcept override;

 private:
  double rawForce();

  SimGaugeConfig config_;
  sim::World& world_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_;
  double tare_n_ = 0;
  std::mutex fault_mutex_;
  std::optional<DeviceError> fault_;
};

std::unique_ptr<Device> createSimGauge(const std::string& role, config::Section& options, const DriverContext& ctx);

}  // namespace metabench::drivers
