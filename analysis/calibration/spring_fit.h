// The spring calibration's residuals: the calibrated predictor along each run's own recorded path (push and
// return, so the loss model is fitted with the stiffness) minus the measured force.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "analysis/calibration/fit.h"
#include "sim/cells/cell_type.h"

namespace metabench::analysis {

// One run as the fit sees it: the specimen (resolved, its calibration ignored) and the samples of its push
// and return strokes in the order recorded.
struct SpringRunData {
  std::int64_t run_id = 0;
  sim::CellSpec spec;
  std::vector<double> path_mm;  // deflection from contact
  std::vector<double> force_n;  // measured, compression positive
};

// Residuals r = predicted - measured force (N) over every run, one block per run. `fit` names the
// calibration parameters fitted (in this order, the problem's parameters), `fixed` the values of the others
// and the starts of the fitted ones (missing: the identity defaults). Positive parameters with a positive
// lower bound are fitted in log space. Throws sim::ParamError for an unknown name.
FitProblem springFitProblem(const std::vector<SpringRunData>& runs, const std::vector<std::string>& fit,
                            const sim::ParamValues& fixed);

}  // namespace metabench::analysis
