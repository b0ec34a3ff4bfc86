// Simulated linear stage.
#include "drivers/sim/sim_stage.h"

#include <cmath>

namespace metabench::drivers {

SimStage::SimStage(std::string role, SimStageConfig config, sim::World& world)
    : LinearStage(std::move(role), "sim-stage"),
      config_(config),
      world_(world),
      homed_(config.homed_at_start) {}

void SimStage::doOpen() {
  world_.setPosition(config_.start_mm);
  homed_ = config_.homed_at_start;
}

void SimStage::doClose() noexcept {
  stop();
}

Status SimStage::checkFault() const {
  std::lock_guard lock(fault_mutex_);
  if (fault_) return *fault_;
  return okStatus();
}

void SimStage::injectFault(Errc code, std::string detail) {
  std::lock_guard lock(fault_mutex_);
  fault_ = DeviceError{code, std::move(detail)};
}

void SimStage::clearFault() {
  std::lock_guard lock(fault_mutex_);
  fault_.reset();
}

Status SimStage::home() {
  if (auto s = requireReady(); !s) return s;
  if (auto s = checkFault(); !s) return s;
  // Homing seeks the reference switch at min_mm; the sim arrives there at once but reports it like a move.
  world_.setPosition(config_.min_mm);
  homed_ = true;
  return okStatus();
}

Status SimStage::moveTo(double position_mm, double speed_mm_s) {
  if (auto s = requireReady(); !s) return s;
  if (!std::isfinite(position_mm) || position_mm < config_.min_mm || position_mm > config_.max_mm) {
    return DeviceError{Errc::kOutOfRange, "target " + std::to_string(position_mm) +
                                              " mm is outside travel [" + std::to_string(config_.min_mm) +
                                              ", " + std::to_string(config_.max_mm) + "] mm"};
  }
  if (!std::isfinite(speed_mm_s) || speed_mm_s <= 0 || speed_mm_s > config_.max_speed_mm_s) {
    return DeviceError{Errc::kOutOfRange, "speed " + std::to_string(speed_mm_s) + " mm/s is outside (0, " +
                                              std::to_string(config_.max_speed_mm_s) + "] mm/s"};
  }
  if (!homed_) return DeviceError{Errc::kNotReady, "stage is not homed"};
  if (auto s = checkFault(); !s) return s;
  double start = world_.clock().now_s() + config_.latency_ms * 1e-3;
  world_.commandMove(position_mm, speed_mm_s, config_.accel_mm_s2, start);
  return okStatus();
}

void SimStage::stop() noexcept {
  // A stop is honoured even when faulted or not homed: it is the one command that must always get through.
  double now = world_.clock().now_s();
  world_.commandStop(config_.stop_decel_mm_s2, now);
  stop_count_.fetch_add(1);
  last_stop_s_.store(now);
}

Result<StageStatus> SimStage::status() {
  if (auto s = requireReady(); !s) return s.error();
  if (auto s = checkFault(); !s) return s.error();
  double now = world_.clock().now_s();
  sim::Kinematics k = world_.kinematicsAt(now);
  StageStatus st;
  st.position_mm = std::round(k.position_mm / config_.encoder_step_mm) * config_.encoder_step_mm;
  st.moving = k.moving;
  st.homed = homed_;
  st.t = {now, world_.clock().wall_ms()};
  return st;
}

TravelLimits SimStage::travel() const {
  return {config_.min_mm, config_.max_mm, config_.max_speed_mm_s, config_.stop_decel_mm_s2,
          config_.latency_ms * 1e-3};
}

std::unique_ptr<Device> createSimStage(const std::string& role, config::Section& options,
                                       const DriverContext& ctx) {
  if (!ctx.world)
    throw options.error("driver", "sim-stage needs the simulated world ([world] in the bench config)");
  SimStageConfig c;
  c.min_mm = options.number("min_mm", c.min_mm, -1000, 1000);
  c.max_mm = options.number("max_mm", c.max_mm, -1000, 1000);
  if (c.max_mm <= c.min_mm) throw options.error("max_mm", "must be greater than min_mm");
  c.max_speed_mm_s = options.number("max_speed_mm_s", c.max_speed_mm_s, 1e-3, 1000);
  c.accel_mm_s2 = options.number("accel_mm_s2", c.accel_mm_s2, 1e-3, 1e5);
  c.stop_decel_mm_s2 = options.number("stop_decel_mm_s2", c.stop_decel_mm_s2, 1e-3, 1e6);
  c.latency_ms = options.number("latency_ms", c.latency_ms, 0, 1000);
  c.encoder_step_mm = options.number("encoder_step_mm", c.encoder_step_mm, 1e-7, 1);
  c.start_mm = options.number("start_mm", c.min_mm, c.min_mm, c.max_mm);
  c.homed_at_start = options.boolean("homed_at_start", c.homed_at_start);
  return std::make_unique<SimStage>(role, c, *ctx.world);
}

}  // namespace metabench::drivers
