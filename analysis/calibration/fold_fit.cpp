// The fold-row calibration's residuals (fold_fit.h).
#include "analysis/calibration/fold_fit.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "analysis/calibration/calibration_problem.h"
#include "sim/fold/fold_cell.h"

namespace metabench::analysis {

namespace {

bool usesCompression(const MeasuredFold& f) {
  return f.position_mm && std::isfinite(*f.position_mm) && *f.position_mm > kMinFoldCompressionMm;
}

std::string runName(const FoldRunData& run) {
  return "run " + std::to_string(run.run_id);
}

void checkFolds(const FoldRunData& run, std::size_t cells) {
  std::vector<bool> seen(cells, false);
  for (std::size_t k = 0; k < run.folds.size(); ++k) {
    const auto& f = run.folds[k];
    const std::string where = runName(run) + ", fold " + std::to_string(k + 1);
    if (f.cell >= static_cast<int>(cells) || f.cell < -1)
      throw std::invalid_argument(where + ": cell " + std::to_string(f.cell) + " is not one of the row's " +
                                  std::to_string(cells) + " cells");
    if (f.cell < 0 && k >= cells) throw std::invalid_argument(where + ": more folds than the row has cells");
    if (f.cell >= 0 && seen[f.cell])
      throw std::invalid_argument(where + ": cell " + std::to_string(f.cell) + " folded twice");
    if (f.cell >= 0) seen[f.cell] = true;
    if (!(f.force_n > 0) || !std::isfinite(f.force_n))
      throw std::invalid_argument(where + ": its force is not a positive number");
  }
}

}  // namespace

std::size_t foldResidualCount(const FoldRunData& run) {
  std::size_t n = 0;
  for (const auto& f : run.folds) n += usesCompression(f) ? 2 : 1;
  return n;
}

std::vector<double> foldResiduals(const FoldRunData& run, const sim::ParamValues& calibration) {
  sim::CellSpec spec = run.spec;
  spec.calibration = calibration;
  const sim::FoldRowModel model = sim::foldRowModelOf(spec);
  checkFolds(run, model.cellCount());
  // One step over the whole travel: the folds do not depend on the curve's step.
  const sim::FoldRowPrediction p = model.predict(model.rowMaxCompressionMm());
  std::vector<const sim::FoldEvent*> by_cell(model.cellCount(), nullptr);
  for (const auto& e : p.events) by_cell[e.cell] = &e;
  std::vector<double> r;
  r.reserve(foldResidualCount(run));
  for (std::size_t k = 0; k < run.folds.size(); ++k) {
    const auto& f = run.folds[k];
    const sim::FoldEvent* e = f.cell >= 0 ? by_cell[f.cell] : k < p.events.size() ? &p.events[k] : nullptr;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    r.push_back(e ? 100 * (e->force_n - f.force_n) / f.force_n : nan);
    if (usesCompression(f)) r.push_back(e ? 100 * (e->position_mm - *f.position_mm) / *f.position_mm : nan);
  }
  return r;
}

FitProblem foldFitProblem(const std::vector<FoldRunData>& runs, const std::vector<std::string>& fit,
                          const sim::ParamValues& fixed) {
  const sim::FoldRowType type;
  const sim::ParamValues base = sim::resolveCalibration(type, "fold-row", fixed);
  FitProblem problem;
  problem.params = calibrationFitParameters(type.calibrationParams("fold-row"), base, fit, "fold-row");
  const std::size_t count = stackRunResiduals(
      problem, runs,
      [&base](const FoldRunData& run) {
        foldResiduals(run, base);  // checks the folds against the row (throws for bad ones)
        return foldResidualCount(run);
      },
      fit, base,
      // A calibration the model refuses (a hinge offset thinner than a hinge) throws sim::ParamError: not a
      // point to step to.
      [](const FoldRunData& run, const sim::ParamValues& calibration, double* out) {
        const std::vector<double> one = foldResiduals(run, calibration);
        std::copy(one.begin(), one.end(), out);
      });
  if (count == 0) throw std::invalid_argument("the runs have no measured folds");
  if (runs.size() >= fit.size() + 1) {
    problem.clusters_are = "runs (each row one print)";
  } else {
    problem.blocks_are_clusters = false;
    problem.clusters_are =
        "none: fewer rows than parameters + 1, so every fold counts as an independent observation (each "
        "hinge printed on its own); the errors hold the folds' scatter within these rows, not the scatter "
        "from print to print";
  }
  return problem;
}

}  // namespace metabench::analysis
