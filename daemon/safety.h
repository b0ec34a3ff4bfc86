// The safety supervisor: every motion goes through it, every sample is checked by it, and its emergency stop
// is latched.
//
// Limits come in two kinds (as materials-testing software separates them): machine limits from the bench
// (gauge capacity, stage travel, bench force limit) that no method may exceed, and run limits from the method
// (max_force_n, travel window), checked before start and on every sample. A trip stops the stage at once
// (LinearStage::stop(), noexcept) and latches the e-stop; nothing moves again until resetEstop().
#pragma once

#include <atomic>
#include <chrono>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "config/bench_config.h"
#include "drivers/force_gauge.h"
#include "drivers/linear_stage.h"

namespace metabench::daemon {

struct RunLimits {
  double max_force_n = 0;      // |force| above this trips
  double min_position_mm = 0;  // stage position window of this run
  double max_position_mm = 0;
  double max_speed_mm_s = 0;
  // Recovery motion (jog, retract) off a loaded specimen: the gauge may already read above the run limits
  // or report overload; only a rise of |force| above this ceiling trips (0: normal run limits).
  double recovery_ceiling_n = 0;
};

// The newest reading any sampler took (run or idle monitor), for status and recovery decisions.
struct LiveReading {
  bool valid = false;
  double force_n = 0;
  bool overload = false;
  double position_mm = 0;
  bool moving = false;
  double t_s = 0;  // bench clock
};

// How far the stage can travel after a limit reading: between two checked readings, during the stop
// command's latency, and while decelerating.
struct StopDistance {
  double between_checks_mm = 0;
  double latency_mm = 0;
  double braking_mm = 0;
  double total() const { return between_checks_mm + latency_mm + braking_mm; }
};

struct Trip {
  std::string kind;      // force-limit, travel-limit, overload, watchdog, estop, device-fault
  std::string detail;    // with values and units
  double latency_s = 0;  // from the reading that tripped to the stop command returning (real time)
};

// Threads: check()/move() from the run's sampler thread; estop() from any thread; the watchdog runs its own.
class SafetySupervisor {
 public:
  SafetySupervisor(drivers::LinearStage& stage, const drivers::ForceGauge& gauge,
                   config::SafetyConfig config);
  ~SafetySupervisor();

  // Machine limits, combined from the devices and the bench config. machineTravel() is the stage travel less
  // the bench's travel margin: the range move targets must lie in.
  double machineMaxForceN() const;
  drivers::TravelLimits machineTravel() const;

  // Checks run limits against machine limits. Returns an empty string when they fit, else the reason.
  std::string validate(const RunLimits& limits) const;
  // The stage's worst-case travel from a limit reading to standstill at `speed_mm_s` with readings checked
  // at `check_rate_hz`.
  StopDistance stopDistance(double speed_mm_s, double check_rate_hz) const;
  // The dry-run overshoot rule: with the predicted stiffness, the force past a limit during stopDistance()
  // must stay within [safety] overshoot_margin_pct of max_force_n and the sum within the gauge capacity.
  // Empty when it holds, else the reason with figures.
  std::string checkOvershoot(double speed_mm_s, double check_rate_hz, double stiffness_n_per_mm,
                             double max_force_n) const;
  const config::SafetyConfig& config() const { return config_; }
  // Arms run limits (after validate) and starts the watchdog; disarm() at the end of a run.
  void arm(const RunLimits& limits);
  void disarm();
  bool armed() const { return armed_.load(); }

  // The only way the run engine moves the stage: checks the e-stop, the target against the run window and
  // machine travel, and the speed, then sends the move. kOutOfRange / kNotReady without moving otherwise.
  drivers::Status move(double target_mm, double speed_mm_s);
  // Homing, under the same rules: refused while the e-stop is latched or no limits are armed.
  drivers::Status home();

  // Checks one reading. On a trip: stops the stage, latches the e-stop and returns the trip.
  // `read_time` is when the reading was taken (steady clock), for the latency figure.
  // `age_s` is how old the reading is on the bench clock when checked; older than max_reading_age_ms trips.
  std::optional<Trip> check(const drivers::ForceSample& force, double position_mm,
                            std::chrono::steady_clock::time_point read_time, double age_s = 0);
  // Records the newest reading for status() (the sampler calls it once per chunk, the idle monitor per read).
  void observe(const drivers::ForceSample& force, const drivers::StageStatus& stage) noexcept;
  LiveReading live() const;
  // A device error during a run: stop and latch.
  Trip deviceFault(const std::string& detail) noexcept;

  // Latched emergency stop: idempotent, noexcept, any thread.
  void estop(const std::string& reason, const char* kind = "estop") noexcept;
  bool estopped() const { return estopped_.load(); }
  std::string estopReason() const;
  // Clears the latch. Refused (false) while the stage reports an alarm.
  bool resetEstop();

  // The sampler calls this on every loop; silence longer than watchdog_ms trips the e-stop.
  void feedWatchdog() noexcept;
  std::optional<Trip> lastTrip() const;

 private:
  void latch(Trip trip) noexcept;
  void watchdogLoop();

  drivers::LinearStage& stage_;
  const drivers::ForceGauge& gauge_;
  config::SafetyConfig config_;
  RunLimits limits_;
  std::atomic<bool> armed_{false};
  std::atomic<bool> estopped_{false};
  mutable std::mutex mutex_;
  std::optional<Trip> last_trip_;
  LiveReading live_;  // under mutex_
  std::string estop_reason_;
  std::atomic<std::int64_t> last_feed_ns_{0};
  std::atomic<bool> stop_watchdog_{false};
  std::thread watchdog_;
};

}  // namespace metabench::daemon
