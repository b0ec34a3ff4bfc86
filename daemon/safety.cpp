// The safety supervisor.
#include "daemon/safety.h"

#include <cmath>
#include <sstream>

#include <spdlog/spdlog.h>

#include "daemon/format.h"

namespace metabench::daemon {

namespace {

std::int64_t steadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

}  // namespace

SafetySupervisor::SafetySupervisor(drivers::LinearStage& stage, const drivers::ForceGauge& gauge,
                                   config::SafetyConfig config)
    : stage_(stage), gauge_(gauge), config_(config) {
  watchdog_ = std::thread([this] { watchdogLoop(); });
}

SafetySupervisor::~SafetySupervisor() {
  stop_watchdog_ = true;
  if (watchdog_.joinable()) watchdog_.join();
}

double SafetySupervisor::machineMaxForceN() const {
  double cap = gauge_.capacityN();
  if (config_.max_force_n > 0) cap = std::min(cap, config_.max_force_n);
  return cap;
}

drivers::TravelLimits SafetySupervisor::machineTravel() const {
  drivers::TravelLimits t = stage_.travel();
  t.min_mm += config_.travel_margin_mm;
  t.max_mm -= config_.travel_margin_mm;
  return t;
}

std::string SafetySupervisor::validate(const RunLimits& limits) const {
  double machine_force = machineMaxForceN();
  if (!(limits.max_force_n > 0)) return "max_force_n must be positive";
  if (limits.max_force_n > machine_force) {
    return "max_force_n " + fmt(limits.max_force_n, 6) + " N exceeds the bench force limit " +
           fmt(machine_force, 6) + " N (gauge '" + gauge_.name() + "' capacity " +
           fmt(gauge_.capacityN(), 6) + " N)";
  }
  // The window a run may occupy is the stage's whole travel; the margin applies to move targets (move()).
  drivers::TravelLimits t = stage_.travel();
  if (limits.min_position_mm < t.min_mm || limits.max_position_mm > t.max_mm) {
    return "travel window [" + fmt(limits.min_position_mm, 6) + ", " + fmt(limits.max_position_mm, 6) +
           "] mm exceeds stage '" + stage_.name() + "' travel [" + fmt(t.min_mm, 6) + ", " +
           fmt(t.max_mm, 6) + "] mm";
  }
  if (!(limits.max_speed_mm_s > 0) || limits.max_speed_mm_s > t.max_speed_mm_s) {
    return "speed " + fmt(limits.max_speed_mm_s, 6) + " mm/s is outside (0, " + fmt(t.max_speed_mm_s, 6) +
           "] mm/s of stage '" + stage_.name() + "'";
  }
  return "";
}

StopDistance SafetySupervisor::stopDistance(double speed_mm_s, double check_rate_hz) const {
  drivers::TravelLimits t = stage_.travel();
  double decel = t.stop_decel_mm_s2 > 0 ? t.stop_decel_mm_s2 : config_.stop_decel_mm_s2;
  double latency = t.stop_latency_s > 0 ? t.stop_latency_s : config_.stop_latency_ms * 1e-3;
  double v = std::abs(speed_mm_s);
  StopDistance d;
  d.between_checks_mm = check_rate_hz > 0 ? v / check_rate_hz : INFINITY;
  d.latency_mm = v * latency;
  d.braking_mm = v * v / (2 * decel);
  return d;
}

std::string SafetySupervisor::checkOvershoot(double speed_mm_s, double check_rate_hz,
                                             double stiffness_n_per_mm, double max_force_n) const {
  StopDistance d = stopDistance(speed_mm_s, check_rate_hz);
  double overshoot = std::abs(stiffness_n_per_mm) * d.total();
  double allowed = config_.overshoot_margin_pct / 100.0 * max_force_n;
  if (!(overshoot <= allowed) || !(max_force_n + overshoot <= gauge_.capacityN())) {
    return "at " + fmt(speed_mm_s, 6) + " mm/s with readings checked at " + fmt(check_rate_hz, 6) +
           " Hz the stage can travel " + fmt(d.total(), 6) + " mm past a limit reading (" +
           fmt(d.between_checks_mm, 6) + " mm between checks, " + fmt(d.latency_mm, 6) +
           " mm stop latency, " + fmt(d.braking_mm, 6) + " mm braking); with the predicted stiffness " +
           fmt(stiffness_n_per_mm, 6) + " N/mm the force could overshoot max_force_n " + fmt(max_force_n, 6) +
           " N by " + fmt(overshoot, 6) + " N, more than the " + fmt(config_.overshoot_margin_pct, 6) +
           " % margin (" + fmt(allowed, 6) + " N) or the gauge capacity " + fmt(gauge_.capacityN(), 6) +
           " N; lower the speed or raise [bench] sample_rate_hz";
  }
  return "";
}

void SafetySupervisor::observe(const drivers::ForceSample& force,
                               const drivers::StageStatus& stage) noexcept {
  std::lock_guard lock(mutex_);
  live_.valid = true;
  live_.force_n = force.force_n;
  live_.overload = force.overload;
  live_.position_mm = stage.position_mm;
  live_.moving = stage.moving;
  live_.t_s = force.t.mono_s;
}

LiveReading SafetySupervisor::live() const {
  std::lock_guard lock(mutex_);
  return live_;
}

void SafetySupervisor::arm(const RunLimits& limits) {
  {
    std::lock_guard lock(mutex_);
    limits_ = limits;
  }
  last_feed_ns_ = steadyNs();
  armed_ = true;
}

void SafetySupervisor::disarm() {
  armed_ = false;
}

drivers::Status SafetySupervisor::move(double target_mm, double speed_mm_s) {
  if (estopped_)
    return drivers::DeviceError{drivers::Errc::kNotReady, "emergency stop is latched: " + estopReason()};
  RunLimits limits;
  {
    std::lock_guard lock(mutex_);
    limits = limits_;
  }
  if (!armed_) return drivers::DeviceError{drivers::Errc::kNotReady, "no run limits are armed"};
  drivers::TravelLimits t = machineTravel();
  if (!std::isfinite(target_mm) || target_mm < std::max(t.min_mm, limits.min_position_mm) ||
      target_mm > std::min(t.max_mm, limits.max_position_mm)) {
    return drivers::DeviceError{drivers::Errc::kOutOfRange, "target " + fmt(target_mm, 6) +
                                                                " mm is outside the run's travel window [" +
                                                                fmt(limits.min_position_mm, 6) + ", " +
                                                                fmt(limits.max_position_mm, 6) + "] mm"};
  }
  if (!(speed_mm_s > 0) || speed_mm_s > std::min(t.max_speed_mm_s, limits.max_speed_mm_s)) {
    return drivers::DeviceError{drivers::Errc::kOutOfRange,
                                "speed " + fmt(speed_mm_s, 6) + " mm/s is not allowed"};
  }
  return stage_.moveTo(target_mm, speed_mm_s);
}

drivers::Status SafetySupervisor::home() {
  if (estopped_)
    return drivers::DeviceError{drivers::Errc::kNotReady, "emergency stop is latched: " + estopReason()};
  if (!armed_) return drivers::DeviceError{drivers::Errc::kNotReady, "no run limits are armed"};
  return stage_.home();
}

std::optional<Trip> SafetySupervisor::check(const drivers::ForceSample& force, double position_mm,
                                            std::chrono::steady_clock::time_point read_time, double age_s) {
  if (!armed_.load(std::memory_order_relaxed)) return std::nullopt;
  // Hot path: compare first, build strings only when tripping.
  const RunLimits& l = limits_;  // written only between runs (arm), read only by the sampler during one
  Trip trip;
  const bool recovery = l.recovery_ceiling_n > 0;
  const bool outside = position_mm < l.min_position_mm - 1e-6 || position_mm > l.max_position_mm + 1e-6;
  if (recovery && std::abs(force.force_n) > l.recovery_ceiling_n) {
    // Recovery off a loaded specimen: the force may start above the run limits (stale-reading and overload
    // included, the gauge is saturated); it must not rise.
    trip = {"force-limit", "force " + fmt(force.force_n, 6) + " N rose above " +
                               fmt(l.recovery_ceiling_n, 6) + " N during a recovery move"};
  } else if (!recovery && age_s * 1e3 > config_.max_reading_age_ms) {
    trip = {"stale-reading", "gauge '" + gauge_.name() + "' reading is " + fmt(age_s * 1e3, 6) +
                                 " ms old when checked (limit " + fmt(config_.max_reading_age_ms, 6) +
                                 " ms)"};
  } else if (!recovery && force.overload) {
    trip = {"overload", "gauge '" + gauge_.name() + "' reports overload at " + fmt(force.force_n, 6) + " N"};
  } else if (!recovery && std::abs(force.force_n) > l.max_force_n) {
    trip = {"force-limit",
            "force " + fmt(force.force_n, 6) + " N exceeds max_force_n " + fmt(l.max_force_n, 6) + " N"};
  } else if (outside) {
    trip = {"travel-limit", "position " + fmt(position_mm, 6) + " mm is outside the " +
                                (recovery ? "recovery move's" : "run's") + " travel window [" +
                                fmt(l.min_position_mm, 6) + ", " + fmt(l.max_position_mm, 6) + "] mm"};
  } else if (estopped_.load(std::memory_order_relaxed)) {
    stage_.stop();
    return Trip{"estop", estopReason(), 0};
  } else {
    return std::nullopt;
  }
  stage_.stop();
  trip.latency_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - read_time).count();
  latch(trip);
  return trip;
}

Trip SafetySupervisor::deviceFault(const std::string& detail) noexcept {
  stage_.stop();
  Trip trip{"device-fault", detail, 0};
  latch(trip);
  return trip;
}

void SafetySupervisor::latch(Trip trip) noexcept {
  try {
    std::lock_guard lock(mutex_);
    if (!estopped_) estop_reason_ = trip.kind + ": " + trip.detail;
    last_trip_ = trip;
  } catch (...) {
  }
  estopped_ = true;
  spdlog::warn("safety: {}: {}", trip.kind, trip.detail);
}

void SafetySupervisor::estop(const std::string& reason, const char* kind) noexcept {
  // Latch first: from this instant no move is accepted and the sampler sees the stop as an e-stop.
  latch(Trip{kind, reason, 0});
  stage_.stop();
}

std::string SafetySupervisor::estopReason() const {
  std::lock_guard lock(mutex_);
  return estop_reason_;
}

bool SafetySupervisor::resetEstop() {
  auto st = stage_.status();
  if (st.ok() && st.value().alarm) return false;
  std::lock_guard lock(mutex_);
  estopped_ = false;
  estop_reason_.clear();
  return true;
}

void SafetySupervisor::feedWatchdog() noexcept {
  last_feed_ns_.store(steadyNs(), std::memory_order_relaxed);
}

std::optional<Trip> SafetySupervisor::lastTrip() const {
  std::lock_guard lock(mutex_);
  return last_trip_;
}

void SafetySupervisor::watchdogLoop() {
  // Real time on purpose: a hung device call stalls simulated time too, so only the wall clock sees it.
  const auto limit_ns = static_cast<std::int64_t>(config_.watchdog_ms * 1e6);
  while (!stop_watchdog_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    if (!armed_ || estopped_) continue;
    std::int64_t silent = steadyNs() - last_feed_ns_.load(std::memory_order_relaxed);
    if (silent > limit_ns) {
      estop("sampler silent for " + fmt(silent * 1e-6, 6) + " ms (limit " + fmt(config_.watchdog_ms, 6) +
                " ms)",
            "watchdog");
    }
  }
}

}  // namespace metabench::daemon
