// A test method becomes a plan: a list of steps that can be printed, checked against limits and dry-run
// before anything moves. The run engine executes plans; methods only build them and analyse the result.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/records.h"
#include "daemon/safety.h"

namespace metabench::daemon {

enum class StepKind {
  kMove,       // move to target at speed, sampling; verify arrival
  kMoveUntil,  // move towards target until |force| >= until_force_n; stop there and record contact
  kTare,       // zero the gauge at the present load
  kHold,       // stay, sampling, for hold_s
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

  nlohmann::json toJson() const;
};

struct Plan {
  std::vector<Step> steps;
  RunLimits limits;
  double sample_rate_hz = 1000;
  double frame_compliance_mm_per_n = 0;  // for the deflection column
  double arrival_tolerance_mm = 0.005;

  nlohmann::json toJson() const;
  // Total stage travel of the plan assuming contact at `contact_mm` (for progress and time estimates).
  double pathLengthMm(double start_mm, double contact_mm) const;
};

}  // namespace metabench::daemon
