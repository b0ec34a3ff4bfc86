// The spring calibration's residuals (spring_fit.h).
#include "analysis/calibration/spring_fit.h"

#include <memory>

#include "sim/spring/spring_cell.h"

namespace metabench::analysis {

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
      sim::springPredictorOf(spec)->quasiStaticForces(run.path_mm, predicted);
      for (std::size_t i = 0; i < predicted.size(); ++i) r[at++] = predicted[i] - run.force_n[i];
    }
  };
  return problem;
}

}  // namespace metabench::analysis
