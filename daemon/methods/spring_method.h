// The `spring` test method: approach to contact, a displacement-controlled stroke through both stable states
// of a bistable spring and back, with a force limit; results compared with the simulator's prediction.
#pragma once

#include "analysis/spring/spring_features.h"
#include "daemon/methods/method.h"
#include "sim/spring/spring_model.h"

namespace metabench::daemon {

class SpringMethod final : public Method {
 public:
  std::string name() const override { return "spring"; }
  std::string summary() const override {
    return "bistable spring characterization: charge/trigger force, stroke, energies";
  }
  const std::vector<sim::ParamSpec>& params() const override;
  Prepared prepare(const SpecimenInfo& specimen, const sim::ParamValues& given, Bench& bench) const override;
  void mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench,
             const ResumePoint* resume) const override;
  std::vector<ResultRow> analyse(const SpecimenInfo& specimen, const Prepared& prepared,
                                 const RunSamples& samples) const override;
  RecordingAnalysis analyseRecording(const SpecimenInfo& specimen, const RunSamples& samples) const override;
  Repredicted repredict(const SpecimenInfo& specimen, const nlohmann::json& params,
                        bool imported) const override;
};

// The calibrated predictor of a specimen (its model, bit-cell unless it names another, with the specimen's
// calibration applied). Throws MethodError.
std::unique_ptr<sim::VirtualSpring> specimenSpringPredictor(const SpecimenInfo& specimen);
// The predicted push to travel_mm (<= 0: the model's travel) and back, analysed.
analysis::SpringPrediction predictSpecimenSpring(const SpecimenInfo& specimen, double travel_mm);

// What a spring stroke is predicted to do, bench aside: the prediction, where the push turns, the peak.
struct SpringAlong {
  analysis::SpringPrediction prediction;  // to travel_mm and back
  analysis::SpringPrediction along;       // to the predicted turn and back: what the run should record
  bool stop_early = false;  // the push stops past the snap (pushUntilStep) rather than at travel
  double arm_below_n = 0;
  double predicted_stop_mm = 0;  // where the push is predicted to turn (relative to contact)
  double predicted_peak_n = 0;
};
// `p` as for planSpringStroke; travel_mm and stop_force_n are filled in when automatic (0). Throws
// MethodError.
SpringAlong predictSpringAlong(const SpecimenInfo& specimen, sim::ParamValues& p);

// The basis of every plan that strokes a bistable spring (the spring test, durability cycling): the
// prediction, the run limits and what the dry run checked.
struct SpringStroke : SpringAlong {
  double k_series = 0;  // steepest predicted slope in series with the frame (overshoot rule)
  RunLimits limits;
  nlohmann::json dry_run;
};
// `p` holds the stroke parameters of the spring method (speed_mm_s, approach_speed_mm_s, max_force_n,
// travel_mm, stop_force_n, contact_force_n, start_mm, search_mm, sample_rate_hz), resolved; their automatic
// values (0 / -1e9) are filled in. Throws MethodError.
SpringStroke planSpringStroke(const SpecimenInfo& specimen, sim::ParamValues& p, Bench& bench);
// Simulated bench only (else empty): the virtual specimen's hidden truth along the stroke.
std::vector<ResultRow> springTruthRows(const SpecimenInfo& specimen, const SpringStroke& stroke,
                                       const sim::ParamValues& p, Bench& bench);
std::vector<ResultRow> springRows(const analysis::SpringQuantities& q, const std::string& source);
// The spring method's parameters that describe one stroke (shared with durability cycling).
const std::vector<sim::ParamSpec>& springStrokeParams();

// Result names and units of a spring test, in display order.
struct SpringQuantity {
  const char* name;
  const char* unit;
};
const std::vector<SpringQuantity>& springQuantityNames();

}  // namespace metabench::daemon
