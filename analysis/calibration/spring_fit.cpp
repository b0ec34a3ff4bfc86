// The spring calibration's residuals (spring_fit.h).
#include "analysis/calibration/spring_fit.h"

#include <algorithm>
#include <cmath>

#include "analysis/calibration/calibration_problem.h"
#include "sim/spring/spring_cell.h"

namespace metabench::analysis {

double profileContactOffsetMm(const sim::VirtualSpring& predictor, const SpringRunData& run,
                              std::vector<double>& predicted) {
  // One Gauss-Newton step from 0 on the run's own least squares. A shift of the whole path leaves the loss
  // model's memory as it was (it follows the path's own steps), so only the elastic force moves, with the
  // slope of the predicted force along the path: central differences over samples at least kSlopeBaseMm
  // apart; where the path stands still (a turn, a stop) the last slope before it. The shifted force is taken
  // to first order in the offset (a few µm: exact but at the kinks), which keeps the residuals at one
  // evaluation of the predictor per run.
  constexpr double kSlopeBaseMm = 1e-4;
  const auto& path = run.path_mm;
  const auto& force = run.force_n;
  predictor.quasiStaticForces(path, predicted);
  const std::size_t n = path.size();
  std::vector<double> slope(n, 0);
  std::vector<bool> valid(n, false);
  for (std::size_t i = 1; i + 1 < n; ++i) {
    const double dd = path[i + 1] - path[i - 1];
    if (std::abs(dd) < kSlopeBaseMm) continue;
    slope[i] = (predicted[i + 1] - predicted[i - 1]) / dd;
    valid[i] = true;
  }
  // Fill the gaps: forward with the last valid slope, and the start with the first.
  std::size_t first = 0;
  while (first < n && !valid[first]) ++first;
  if (first == n) return 0;
  for (std::size_t i = 0; i < first; ++i) slope[i] = slope[first];
  for (std::size_t i = first + 1; i < n; ++i)
    if (!valid[i]) slope[i] = slope[i - 1];
  double jr = 0, jj = 0;
  for (std::size_t i = 0; i < n; ++i) {
    jr += slope[i] * (predicted[i] - force[i]);
    jj += slope[i] * slope[i];
  }
  if (!(jj > 0)) return 0;
  const double offset = std::clamp(-jr / jj, -kMaxContactOffsetMm, kMaxContactOffsetMm);
  for (std::size_t i = 0; i < n; ++i) predicted[i] += offset * slope[i];
  return offset;
}

FitProblem springFitProblem(const std::vector<SpringRunData>& runs, const std::vector<std::string>& fit,
                            const sim::ParamValues& fixed) {
  const sim::BistableSpringType type;
  const sim::ParamValues base = sim::resolveCalibration(type, "", fixed);
  FitProblem problem;
  problem.params = calibrationFitParameters(type.calibrationParams(""), base, fit, "spring");
  problem.clusters_are = "runs (each spring one print)";
  stackRunResiduals(
      problem, runs, [](const SpringRunData& run) { return run.force_n.size(); }, fit, base,
      [](const SpringRunData& run, const sim::ParamValues& calibration, double* out) {
        sim::CellSpec spec = run.spec;
        spec.calibration = calibration;
        std::vector<double> predicted;
        profileContactOffsetMm(*sim::springPredictorOf(spec), run, predicted);
        for (std::size_t i = 0; i < predicted.size(); ++i) out[i] = predicted[i] - run.force_n[i];
      });
  return problem;
}

}  // namespace metabench::analysis
