// The spring calibration's residuals: the calibrated predictor along each run's own recorded path (push and
// return, so the loss model is fitted with the stiffness), shifted by the run's profiled contact offset,
// minus the measured force.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "analysis/calibration/fit.h"
#include "sim/cells/cell_type.h"
#include "sim/spring/virtual_spring.h"

namespace metabench::analysis {

// One run as the fit sees it: the specimen (resolved, its calibration ignored) and the samples of its push
// and return strokes in the order recorded.
struct SpringRunData {
  std::int64_t run_id = 0;
  sim::CellSpec spec;
  std::vector<double> path_mm;  // deflection from contact
  std::vector<double> force_n;  // measured, compression positive
};

// The largest contact offset profileContactOffsetMm() assigns a run, either way (mm).
inline constexpr double kMaxContactOffsetMm = 0.05;

// Where the run took contact, relative to where its spring starts to deflect: its recorded deflections are
// measured from the stage position of the first reading at or above the contact force, which on a stiff
// spring is up to one approach sample (approach speed / sample rate: 2 µm at 2 mm/s and 1 kHz) plus F/k past
// the true contact. On the steep flanks of a bit-cell (100-300 N/mm) that shifts the predicted force by
// tenths of a newton, enough to pull the loss model's turn-round width to half its value (README.md).
// Returns the offset o (mm, within ±kMaxContactOffsetMm) that one Gauss-Newton step from 0 gives for
// minimising Σ (F(path + o) − measured)² with `predictor`, and writes F(path + o), to first order in o, to
// `predicted`.
double profileContactOffsetMm(const sim::VirtualSpring& predictor, const SpringRunData& run,
                              std::vector<double>& predicted);

// Residuals r = predicted - measured force (N) over every run, one block per run, each run along its own
// path shifted by its profiled contact offset (profileContactOffsetMm at these parameters). `fit` names the
// calibration parameters fitted (in this order, the problem's parameters), `fixed` the values of the others
// and the starts of the fitted ones (missing: the identity defaults). Positive parameters with a positive
// lower bound are fitted in log space. A calibration the predictor refuses gives non-finite residuals, which
// the fitter does not step to. Throws sim::ParamError for an unknown name.
FitProblem springFitProblem(const std::vector<SpringRunData>& runs, const std::vector<std::string>& fit,
                            const sim::ParamValues& fixed);

}  // namespace metabench::analysis
