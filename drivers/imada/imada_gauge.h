// Imada DST/DSV force gauge over RS-232 (19200 8N1) or its FTDI USB link (256000, RTS/CTS).
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "drivers/force_gauge.h"
#include "drivers/imada/imada_protocol.h"
#include "drivers/registry.h"
#include "drivers/transport/byte_stream.h"

namespace metabench::drivers {

struct ImadaConfig {
  transport::SerialOptions serial;
  double capacity_n = 500;
  int timeout_ms = 300;
  bool o_is_ozf = false;             // what the "O" unit letter means on this capacity
  bool compression_positive = true;  // false: invert the sign the gauge sends
  double max_rate_hz = 10;
};

// Threads: one caller. open() switches to real-time mode and N, discards the "Gauge Started." banner and
// verifies a `D` reply.
class ImadaGauge final : public ForceGauge {
 public:
  using Opener = std::function<std::unique_ptr<transport::ByteStream>()>;
  ImadaGauge(std::string role, ImadaConfig config, sim::Clock& clock, Opener opener);

  Result<ForceSample> read() override;
  Status tare() override;
  double capacityN() const override { return config_.capacity_n; }
  double maxRateHz() const override { return config_.max_rate_hz; }

 protected:
  void doOpen() override;
  void doClose() noexcept override;

 private:
  Result<imada::Reply> transact(std::string_view command);

  ImadaConfig config_;
  sim::Clock& clock_;
  Opener opener_;
  std::unique_ptr<transport::ByteStream> stream_;
  std::unique_ptr<transport::LineReader> lines_;
};

std::unique_ptr<Device> createImada(const std::string& role, config::Section& options,
                                    const DriverContext& ctx);

}  // namespace metabench::drivers
