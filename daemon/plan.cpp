// Plans as data.
#include "daemon/plan.h"

#include <cmath>

namespace metabench::daemon {

const char* stepKindName(StepKind kind) {
  switch (kind) {
    case StepKind::kMove: return "move";
    case StepKind::kMoveUntil: return "move-until";
    case StepKind::kTare: return "tare";
    case StepKind::kHold: return "hold";
  }
  return "unknown";
}

nlohmann::json Step::toJson() const {
  nlohmann::json j{{"kind", stepKindName(kind)}, {"phase", phaseName(phase)}, {"label", label}};
  if (kind == StepKind::kMove || kind == StepKind::kMoveUntil) {
    j["target_mm"] = target_mm;
    j["relative_to_contact"] = relative_to_contact;
    j["speed_mm_s"] = speed_mm_s;
  }
  if (kind == StepKind::kMoveUntil) j["until_force_n"] = until_force_n;
  if (kind == StepKind::kHold) j["hold_s"] = hold_s;
  j["record"] = record;
  return j;
}

nlohmann::json Plan::toJson() const {
  nlohmann::json steps_json = nlohmann::json::array();
  for (const auto& s : steps) steps_json.push_back(s.toJson());
  return {{"steps", steps_json},
          {"sample_rate_hz", sample_rate_hz},
          {"frame_compliance_mm_per_n", frame_compliance_mm_per_n},
          {"limits",
           {{"max_force_n", limits.max_force_n},
            {"min_position_mm", limits.min_position_mm},
            {"max_position_mm", limits.max_position_mm},
            {"max_speed_mm_s", limits.max_speed_mm_s}}}};
}

double Plan::pathLengthMm(double start_mm, double contact_mm) const {
  double x = start_mm, total = 0;
  for (const auto& s : steps) {
    if (s.kind != StepKind::kMove && s.kind != StepKind::kMoveUntil) continue;
    double target =
        s.kind == StepKind::kMoveUntil ? contact_mm : s.target_mm + (s.relative_to_contact ? contact_mm : 0);
    total += std::abs(target - x);
    x = target;
  }
  return total;
}

}  // namespace metabench::daemon
