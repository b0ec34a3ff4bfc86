// Plans as data.
#include "daemon/plan.h"

#include <cmath>
#include <sstream>

#include "daemon/bench.h"

namespace metabench::daemon {

const char* stepKindName(StepKind kind) {
  switch (kind) {
    case StepKind::kMove: return "move";
    case StepKind::kMoveUntil: return "move-until";
    case StepKind::kTare: return "tare";
    case StepKind::kHold: return "hold";
    case StepKind::kHome: return "home";
    case StepKind::kCycle: return "cycle";
  }
  return "unknown";
}

nlohmann::json Step::toJson() const {
  nlohmann::json j{{"kind", stepKindName(kind)}, {"phase", phaseName(phase)}, {"label", label}};
  if (kind == StepKind::kMove || kind == StepKind::kMoveUntil) {
    j["target_mm"] = target_mm;
    j["relative_to_contact"] = relative_to_contact;
    j["speed_mm_s"] = speed_mm_s;
    if (observer_ends) j["observer_ends"] = true;
    if (kind == StepKind::kMove && sets_contact) j["sets_contact"] = true;
  }
  if (kind == StepKind::kMoveUntil) {
    j["until_force_n"] = until_force_n;
    j["sets_contact"] = sets_contact;
    j["must_trigger"] = must_trigger;
    if (arm_below_n) j["arm_below_n"] = *arm_below_n;
    if (sets_turn) j["sets_turn"] = true;
  }
  if (kind == StepKind::kHold) j["hold_s"] = hold_s;
  if (kind == StepKind::kCycle) {
    j["last_cycle"] = last_cycle;
    nlohmann::json steps = nlohmann::json::array();
    for (const auto& s : body) steps.push_back(s.toJson());
    j["body"] = steps;
  }
  j["record"] = record;
  return j;
}

Step moveStep(Phase phase, double target_mm, bool relative_to_contact, double speed_mm_s, std::string label,
              bool record) {
  Step s;
  s.kind = StepKind::kMove;
  s.phase = phase;
  s.target_mm = target_mm;
  s.relative_to_contact = relative_to_contact;
  s.speed_mm_s = speed_mm_s;
  s.record = record;
  s.label = std::move(label);
  return s;
}

Step approachStep(double target_mm, double speed_mm_s, double contact_force_n, std::string label) {
  Step s = moveStep(Phase::kApproach, target_mm, false, speed_mm_s, std::move(label));
  s.kind = StepKind::kMoveUntil;
  s.until_force_n = contact_force_n;
  s.sets_contact = true;
  s.must_trigger = true;
  return s;
}

Step pushUntilStep(Phase phase, double target_mm, double speed_mm_s, double until_force_n, double arm_below_n,
                   std::string label) {
  Step s = moveStep(phase, target_mm, true, speed_mm_s, std::move(label));
  s.kind = StepKind::kMoveUntil;
  s.until_force_n = until_force_n;
  s.arm_below_n = arm_below_n;
  return s;
}

Step homeStep() {
  Step s;
  s.kind = StepKind::kHome;
  s.phase = Phase::kSetup;
  s.record = false;
  s.label = "home";
  return s;
}

Step holdStep(Phase phase, double hold_s, std::string label) {
  Step s;
  s.kind = StepKind::kHold;
  s.phase = phase;
  s.hold_s = hold_s;
  s.label = std::move(label);
  return s;
}

Step cycleStep(std::vector<Step> body, std::int32_t last_cycle, std::string label) {
  Step s;
  s.kind = StepKind::kCycle;
  s.phase = Phase::kCycle;
  s.body = std::move(body);
  s.last_cycle = last_cycle;
  s.label = std::move(label);
  return s;
}

bool RawPolicy::keeps(std::int32_t cycle) const {
  if (cycle < 0) return true;
  if (every > 0) return cycle % every == 0;
  if (cycle <= 10) return true;
  std::int32_t decade = 10;
  while (decade <= cycle / 10) decade *= 10;  // the largest power of ten <= cycle
  return cycle % decade == 0;
}

bool TrackPolicy::tracks(std::int32_t cycle) const {
  if (!cycles_only) return true;
  return cycle >= 0 && RawPolicy{every, 0}.keeps(cycle);
}

Step tareStep() {
  Step s;
  s.kind = StepKind::kTare;
  s.record = false;
  s.label = "tare gauge";
  return s;
}

nlohmann::json Plan::toJson() const {
  nlohmann::json steps_json = nlohmann::json::array();
  for (const auto& s : steps) steps_json.push_back(s.toJson());
  nlohmann::json j{{"steps", steps_json},
                   {"sample_rate_hz", sample_rate_hz},
                   {"frame_compliance_mm_per_n", frame_compliance_mm_per_n},
                   {"max_stiffness_n_per_mm", max_stiffness_n_per_mm},
                   {"raw", {{"every", raw.every}, {"keep_last", raw.keep_last}}},
                   {"limits",
                    {{"max_force_n", limits.max_force_n},
                     {"min_position_mm", limits.min_position_mm},
                     {"max_position_mm", limits.max_position_mm},
                     {"max_speed_mm_s", limits.max_speed_mm_s}}}};
  if (track.cycles_only)
    j["track"] = {{"cycles_only", true}, {"every", track.every}, {"frame_rate_hz", track.frame_rate_hz}};
  return j;
}

double Plan::pathLengthMm(double start_mm, double contact_mm) const {
  double x = start_mm, total = 0;
  for (const auto& s : steps) {
    if (s.kind == StepKind::kCycle) {  // one cycle's worth
      for (const auto& b : s.body) {
        if (b.kind != StepKind::kMove && b.kind != StepKind::kMoveUntil) continue;
        double target = b.target_mm + (b.relative_to_contact ? contact_mm : 0);
        total += std::abs(target - x);
        x = target;
      }
      continue;
    }
    if (s.kind != StepKind::kMove && s.kind != StepKind::kMoveUntil) continue;
    double target = s.sets_contact ? contact_mm : s.target_mm + (s.relative_to_contact ? contact_mm : 0);
    total += std::abs(target - x);
    x = target;
  }
  return total;
}

std::string checkPlan(const Plan& plan, Bench& bench) {
  if (std::string why = bench.safety().validate(plan.limits); !why.empty()) return why;
  if (!(plan.sample_rate_hz > 0) || !std::isfinite(plan.sample_rate_hz))
    return "the recording rate must be a positive number of Hz";
  if (plan.sample_rate_hz > bench.gauge().maxRateHz()) {
    std::ostringstream out;
    out << "sample_rate_hz " << plan.sample_rate_hz << " Hz exceeds the gauge's " << bench.gauge().maxRateHz()
        << " Hz";
    return out.str();
  }
  if (plan.max_stiffness_n_per_mm <= 0) return "";
  double rate = bench.checkRateHz(plan.sample_rate_hz);
  std::vector<const Step*> moving;
  for (const auto& step : plan.steps) {
    moving.push_back(&step);
    for (const auto& b : step.body) moving.push_back(&b);
  }
  for (const Step* step : moving) {
    if (step->kind != StepKind::kMove && step->kind != StepKind::kMoveUntil) continue;
    if (std::string why = bench.safety().checkOvershoot(step->speed_mm_s, rate, plan.max_stiffness_n_per_mm,
                                                        plan.limits.max_force_n);
        !why.empty()) {
      return "dry run, step '" + step->label + "': " + why;
    }
  }
  return "";
}

}  // namespace metabench::daemon
