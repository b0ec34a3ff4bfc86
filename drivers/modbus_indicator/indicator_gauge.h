// A Modbus (RTU or TCP) weighing indicator or load-cell transmitter used as a force gauge.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "drivers/force_gauge.h"
#include "drivers/modbus_indicator/indicator_protocol.h"
#include "drivers/registry.h"
#include "drivers/transport/register_client.h"

namespace metabench::drivers {

struct IndicatorConfig {
  transport::ModbusOptions modbus;
  indicator::RegisterMap map;
  double newtons_per_count = 1;  // raw value x this = newtons (e.g. 0.00980665 for a 1 g display step)
  bool compression_positive = true;
  double capacity_n = 1000;
  double max_rate_hz = 50;
};

// Threads: one caller. Tare writes the map's command; without one, tare is done in software (offset).
class IndicatorGauge final : public ForceGauge {
 public:
  using Opener = std::function<std::unique_ptr<transport::RegisterClient>()>;
  IndicatorGauge(std::string role, IndicatorConfig config, sim::Clock& clock, Opener opener);

  Result<ForceSample> read() override;
  Status tare() override;
  double capacityN() const override { return config_.capacity_n; }
  double maxRateHz() const override { return config_.max_rate_hz; }

 protected:
  void doOpen() override;
  void doClose() noexcept override;

 private:
  Result<double> readNewtons();

  IndicatorConfig config_;
  sim::Clock& clock_;
  Opener opener_;
  std::unique_ptr<transport::RegisterClient> client_;
  double software_tare_n_ = 0;
};

std::unique_ptr<Device> createModbusIndicator(const std::string& role, config::Section& options,
                                              const DriverContext& ctx);

}  // namespace metabench::drivers
