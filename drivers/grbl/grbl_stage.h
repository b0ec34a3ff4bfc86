// A lead-screw rig driven by GRBL 1.1 firmware (Arduino + stepper shield) over USB serial, 115200 8N1.
#pragma once

#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "drivers/grbl/grbl_protocol.h"
#include "drivers/linear_stage.h"
#include "drivers/registry.h"
#include "drivers/transport/byte_stream.h"

namespace metabench::drivers {

struct GrblConfig {
  transport::SerialOptions serial;
  char axis = 'X';
  double min_mm = 0;
  double max_mm = 100;
  double max_speed_mm_s = 10;
  bool use_jog = true;          // $J= jogs (stop = jog cancel, position kept) or G1 moves (stop = feed hold)
  bool homing_required = true;  // refuse moves until $H succeeded (GRBL starts in Alarm with homing on)
  int timeout_ms = 300;
};

// Threads: one caller for everything but stop(), which any thread may call (one real-time byte).
class GrblStage final : public LinearStage {
 public:
  using Opener = std::function<std::unique_ptr<transport::ByteStream>()>;
  GrblStage(std::string role, GrblConfig config, sim::Clock& clock, Opener opener);

  Status home() override;
  Status moveTo(double position_mm, double speed_mm_s) override;
  void stop() noexcept override;
  Result<StageStatus> status() override;
  TravelLimits travel() const override;

 protected:
  void doOpen() override;
  void doClose() noexcept override;

 private:
  Result<grbl::StatusReport> query();
  Status command(const std::string& line);  // waits for ok / error:N
  Status writeBytes(std::string_view bytes);
  void noteAsync(const grbl::Line& line);

  GrblConfig config_;
  sim::Clock& clock_;
  Opener opener_;
  std::unique_ptr<transport::ByteStream> stream_;
  std::unique_ptr<transport::LineReader> lines_;
  std::mutex write_mutex_;
  bool homed_ = false;
  bool homing_ = false;
  std::string last_alarm_;
  std::string last_state_;
};

std::unique_ptr<Device> createGrbl(const std::string& role, config::Section& options,
                                   const DriverContext& ctx);

}  // namespace metabench::drivers
