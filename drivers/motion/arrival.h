// Shared stage logic: argument checks before anything is sent, and arrival verification by status polling.
#pragma once

#include <atomic>
#include <optional>

#include "drivers/linear_stage.h"
#include "sim/clock.h"

namespace metabench::drivers::motion {

// kOutOfRange (naming the bound) unless the target lies within travel and 0 < speed <= max speed.
Status checkMove(const TravelLimits& limits, double position_mm, double speed_mm_s);

struct ArrivalOptions {
  std::optional<double> target_mm;  // absent: only wait until the stage is idle (homing)
  double tolerance_mm = 0.01;
  double timeout_s = 60;
  double poll_s = 0.005;
  double settle_s = 0.15;  // idle away from the target this long = stopped short (stall, interruption)
  const std::atomic<bool>* cancel = nullptr;  // set by another thread (Ctrl-C): stop and return kFault
};

// Polls status() until the stage stops moving, then checks alarm, homed (when waiting for a target) and
// position. On timeout, cancel or a transport error the stage is stopped before returning.
// Errors: kFault (alarm, stall, stopped short, cancelled), kTimeout, the status() errors.
Result<StageStatus> waitForArrival(LinearStage& stage, const ArrivalOptions& options, sim::Clock& clock);

}  // namespace metabench::drivers::motion
