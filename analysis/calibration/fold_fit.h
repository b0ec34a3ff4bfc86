// The fold-row calibration's residuals: each run's measured folds (force and, where measured, the compression
// at which the cell folded) against the calibrated prediction's folds of the same cells, as relative errors.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "analysis/calibration/fit.h"
#include "sim/cells/cell_type.h"

namespace metabench::analysis {

// A fold as a run measured it, in the order the folds happened.
struct MeasuredFold {
  int cell = -1;  // the cell that folded (0-based from the left); -1: not attributed (paired by order)
  double force_n = 0;
  std::optional<double> position_mm;  // compression from contact at the fold; none where not measured
};

// One run as the fit sees it: the specimen (resolved, its calibration ignored) and its folds.
struct FoldRunData {
  std::int64_t run_id = 0;
  sim::CellSpec spec;
  std::vector<MeasuredFold> folds;
};

// A measured compression at or below this is left out of the residuals: it is the contact point's own
// uncertainty (a few hundredths of a mm), not a fold's compression.
inline constexpr double kMinFoldCompressionMm = 0.1;

// The residuals of one run's folds (in %: 100 (predicted - measured) / measured), for the calibration
// `calibration` (missing values: the identity). Per fold in order: its force error, then its compression
// error where measured (above kMinFoldCompressionMm). A fold is paired with the predicted fold of its cell
// (an unattributed fold with the predicted fold of the same rank). Throws sim::ParamError for a calibration
// the model refuses, std::invalid_argument for a fold whose cell the row does not have or a force that is
// not positive.
std::vector<double> foldResiduals(const FoldRunData& run, const sim::ParamValues& calibration);
// How many residuals foldResiduals gives for `run` (the same for every calibration).
std::size_t foldResidualCount(const FoldRunData& run);

// Residuals over every run, one block per run. `fit` names the calibration parameters fitted (the problem's
// parameters, in this order), `fixed` the values of the others and the starts of the fitted ones (missing:
// the identity). modulus_factor and prefold_factor are fitted in log space, hinge_offset_mm as it is. The
// runs are the clusters of the standard errors when there are at least as many as fitted parameters + 1;
// with fewer, there are none and every fold is an independent observation (README.md, "Fold rows"). A
// calibration the model refuses (an offset that makes a hinge not positive) gives non-finite residuals,
// which the fitter does not step to. Throws sim::ParamError for an unknown name, std::invalid_argument for
// bad folds (see foldResiduals) or no residuals at all.
FitProblem foldFitProblem(const std::vector<FoldRunData>& runs, const std::vector<std::string>& fit,
                          const sim::ParamValues& fixed);

}  // namespace metabench::analysis
