// Zaber stage (ASCII protocol over serial, 115200 8N1), one axis of one device on the daisy chain.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "drivers/linear_stage.h"
#include "drivers/registry.h"
#include "drivers/transport/byte_stream.h"
#include "drivers/zaber/zaber_protocol.h"

namespace metabench::drivers {

struct ZaberConfig {
  transport::SerialOptions serial;
  int device = 1;  // daisy-chain address 1..99
  int axis = 1;
  double mm_per_step = 0.047625e-3;  // one microstep (LSM series: 0.047625 um)
  double min_mm = 0;
  double max_mm = 25;
  double max_speed_mm_s = 10;
  bool checksum = false;  // send checksums and require them on replies (comm.checksum = 1)
  int timeout_ms = 250;
};

// Threads: one caller for everything but stop(), which any thread may call; it only writes (a write lock
// of one line), its reply is skipped by message id.
class ZaberStage final : public LinearStage {
 public:
  using Opener = std::function<std::unique_ptr<transport::ByteStream>()>;
  ZaberStage(std::string role, ZaberConfig config, sim::Clock& clock, Opener opener);

  Status home() override;
  Status moveTo(double position_mm, double speed_mm_s) override;
  void stop() noexcept override;
  Result<StageStatus> status() override;
  TravelLimits travel() const override;

  // `warnings clear` (after a stall the FS flag stays until cleared).
  Status clearWarnings();
  // Relative move in mm, checked against travel from the last known position.
  Status moveBy(double delta_mm, double speed_mm_s);

 protected:
  void doOpen() override;
  void doClose() noexcept override;

 private:
  // One command and its reply, to this axis, or with `axis` = 0 to the whole device (device settings).
  Result<zaber::Message> transact(const std::string& command, int axis = -1);
  Status writeLine(const std::string& line);
  DeviceError rejection(const std::string& command, const zaber::Message& m) const;

  ZaberConfig config_;
  sim::Clock& clock_;
  Opener opener_;
  std::unique_ptr<transport::ByteStream> stream_;
  std::unique_ptr<transport::LineReader> lines_;
  std::mutex write_mutex_;
  std::atomic<int> next_id_{0};
  double last_position_mm_ = 0;
};

std::unique_ptr<Device> createZaber(const std::string& role, config::Section& options,
                                    const DriverContext& ctx);

}  // namespace metabench::drivers
