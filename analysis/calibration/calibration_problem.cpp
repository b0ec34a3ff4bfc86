// What every calibration's FitProblem shares (calibration_problem.h).
#include "analysis/calibration/calibration_problem.h"

namespace metabench::analysis {

std::vector<FitParameter> calibrationFitParameters(const std::vector<sim::ParamSpec>& specs,
                                                   const sim::ParamValues& base,
                                                   const std::vector<std::string>& fit,
                                                   const std::string& predictor) {
  std::vector<FitParameter> params;
  for (const auto& name : fit) {
    const sim::ParamSpec* spec = nullptr;
    for (const auto& s : specs)
      if (s.name == name) spec = &s;
    if (!spec)
      throw sim::ParamError("the " + predictor + " predictor has no calibration parameter '" + name + "'");
    params.push_back({name, base.at(name), spec->min, spec->max, spec->min > 0});
  }
  return params;
}

sim::ParamValues calibrationAt(const sim::ParamValues& base, const std::vector<std::string>& fit,
                               const std::vector<double>& x) {
  sim::ParamValues calibration = base;
  for (std::size_t j = 0; j < fit.size(); ++j) calibration[fit[j]] = x[j];
  return calibration;
}

}  // namespace metabench::analysis
