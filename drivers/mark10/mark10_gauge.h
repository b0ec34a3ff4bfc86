// Mark-10 Series 5/7 force gauge over serial (USB virtual COM port or RS-232), polled or streaming (AOUT).
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "drivers/force_gauge.h"
#include "drivers/mark10/mark10_protocol.h"
#include "drivers/registry.h"
#include "drivers/transport/byte_stream.h"

namespace metabench::drivers {

struct Mark10Config {
  transport::SerialOptions serial;  // default 115200 8N1
  double capacity_n = 500;
  mark10::Unit unit = mark10::Unit::kN;  // unit the gauge is switched to at open; readings convert anyway
  int timeout_ms = 300;                  // per reading
  int stream_per_s = 0;     // 0: poll with ?C; n: AOUTn streaming, read() returns every line in order
  double max_rate_hz = 50;  // polled rate the gauge sustains
};

// Threads: one caller (see ForceGauge). The gauge acknowledges no setting command, so open() verifies the
// link with a reading and every reading carries its unit, which is converted whatever the gauge shows.
class Mark10Gauge final : public ForceGauge {
 public:
  using Opener = std::function<std::unique_ptr<transport::ByteStream>()>;
  Mark10Gauge(std::string role, Mark10Config config, sim::Clock& clock, Opener opener);

  Result<ForceSample> read() override;
  Status tare() override;
  double capacityN() const override { return config_.capacity_n; }
  double maxRateHz() const override;

  // Streaming: AOUTn on; read() then returns the newest line that has arrived (older queued lines are
  // skipped and counted: the supervisor must see the current force, not a backlog). Errors as read().
  Status startStreaming(int per_s);
  Status stopStreaming();
  bool streaming() const { return streaming_; }
  // Lines that did not parse since open (garbage, partial, unknown units), for diagnostics.
  long rejectedLines() const { return rejected_; }
  // Streamed lines superseded by a newer one before they were read.
  long skippedLines() const { return skipped_; }

 protected:
  void doOpen() override;
  void doClose() noexcept override;

 private:
  Result<ForceSample> nextReading(int timeout_ms);
  Status send(std::string_view command);

  Mark10Config config_;
  sim::Clock& clock_;
  Opener opener_;
  std::unique_ptr<transport::ByteStream> stream_;
  std::unique_ptr<transport::LineReader> lines_;
  bool streaming_ = false;
  long rejected_ = 0;
  long skipped_ = 0;
};

std::unique_ptr<Device> createMark10(const std::string& role, config::Section& options,
                                     const DriverContext& ctx);

}  // namespace metabench::drivers
