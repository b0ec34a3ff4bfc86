// The mechanism calibration's residuals (mechanism_fit.h).
#include "analysis/calibration/mechanism_fit.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "analysis/calibration/calibration_problem.h"
#include "sim/mechanism/align.h"
#include "sim/mechanism/mechanism_cell.h"
#include "sim/mechanism/slot_calibration.h"

namespace metabench::analysis {

namespace {

namespace mech = sim::mechanism;

struct Rigid {
  Eigen::Matrix2d rotation = Eigen::Matrix2d::Identity();
  Eigen::Vector2d translation = Eigen::Vector2d::Zero();
};

// The rotation and shift that take `from` closest to `to` (least squares, no scale, no reflection).
Rigid alignRigid(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to) {
  Rigid r;
  if (from.empty()) return r;
  Eigen::Vector2d pc = Eigen::Vector2d::Zero(), qc = Eigen::Vector2d::Zero();
  for (std::size_t k = 0; k < from.size(); ++k) {
    pc += from[k];
    qc += to[k];
  }
  pc /= static_cast<double>(from.size());
  qc /= static_cast<double>(from.size());
  double dot = 0, cross = 0;
  for (std::size_t k = 0; k < from.size(); ++k) {
    const Eigen::Vector2d p = from[k] - pc, q = to[k] - qc;
    dot += p.dot(q);
    cross += p.x() * q.y() - p.y() * q.x();
  }
  const double a = (dot == 0 && cross == 0) ? 0.0 : std::atan2(cross, dot);
  r.rotation << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  r.translation = qc - r.rotation * pc;
  return r;
}

mech::CalibratedSlot driveOf(const MechanismRunData& run, const sim::ParamValues& calibration) {
  if (!run.table) throw std::invalid_argument("run " + std::to_string(run.run_id) + " is not prepared");
  return mech::CalibratedSlot(*run.table, mech::slotCalibrationOf(calibration));
}

std::vector<Eigen::Vector2d> predictedPoints(const MechanismRunData& run, const mech::CalibratedSlot& drive) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(run.observations.size());
  for (const auto& o : run.observations) out.push_back(drive.trackedAt(o.d_mm)[o.marker]);
  return out;
}

std::vector<Eigen::Vector2d> measuredPoints(const MechanismRunData& run) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(run.observations.size());
  for (const auto& o : run.observations) out.push_back(o.mm);
  return out;
}

}  // namespace

void prepareMechanismRun(MechanismRunData& run) {
  const std::string name = "run " + std::to_string(run.run_id);
  if (!(run.stroke_mm > 0) || !std::isfinite(run.stroke_mm))
    throw std::invalid_argument(name + ": its stroke_mm is not a positive number");
  const mech::MechanismSpec m = sim::mechanismOf(run.spec);
  for (const auto& o : run.observations) {
    if (o.marker < 0 || static_cast<std::size_t>(o.marker) >= m.track.size())
      throw std::invalid_argument(name + ": marker index " + std::to_string(o.marker) +
                                  " is not one of the file's " + std::to_string(m.track.size()) +
                                  " tracked vertices");
  }
  if (run.observations.size() < 3)
    throw std::invalid_argument(name + " has only " + std::to_string(run.observations.size()) +
                                " tracked marker positions on its push and return");
  if (run.forces.size() < 20)
    throw std::invalid_argument(name + " has only " + std::to_string(run.forces.size()) +
                                " force samples on its push and return");
  run.table = std::make_shared<const mech::SlotPrediction>(sim::calibrationTableOf(run.spec, run.stroke_mm));
  double peak = 0;
  for (const auto& s : run.table->forward)
    if (s.converged && s.s_mm <= run.stroke_mm) peak = std::max(peak, std::abs(s.force_n));
  run.force_scale_n = std::max(peak, 1e-3);
}

std::size_t mechanismResidualCount(const MechanismRunData& run) {
  return 2 * run.observations.size() + run.forces.size();
}

std::vector<double> mechanismResiduals(const MechanismRunData& run, const sim::ParamValues& calibration) {
  const mech::CalibratedSlot drive = driveOf(run, calibration);
  const auto predicted = predictedPoints(run, drive);
  const auto measured = measuredPoints(run);
  const Rigid t = alignRigid(predicted, measured);
  std::vector<double> r;
  r.reserve(mechanismResidualCount(run));
  const double path_pct = 100.0 / run.stroke_mm, force_pct = 100.0 / run.force_scale_n;
  for (std::size_t k = 0; k < predicted.size(); ++k) {
    const Eigen::Vector2d e = t.rotation * predicted[k] + t.translation - measured[k];
    r.push_back(path_pct * e.x());
    r.push_back(path_pct * e.y());
  }
  for (const auto& s : run.forces)
    r.push_back(force_pct * (drive.gaugeForce(s.d_mm, s.direction) - s.force_n));
  return r;
}

MechanismErrors mechanismErrors(const MechanismRunData& run, const sim::ParamValues& calibration) {
  const mech::CalibratedSlot drive = driveOf(run, calibration);
  const auto predicted = predictedPoints(run, drive);
  const auto measured = measuredPoints(run);
  MechanismErrors e;
  e.path_rms_mm = mech::rms(mech::alignSimilarity(predicted, measured), predicted, measured);
  const Rigid t = alignRigid(predicted, measured);
  double sum = 0;
  for (std::size_t k = 0; k < predicted.size(); ++k)
    sum += (t.rotation * predicted[k] + t.translation - measured[k]).squaredNorm();
  e.path_rigid_rms_mm = predicted.empty() ? 0 : std::sqrt(sum / predicted.size());
  sum = 0;
  for (const auto& s : run.forces) {
    const double d = drive.gaugeForce(s.d_mm, s.direction) - s.force_n;
    sum += d * d;
  }
  e.force_rms_n = run.forces.empty() ? 0 : std::sqrt(sum / run.forces.size());
  return e;
}

MechanismComparison mechanismComparison(const MechanismRunData& run, const sim::ParamValues& calibration) {
  const mech::CalibratedSlot drive = driveOf(run, calibration);
  const auto predicted = predictedPoints(run, drive);
  const Rigid t = alignRigid(predicted, measuredPoints(run));
  MechanismComparison out;
  out.force_n.reserve(run.forces.size());
  for (const auto& s : run.forces) out.force_n.push_back(drive.gaugeForce(s.d_mm, s.direction));
  out.predicted_mm.reserve(predicted.size());
  for (const auto& p : predicted) out.predicted_mm.push_back(t.rotation * p + t.translation);
  return out;
}

namespace {

// The residuals of every run, the path part divided by `path_scale` and the force part by `force_scale`.
FitProblem buildProblem(const std::vector<MechanismRunData>& runs, const std::vector<std::string>& fit,
                        const sim::ParamValues& base, double path_scale, double force_scale) {
  const sim::MechanismType type;
  FitProblem problem;
  problem.params = calibrationFitParameters(type.calibrationParams("slot-drive"), base, fit, "slot-drive");
  const std::size_t count = stackRunResiduals(
      problem, runs,
      [](const MechanismRunData& run) {
        if (!run.table) throw std::invalid_argument("run " + std::to_string(run.run_id) + " is not prepared");
        return mechanismResidualCount(run);
      },
      fit, base,
      // A value the predictor refuses (a bound missed by rounding) throws sim::ParamError: not a point to
      // step to.
      [path_scale, force_scale](const MechanismRunData& run, const sim::ParamValues& calibration,
                                double* out) {
        const std::vector<double> one = mechanismResiduals(run, calibration);
        const std::size_t paths = 2 * run.observations.size();
        for (std::size_t k = 0; k < one.size(); ++k) out[k] = one[k] / (k < paths ? path_scale : force_scale);
      });
  if (count == 0) throw std::invalid_argument("the runs have no residuals");
  problem.clusters_are = "runs (each mechanism one print)";
  return problem;
}

}  // namespace

MechanismWeights mechanismWeights(const std::vector<MechanismRunData>& runs,
                                  const std::vector<std::string>& fit, const sim::ParamValues& fixed) {
  const sim::MechanismType type;
  const sim::ParamValues base = sim::resolveCalibration(type, "slot-drive", fixed);
  FitOptions options;
  options.huber_k = 0;
  options.max_iterations = 30;
  const FitResult first = fitLeastSquares(buildProblem(runs, fit, base, 1, 1), options);
  sim::ParamValues at = base;
  for (std::size_t j = 0; j < first.names.size(); ++j) at[first.names[j]] = first.value[j];
  double path = 0, force = 0;
  std::size_t paths = 0, forces = 0;
  for (const auto& run : runs) {
    const auto r = mechanismResiduals(run, at);
    const std::size_t n = 2 * run.observations.size();
    for (std::size_t k = 0; k < r.size(); ++k) (k < n ? path : force) += r[k] * r[k];
    paths += n;
    forces += r.size() - n;
  }
  MechanismWeights w;
  // Floors: a quantity fitted to (nearly) nothing is not weighted beyond 0.001 % of its scale.
  w.path_pct = std::max(paths ? std::sqrt(path / paths) : 1.0, 1e-3);
  w.force_pct = std::max(forces ? std::sqrt(force / forces) : 1.0, 1e-3);
  return w;
}

FitProblem mechanismFitProblem(const std::vector<MechanismRunData>& runs, const std::vector<std::string>& fit,
                               const sim::ParamValues& fixed, const MechanismWeights& weights) {
  const sim::MechanismType type;
  const sim::ParamValues base = sim::resolveCalibration(type, "slot-drive", fixed);
  return buildProblem(runs, fit, base, weights.path_pct, weights.force_pct);
}

}  // namespace metabench::analysis
