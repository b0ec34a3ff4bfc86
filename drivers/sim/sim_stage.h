// A simulated linear stage: trapezoidal moves with speed and acceleration limits, command latency,
// position readback quantised to the encoder step, homing, travel limits, injectable faults.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "drivers/linear_stage.h"
#include "drivers/registry.h"

namespace metabench::drivers {

struct SimStageConfig {
  double min_mm = 0;
  double max_mm = 50;
  double max_speed_mm_s = 20;
  double accel_mm_s2 = 200;
  double stop_decel_mm_s2 = 2000;
  double latency_ms = 2;
  double encoder_step_mm = 0.0001;
  double start_mm = 0;
  bool homed_at_start = true;
};

class SimStage final : public LinearStage {
 public:
  SimStage(std::string role, SimStageConfig config, sim::World& world);

  Status home() override;
  Status moveTo(double position_mm, double speed_mm_s) override;
  void stop() noexcept override;
  Result<StageStatus> status() override;
  TravelLimits travel() const override;

  // Fault injection for tests: the next calls fail with this error until cleared.
  void injectFault(Errc code, std::string detail);
  void clearFault();
  // Counts stop() calls (tests assert that the supervisor stopped the stage).
  int stopCount() const { return stop_count_.load(); }
  double lastStopTime() const { return last_stop_s_.load(); }

 protected:
  void doOpen() override;
  void doClose() noexcept override;

 private:
  Status checkFault() const;

  SimStageConfig config_;
  sim::World& world_;
  std::atomic<bool> homed_;
  std::atomic<int> stop_count_{0};
  std::atomic<double> last_stop_s_{-1};
  mutable std::mutex fault_mutex_;
  std::optional<DeviceError> fault_;
};

std::unique_ptr<Device> createSimStage(const std::string& role, config::Section& options, const DriverContext& ctx);

}  // namespace metabench::drivers
