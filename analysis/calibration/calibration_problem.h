// What every calibration's FitProblem shares (spring, fold row, mechanism): its parameters looked up among
// the cell type's calibration parameters, one block of residuals per run, and the residual function that puts
// the fitted values into the calibration and stacks each run's residuals, run after run.
#pragma once

#include <algorithm>
#include <cstddef>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "analysis/calibration/fit.h"
#include "sim/params.h"

namespace metabench::analysis {

// The fitted parameters `fit`, in this order, from the cell type's calibration parameters `specs`: each
// starts at its value in `base` (a resolved calibration), within the spec's bounds, in log space where the
// lower bound is positive. Throws sim::ParamError ("the <predictor> predictor has no calibration parameter
// 'x'") for a name `specs` does not have.
std::vector<FitParameter> calibrationFitParameters(const std::vector<sim::ParamSpec>& specs,
                                                   const sim::ParamValues& base,
                                                   const std::vector<std::string>& fit,
                                                   const std::string& predictor);

// The calibration at the fit's point x: `base` with fit[j] set to x[j].
sim::ParamValues calibrationAt(const sim::ParamValues& base, const std::vector<std::string>& fit,
                               const std::vector<double>& x);

// Sets problem.block_ends, one block per run of count(run) residuals, and problem.residuals: at x, for each
// run in order, run_residuals(run, calibration, out) with the calibration calibrationAt(base, fit, x) writes
// the run's count(run) residuals to out[0..count). A sim::ParamError from it (a calibration the predictor
// refuses) fills the run's block with NaN instead, a point the fitter does not step to. The runs are copied
// (the problem outlives the call); run_residuals is called from several threads at once and must not change
// shared state. Returns the number of residuals. count may throw to refuse a run (nothing is set then).
template <class Run, class Count, class RunResiduals>
std::size_t stackRunResiduals(FitProblem& problem, const std::vector<Run>& runs, Count count,
                              const std::vector<std::string>& fit, const sim::ParamValues& base,
                              RunResiduals run_residuals) {
  std::vector<std::size_t> ends;
  std::size_t end = 0;
  for (const auto& run : runs) {
    end += count(run);
    ends.push_back(end);
  }
  problem.block_ends = ends;
  auto data = std::make_shared<const std::vector<Run>>(runs);
  problem.residuals = [data, ends, fit, base, run_residuals](const std::vector<double>& x,
                                                             Eigen::VectorXd& r) {
    const sim::ParamValues calibration = calibrationAt(base, fit, x);
    r.resize(static_cast<Eigen::Index>(ends.empty() ? 0 : ends.back()));
    std::size_t from = 0;
    for (std::size_t i = 0; i < data->size(); ++i) {
      double* out = r.data() + from;
      try {
        run_residuals((*data)[i], calibration, out);
      } catch (const sim::ParamError&) {
        std::fill(out, r.data() + ends[i], std::numeric_limits<double>::quiet_NaN());
      }
      from = ends[i];
    }
  };
  return end;
}

}  // namespace metabench::analysis
