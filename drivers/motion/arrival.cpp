// Arrival verification for every stage driver.
#include "drivers/motion/arrival.h"

#include <cmath>
#include <cstdio>
#include <string>

namespace metabench::drivers::motion {
namespace {
std::string mm(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4f", v);
  return buf;
}
}  // namespace

Status checkMove(const TravelLimits& limits, double position_mm, double speed_mm_s) {
  if (!std::isfinite(position_mm) || !limits.contains(position_mm)) {
    return DeviceError{Errc::kOutOfRange, "target " + mm(position_mm) + " mm is outside travel [" +
                                              mm(limits.min_mm) + ", " + mm(limits.max_mm) +
                                              "] mm; nothing sent"};
  }
  if (!std::isfinite(speed_mm_s) || speed_mm_s <= 0 || speed_mm_s > limits.max_speed_mm_s) {
    return DeviceError{Errc::kOutOfRange, "speed " + mm(speed_mm_s) + " mm/s is outside (0, " +
                                              mm(limits.max_speed_mm_s) + "] mm/s; nothing sent"};
  }
  return okStatus();
}

Result<StageStatus> waitForArrival(LinearStage& stage, const ArrivalOptions& o, sim::Clock& clock) {
  double deadline = clock.now_s() + o.timeout_s;
  // A drive may report idle for a moment right after the command: require one "moving" or a position
  // already at the target before trusting "idle".
  double idle_away_since = -1;
  for (;;) {
    if (o.cancel && o.cancel->load()) {
      stage.stop();
      return DeviceError{Errc::kFault, "motion cancelled; stage stopped"};
    }
    auto st = stage.status();
    if (!st) {
      stage.stop();
      return st.error();
    }
    const StageStatus& s = st.value();
    if (s.alarm) {
      stage.stop();
      return DeviceError{Errc::kFault, "stage alarm: " + s.alarm_text + " at " + mm(s.position_mm) + " mm"};
    }
    if (!s.moving) {
      if (!o.target_mm) return s;
      if (std::abs(s.position_mm - *o.target_mm) <= o.tolerance_mm) return s;
      double now = clock.now_s();
      if (idle_away_since < 0) idle_away_since = now;
      if (now - idle_away_since >= o.settle_s) {
        return DeviceError{Errc::kFault, "stage stopped at " + mm(s.position_mm) + " mm, target " +
                                             mm(*o.target_mm) + " mm (stalled or interrupted)"};
      }
    } else {
      idle_away_since = -1;
    }
    if (clock.now_s() >= deadline) {
      stage.stop();
      std::string where = "at " + mm(s.position_mm) + " mm";
      if (!s.moving && o.target_mm) {
        return DeviceError{Errc::kFault, "stage stopped " + where + ", target " + mm(*o.target_mm) +
                                             " mm (stalled or interrupted)"};
      }
      return DeviceError{Errc::kTimeout,
                         "stage did not arrive within " + mm(o.timeout_s) + " s (" + where + ")"};
    }
    clock.sleepFor(o.poll_s);
  }
}

}  // namespace metabench::drivers::motion
