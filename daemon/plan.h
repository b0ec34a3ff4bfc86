// A test method becomes a plan: a list of steps that can be printed, checked against limits and dry-run
// before anything moves. The run engine executes plans; methods only build them and analyse the result.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/records.h"
#include "daemon/safety.h"

namespace metabench::daemon {

enum class StepKind {
  kMove,       // move to target at speed, sampling; verify arrival
  kMoveUntil,  // move towards target until force >= until_force_n (once armed); stop there
  kTare,       // zero the gauge at the present load
  kHold,       // stay, sampling, for hold_s
  kHome,       // seek the stage's home reference, sampling, until it reports homed and at rest
  kCycle,      // repeat `body` once per cycle, cycles first..last_cycle; the run's observer ends it early
};
const char* stepKindName(StepKind kind);

struct Step {
  StepKind kind = StepKind::kMove;
  Phase phase = Phase::kSetup;
  double target_mm = 0;
  bool relative_to_contact = false;  // target is measured from the contact found by an earlier kMoveUntil
  double speed_mm_s = 0;
  double until_force_n = 0;
  double hold_s = 0;
  bool record = true;  // samples of this step go to storage
  std::string label;
  // kMoveUntil: the stop position becomes the contact position (approach); kMove: the target does, on
  // arrival (a known engagement point, e.g. a mechanism's handle at rest).
  bool sets_contact = false;
  // kMoveUntil only:
  bool must_trigger = false;          // reaching the target without the condition fails the run
  std::optional<double> arm_below_n;  // the condition arms only once force < arm_below_n (e.g. past a snap)
  // A turning point: the first time, the step moves until its condition and the stop position (relative to
  // contact) becomes the run's turning point; once a turning point is known (later cycles, or a resumed run)
  // the step is a plain move to it.
  bool sets_turn = false;
  // kMove, kMoveUntil: the run's observer may end the step early (RunObserver::endStep()): the stage stops
  // where it is and the plan goes on.
  bool observer_ends = false;
  // kCycle only: the steps of one cycle and the last cycle number (the first is 0, or where a resumed run
  // continues).
  std::vector<Step> body;
  std::int32_t last_cycle = 0;

  nlohmann::json toJson() const;
};

// Step builders, so plans read as what they do.
Step moveStep(Phase phase, double target_mm, bool relative_to_contact, double speed_mm_s, std::string label,
              bool record = true);
// Seeks contact: moves towards target_mm until force >= contact_force_n; fails without contact.
Step approachStep(double target_mm, double speed_mm_s, double contact_force_n, std::string label);
// Moves towards a target relative to contact, stopping early once force < arm_below_n has been seen and force
// has risen back to until_force_n (e.g. just past a bistable spring's second stable state).
Step pushUntilStep(Phase phase, double target_mm, double speed_mm_s, double until_force_n, double arm_below_n,
                   std::string label);
Step tareStep();
Step homeStep();
Step holdStep(Phase phase, double hold_s, std::string label);
Step cycleStep(std::vector<Step> body, std::int32_t last_cycle, std::string label);

// Which cycles of a cycling run keep their raw samples. The others are summarised by the observer only; the
// last keep_last of them before the run ends (back to the newest kept cycle) are kept as well.
struct RawPolicy {
  std::int32_t every = 0;  // 0: logarithmic (cycles 0-10, 20, 30 .. 100, 200 .. 1000, 2000 ..); N: every Nth
  std::int32_t keep_last = 20;
  bool keeps(std::int32_t cycle) const;
};

// Which cycles of a cycling run the camera tracks, and how often it grabs then. Rendering and tracking a
// 1280 x 720 frame costs about 10 ms of wall time, so a durability run of a mechanism tracks some cycles at a
// few frames each rather than every frame of every cycle; the other cycles have no path error.
struct TrackPolicy {
  bool cycles_only =
      false;  // false: the whole run at the [tracking] rate (every plan but a cycling mechanism's)
  std::int32_t every =
      0;  // which cycles: 0 logarithmic as RawPolicy (0-10, 20, 30 .. 100, 200 ..), N every Nth
  double frame_rate_hz = 0;  // grabs per second during a tracked cycle; 0 = the [tracking] (camera) rate
  // The run measures with the camera (a motion run's paths): losing it ends the run. Otherwise camera
  // errors are events and the run goes on untracked.
  bool required = false;
  // Whether the camera grabs in `cycle` (-1: outside the cycles).
  bool tracks(std::int32_t cycle) const;
};

struct Plan {
  std::vector<Step> steps;
  RunLimits limits;
  double sample_rate_hz = 1000;
  double frame_compliance_mm_per_n = 0;  // for the deflection column
  double arrival_tolerance_mm = 0.005;
  // The steepest force–displacement slope the prediction expects along the plan (specimen in series with
  // the load frame), for the dry run's overshoot rule; 0 = not predicted (the rule is not applied).
  double max_stiffness_n_per_mm = 0;
  RawPolicy raw;  // for kCycle steps
  TrackPolicy track;

  nlohmann::json toJson() const;
  // Total stage travel of the plan assuming contact at `contact_mm` (for progress and time estimates).
  double pathLengthMm(double start_mm, double contact_mm) const;
};

// Where a resumed cycling run continues: its clock, sample numbering, cycle and turning point.
struct ResumePoint {
  std::int32_t next_cycle = 0;
  std::int64_t next_seq = 0;
  double t_offset_s = 0;          // the run clock at the resumption
  std::optional<double> turn_mm;  // relative to contact
  std::int64_t next_frame = 0;    // the first tracks frame number of the resumed execution
};

class Bench;

// The checks every plan passes before anything moves (at submission and again at execution): the run limits
// against the machine limits, a recording rate, and the overshoot rule for every moving step at the rate the
// safety supervisor checks readings (Bench::checkRateHz). Empty when the plan may run, else the reason.
std::string checkPlan(const Plan& plan, Bench& bench);

}  // namespace metabench::daemon
