// The spring calibration's residuals (spring_fit.h).
#include "analysis/calibration/spring_fit.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include "sim/spring/spring_cell.h"

namespace metabench::analysis {

namespace {

// The predicted force along the run's path shifted by offset_mm, written to `out` (`shifted` is scratch).
void predictAlong(const sim::VirtualSpring& predictor, const std::vector<double>& path_mm, double offset_mm,
                  std::vector<double>& shifted, std::vector<double>& out) {
  if (offset_mm == 0) {
    predictor.quasiStaticForces(path_mm, out);
    return;
  }
  shifted.resize(path_mm.size());
  for (std::size_t i = 0; i < path_mm.size(); ++i) shifted[i] = path_mm[i] + offset_mm;
  predictor.quasiStaticForces(shifted, out);
}

}  // namespace

double profileContactOffsetMm(const sim::VirtualSpring& predictor, const SpringRunData& run,
                              std::vector<double>& predicted) {
  // One Gauss-Newton step from 0 on the run's own least squares: the slope of the predicted force along
  // the path (central differences over samples at least kSlopeBaseMm apart, so that the stage's
  // sub-micrometre jitter and a turn do not divide by nothing) is the derivative of every residual with
  // respect to the offset; a shift of the whole path leaves the loss model's memory as it was (it follows the
  // path's own steps), so only the elastic force moves. The step is then evaluated exactly.
  constexpr double kSlopeBaseMm = 1e-4;
  const auto& path = run.path_mm;
  const auto& force = run.force_n;
  predictor.quasiStaticForces(path, predicted);
  const std::size_t n = path.size();
  double jr = 0, jj = 0;
  for (std::size_t i = 1; i + 1 < n; ++i) {
    const double dd = path[i + 1] - path[i - 1];
    if (std::abs(dd) < kSlopeBaseMm) continue;
    const double slope = (predicted[i + 1] - predicted[i - 1]) / dd;
    jr += slope * (predicted[i] - force[i]);
    jj += slope * slope;
  }
  if (!(jj > 0)) return 0;
  const double offset = std::clamp(-jr / jj, -kMaxContactOffsetMm, kMaxContactOffsetMm);
  std::vector<double> shifted;
  predictAlong(predictor, path, offset, shifted, predicted);
  return offset;
}

FitProblem springFitProblem(const std::vector<SpringRunData>& runs, const std::vector<std::string>& fit,
                            const sim::ParamValues& fixed) {
  const sim::BistableSpringType type;
  const auto specs = type.calibrationParams("");
  const sim::ParamValues base = sim::resolveCalibration(type, "", fixed);
  FitProblem problem;
  for (const auto& name : fit) {
    const sim::ParamSpec* spec = nullptr;
    for (const auto& s : specs)
      if (s.name == name) spec = &s;
    if (!spec) throw sim::ParamError("the spring predictor has no calibration parameter '" + name + "'");
    problem.params.push_back({name, base.at(name), spec->min, spec->max, spec->min > 0});
  }
  std::size_t end = 0;
  for (const auto& run : runs) {
    end += run.force_n.size();
    problem.block_ends.push_back(end);
  }
  problem.clusters_are = "runs (each spring one print)";
  // Shared by value: the problem outlives this call.
  auto data = std::make_shared<std::vector<SpringRunData>>(runs);
  problem.residuals = [data, fit, base, end](const std::vector<double>& x, Eigen::VectorXd& r) {
    sim::ParamValues calibration = base;
    for (std::size_t j = 0; j < fit.size(); ++j) calibration[fit[j]] = x[j];
    r.resize(static_cast<Eigen::Index>(end));
    std::vector<double> predicted;
    Eigen::Index at = 0;
    for (const auto& run : *data) {
      sim::CellSpec spec = run.spec;
      spec.calibration = calibration;
      profileContactOffsetMm(*sim::springPredictorOf(spec), run, predicted);
      for (std::size_t i = 0; i < predicted.size(); ++i) r[at++] = predicted[i] - run.force_n[i];
    }
  };
  return problem;
}

}  // namespace metabench::analysis
