// The `motion` test method: a printed mechanism whose handle the stage drives through a pin in a slot, from
// rest through the stroke and back, tracked by the camera; each tracked marker's path is compared with the
// simulator's predicted vertex path after one similarity alignment (README "The `motion` method").
#pragma once

#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "daemon/methods/method.h"
#include "sim/mechanism/slot.h"

namespace metabench::daemon {

class MotionMethod final : public Method {
 public:
  std::string name() const override { return "motion"; }
  std::string summary() const override {
    return "mechanism driven through its stroke and back, markers tracked: path error after alignment, "
           "handle force";
  }
  const std::vector<sim::ParamSpec>& params() const override;
  Prepared prepare(const SpecimenInfo& specimen, const sim::ParamValues& given, Bench& bench) const override;
  void mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench,
             const ResumePoint* resume) const override;
  std::vector<ResultRow> analyse(const SpecimenInfo& specimen, const Prepared& prepared,
                                 const RunSamples& samples) const override;
  std::unique_ptr<RunObserver> observer(const SpecimenInfo& specimen,
                                        const Prepared& prepared) const override;
  // The run's prediction along its frozen stroke_mm with the specimen's calibration (no bench needed).
  Repredicted repredict(const SpecimenInfo& specimen, const nlohmann::json& params,
                        bool imported) const override;
};

// What driving a mechanism's handle through its stroke needs, shared by the motion and the durability method:
// the parameters resolved and checked against the bench, the prediction, and a plan with its limits, rate
// and stiffness but without steps (each method adds its own and runs checkPlan).
struct MechanismStroke {
  // params (rest_mm, stroke_mm, max_force_n and sample_rate_hz resolved), predicted_curve ({"push", "return",
  // "paths", "outline"}), predicted, truth (simulated bench), dry_run.
  Prepared prepared;
  double rest_mm = 0;    // stage position where the pin holds the handle at rest
  double start_mm = 0;   // behind it by clearance_mm: tare without load
  double stroke_mm = 0;  // handle travel from rest
};
// What the simulator predicts for a mechanism specimen over a stroke, with its calibration
// (SpecimenInfo::calibration; empty: the nominal drive).
struct MechanismStrokePrediction {
  sim::mechanism::MechanismSpec mechanism;
  sim::mechanism::SlotPrediction slot;  // the nominal drive over the stroke (its samples: the curve's d)
  std::vector<int> marker_ids;          // per tracked vertex
  // {"push": [[d, f], ...], "return": [...] (calibrated only: friction against the return), "paths": per
  // vertex key {"marker_id", "path": [[d, x, y], ...]}, "outline"}; d is the stage deflection from the
  // handle's rest.
  nlohmann::json curve;
  std::vector<ResultRow> rows;  // predicted path_scale (1) and handle_force_max_n
  double peak_force_n = 0;      // largest |force| of the curves
  double max_stiffness_n_per_mm = 0;
};
// `stroke_mm` <= 0: the specimen's stroke. Throws MethodError for a specimen the simulator refuses or that
// does not converge over the stroke.
MechanismStrokePrediction predictMechanismStroke(const SpecimenInfo& specimen, double stroke_mm);

// The parameters of driving a mechanism (the motion method's): speed_mm_s, approach_speed_mm_s, rest_mm,
// clearance_mm, stroke_mm, max_force_n, sample_rate_hz.
const std::vector<sim::ParamSpec>& mechanismStrokeParams();
// `p`: resolved with at least the keys of mechanismStrokeParams() (others are kept). Checks, naming `method`
// in its messages (README "The motion method"): a mechanism specimen, a camera and [tracking], rest_mm
// (default on the simulated bench: [world] contact_mm), a simulator that converges over the stroke, the
// predicted handle force under max_force_n (0: twice the peak, at least 1 N, at most the bench limit), the
// stroke inside the stage travel, on the simulated bench every marker in the camera's view. Throws
// MethodError.
MechanismStroke planMechanismStroke(const SpecimenInfo& specimen, sim::ParamValues p, Bench& bench,
                                    const std::string& method);

// The predicted paths the observer compares with: per tracked vertex (marker) its position in the bench
// frame (mm, x along the stage axis from the handle's rest) at each handle travel s.
struct MotionPrediction {
  std::vector<int> marker_ids;                      // per tracked vertex
  std::vector<std::string> vertex_keys;             // "i_j"
  std::vector<double> s_mm;                         // increasing
  std::vector<std::vector<Eigen::Vector2d>> paths;  // [marker][sample]
};

// The prediction as the method stores it at submission (Prepared::predicted_curve["paths"]: per vertex key
// {"marker_id", "path": [[s, x, y], ...]}). Throws nlohmann::json::exception for another shape.
MotionPrediction motionPredictionFrom(const nlohmann::json& paths);

// One tracked marker observation on the run clock; `marker` indexes MotionPrediction's markers.
struct MarkerObservation {
  double t_s;
  std::int64_t frame;
  int marker;
  Eigen::Vector2d mm;
};

// The handle travel over the run clock, from the push and return samples (t increasing).
class TravelTrace {
 public:
  void add(double t_s, double travel_mm);
  // Linear between samples; NaN outside them or with fewer than two.
  double at(double t_s) const;
  bool empty() const { return t_s_.empty(); }
  void clear();

 private:
  std::vector<double> t_s_, travel_mm_;
};

// Observations paired with the prediction: each against the predicted vertex position at the handle travel
// the stage had at that instant (observations outside the trace or the predicted travel are dropped), per
// marker in observation order, with that travel.
struct PairedPaths {
  std::vector<std::vector<Eigen::Vector2d>> predicted, measured;  // [marker][pair]
  std::vector<std::vector<double>> travel_mm;                     // [marker][pair]
  std::size_t pairs() const;
};
PairedPaths pairWithPrediction(const MotionPrediction& p, const std::vector<MarkerObservation>& seen,
                               const TravelTrace& travel);

// Watches the run: the handle travel of every push/return sample, every marker observation; reports lost and
// covered markers as events as they happen, and at the end the path comparison.
class MotionObserver final : public RunObserver {
 public:
  explicit MotionObserver(MotionPrediction prediction);
  void onSample(const SampleRecord& s) override;
  CycleEnd onCycleEnd(std::int32_t, double) override { return {}; }
  nlohmann::json state() const override { return nlohmann::json::object(); }
  void restore(const nlohmann::json&) override {}
  std::vector<ResultRow> results() const override;
  void takeEvents(std::vector<EventRecord>& out) override;
  void onTracks(const TrackRecord* rows, std::size_t n) override;

 private:
  MotionPrediction p_;
  TravelTrace travel_;
  double force_max_n_ = 0;
  mutable std::mutex mutex_;  // what the capture thread writes
  std::vector<MarkerObservation> seen_, truth_;
  std::vector<char> lost_;  // per marker: lost in the last frame
  std::vector<EventRecord> pending_;
};

}  // namespace metabench::daemon
