// The mechanism calibration's residuals: the calibrated slot drive (sim/mechanism/slot_calibration.h) along
// each motion run's own recorded stage deflections against its tracked marker positions and its handle force.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "analysis/calibration/fit.h"
#include "sim/cells/cell_type.h"
#include "sim/mechanism/slot.h"

namespace metabench::analysis {

// A gauge sample of the push or the return: stage deflection from the handle's rest, force, direction.
struct MechanismForceSample {
  double d_mm = 0;
  double force_n = 0;
  int direction = 0;  // +1 push, -1 return
};

// A tracked marker position (the tracker's plane frame, mm) at the stage deflection of its frame.
struct MechanismObservation {
  int marker = 0;  // index in the file's track order
  double d_mm = 0;
  Eigen::Vector2d mm = Eigen::Vector2d::Zero();
};

// One run as the fit sees it. prepareMechanismRun() fills `table` and `force_scale_n`.
struct MechanismRunData {
  std::int64_t run_id = 0;
  sim::CellSpec spec;  // resolved, its calibration ignored
  double stroke_mm = 0;
  std::vector<MechanismForceSample> forces;
  std::vector<MechanismObservation> observations;
  std::shared_ptr<const sim::mechanism::SlotPrediction> table;  // the nominal drive a CalibratedSlot needs
  double force_scale_n = 0;  // the nominal largest |handle force| over the stroke (at least 1e-3 N)
};

// Solves the run's nominal table and its force scale. Throws std::invalid_argument (sim::ParamError included)
// for a spec the simulator refuses, a stroke that is not positive, a marker index the file does not track,
// fewer than 3 observations or 20 force samples.
void prepareMechanismRun(MechanismRunData& run);

// Residuals of one prepared run for `calibration` (missing values: the identity), in %: per observation the
// x and y of (R p + t - q) / stroke, p the calibrated predicted vertex at the observation's deflection, q the
// tracked position, R and t the rotation and shift that fit all of the run's predicted to its tracked points
// best (the tracker's frame is not the prediction's; no scale: the size of the paths is the print's); then
// per force sample (predicted - measured) / force_scale_n. A 1 % path error (of the stroke) weighs as much as
// a 1 % force error (of the peak). Throws sim::ParamError for a calibration out of range.
std::vector<double> mechanismResiduals(const MechanismRunData& run, const sim::ParamValues& calibration);
std::size_t mechanismResidualCount(const MechanismRunData& run);

// How far one run's measurement is from a calibration's prediction, in the measured units.
struct MechanismErrors {
  double path_rms_mm = 0;        // after one similarity (the motion method's comparison: scale absorbed)
  double path_rigid_rms_mm = 0;  // after rotation and shift only (the paths' size counts)
  double force_rms_n = 0;        // predicted - measured handle force over the push and return samples
};
MechanismErrors mechanismErrors(const MechanismRunData& run, const sim::ParamValues& calibration);

// One prepared run beside a calibration's prediction, for the calibration report: the gauge force predicted
// at each force sample (run.forces' deflection and direction), and per observation the predicted vertex
// after the rotation and shift that fit all of them to the tracked ones best (the tracker's frame, mm; the
// alignment of mechanismResiduals and of path_rigid_rms_mm). Throws as mechanismErrors.
struct MechanismComparison {
  std::vector<double> force_n;                // per run.forces
  std::vector<Eigen::Vector2d> predicted_mm;  // per run.observations
};
MechanismComparison mechanismComparison(const MechanismRunData& run, const sim::ParamValues& calibration);

// How much each quantity's residuals scatter about the best equally weighted fit (% of the stroke for the
// paths, % of the peak force for the force; at least 0.001 each): the tracker sees the paths far more
// precisely than a print's own hinge scatter lets the force follow a batch calibration, so equal weights
// would let the force's print-to-print error pull the paths' parameters. Fits once, plainly (no Huber loss,
// from the identity). Throws as fitLeastSquares and mechanismFitProblem.
struct MechanismWeights {
  double path_pct = 1;
  double force_pct = 1;
};
MechanismWeights mechanismWeights(const std::vector<MechanismRunData>& runs,
                                  const std::vector<std::string>& fit, const sim::ParamValues& fixed);

// Residuals over every prepared run, one block per run (each run one print: the clusters), each quantity in
// units of its scatter (mechanismResiduals' path part divided by weights.path_pct, its force part by
// weights.force_pct), so that paths and force count alike. `fit` names the calibration parameters fitted (the
// problem's parameters, in this order), `fixed` the values of the others and the starts of the fitted ones.
// hinge_stiffness_factor and scale_factor are fitted in log space, compliance_mm_per_n and friction_n as
// they are. Throws sim::ParamError for an unknown name, std::invalid_argument for runs not prepared.
FitProblem mechanismFitProblem(const std::vector<MechanismRunData>& runs, const std::vector<std::string>& fit,
                               const sim::ParamValues& fixed, const MechanismWeights& weights);

}  // namespace metabench::analysis
