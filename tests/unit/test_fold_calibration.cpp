// The fold-row calibration: the predictor applies a calibration (and an empty one changes nothing), the
// residuals pair folds by cell, and a batch of virtual rows with a known deviation is recovered; one row
// identifies only what it can.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>

#include "analysis/calibration/fit.h"
#include "analysis/calibration/fold_fit.h"
#include "sim/fold/fold_cell.h"
#include "sim/fold/virtual_fold_row.h"

namespace metabench::analysis {
namespace {

sim::CellSpec rowSpec(const std::vector<double>& hinges) {
  sim::CellSpec spec;
  spec.type = "fold_row";
  spec.material = "ninjaflex";
  spec.lists = {{sim::kHingeThicknessKey, hinges}};
  return sim::FoldRowType().resolve(spec);
}

// The folds of a print's quasi-static compression (what a slow run on a stiff frame measures).
FoldRunData measuredRun(std::int64_t id, const sim::CellSpec& spec, const sim::FoldRowDeviation& batch,
                        bool with_compressions = true) {
  const auto& hinges = spec.lists.at(sim::kHingeThicknessKey);
  sim::VirtualFoldRow print(spec.material, spec.params, spec.lists,
                            sim::scatterFoldRowDeviation(batch, hinges, 42, id));
  FoldRunData run;
  run.run_id = id;
  run.spec = spec;
  for (const auto& e : print.quasiStatic(1.0).events) {
    MeasuredFold f;
    f.cell = static_cast<int>(e.cell);
    f.force_n = e.force_n;
    if (with_compressions) f.position_mm = e.position_mm;
    run.folds.push_back(f);
  }
  return run;
}

double valueOf(const FitResult& f, const std::string& name) {
  for (std::size_t j = 0; j < f.names.size(); ++j)
    if (f.names[j] == name) return f.value[j];
  return NAN;
}

bool heldOf(const FitResult& f, const std::string& name) {
  for (std::size_t j = 0; j < f.names.size(); ++j)
    if (f.names[j] == name) return f.held[j];
  return false;
}

TEST(FoldCalibration, AnEmptyCalibrationIsTheNominalRowAndEachParameterDoesWhatItSays) {
  const auto spec = rowSpec({0.6, 0.8, 0.4, 1.0});
  sim::FoldRowType type;
  const auto nominal = type.predict(spec, 0);
  sim::CellSpec identity = spec;
  identity.calibration = sim::resolveCalibration(type, "fold-row", {});
  const auto same = type.predict(identity, 0);
  ASSERT_EQ(same.push.size(), nominal.push.size());
  for (std::size_t i = 0; i < nominal.push.size(); ++i) {
    EXPECT_EQ(same.push[i].d_mm, nominal.push[i].d_mm);
    EXPECT_EQ(same.push[i].f_n, nominal.push[i].f_n);
  }

  // The modulus scales every fold force and leaves every compression where it was.
  sim::CellSpec stiffer = spec;
  stiffer.calibration = {{"modulus_factor", 1.3}};
  const auto s = type.predict(stiffer, 0);
  ASSERT_EQ(s.events.size(), nominal.events.size());
  for (std::size_t k = 0; k < s.events.size(); ++k) {
    EXPECT_EQ(s.events[k].element, nominal.events[k].element);
    EXPECT_NEAR(s.events[k].force_n, 1.3 * nominal.events[k].force_n, 1e-9);
    EXPECT_NEAR(s.events[k].d_mm, nominal.events[k].d_mm, 1e-6);
  }
  // A hinge offset raises thick hinges' forces more than thin ones' (dF/dt grows with t^2).
  sim::CellSpec thicker = spec;
  thicker.calibration = {{"hinge_offset_mm", 0.05}};
  const sim::FoldRowModel m0 = sim::foldRowModelOf(spec), m1 = sim::foldRowModelOf(thicker);
  EXPECT_NEAR(m1.hingeThicknessMm()[2], 0.45, 1e-12);
  EXPECT_GT(m1.foldForceN(3) / m0.foldForceN(3), m1.foldForceN(2) / m0.foldForceN(2));
  // The compression at the fold moves the compressions, not the forces.
  sim::CellSpec softer = spec;
  softer.calibration = {{"prefold_factor", 1.4}};
  const auto p = type.predict(softer, 0);
  EXPECT_NEAR(p.events[0].force_n, nominal.events[0].force_n, 1e-9);
  EXPECT_NEAR(p.events[0].d_mm, 1.4 * nominal.events[0].d_mm, 1e-6);  // the first fold: all elastic

  // Refused: an offset that leaves a hinge not positive, an unknown key, a value out of range.
  sim::CellSpec bad = spec;
  bad.calibration = {{"hinge_offset_mm", -0.2}};
  auto thin = rowSpec({0.15, 0.6});
  thin.calibration = bad.calibration;
  try {
    sim::foldRowModelOf(thin);
    ADD_FAILURE() << "accepted a hinge of -0.05 mm";
  } catch (const sim::ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("cell 0"), std::string::npos) << e.what();
  }
  bad.calibration = {{"thickness_factor", 1.1}};
  EXPECT_THROW(sim::foldRowModelOf(bad), sim::ParamError);
  bad.calibration = {{"modulus_factor", 9}};
  EXPECT_THROW(sim::foldRowModelOf(bad), sim::ParamError);
}

TEST(FoldCalibration, ResidualsPairFoldsByCellInPercent) {
  const auto spec = rowSpec({0.6, 0.8, 0.4, 1.0});
  const auto nominal = sim::foldRowModelOf(spec).predict(1.0);
  FoldRunData run;
  run.spec = spec;
  // Measured in another order than predicted, 10 % above the prediction, compressions 5 % short; the first
  // fold's compression not measured.
  for (int k : {1, 0, 3, 2}) {
    const auto& e = nominal.events[k];
    MeasuredFold f;
    f.cell = static_cast<int>(e.cell);
    f.force_n = 1.1 * e.force_n;
    if (k != 1) f.position_mm = 0.95 * e.position_mm;
    run.folds.push_back(f);
  }
  const auto r = foldResiduals(run, {});
  ASSERT_EQ(r.size(), 7u);
  ASSERT_EQ(foldResidualCount(run), 7u);
  EXPECT_NEAR(r[0], 100 * (1 / 1.1 - 1), 1e-9);
  EXPECT_NEAR(r[1], 100 * (1 / 1.1 - 1), 1e-9);
  EXPECT_NEAR(r[2], 100 * (1 / 0.95 - 1), 1e-6);
  // With the modulus 10 % up the forces agree.
  const auto calibrated = foldResiduals(run, {{"modulus_factor", 1.1}});
  EXPECT_NEAR(calibrated[0], 0, 1e-9);
  EXPECT_NEAR(calibrated[2], 100 * (1 / 0.95 - 1), 1e-6);

  // Bad folds: a cell the row has not, twice the same cell, a force that is not positive.
  FoldRunData bad = run;
  bad.folds[0].cell = 7;
  EXPECT_THROW(foldResiduals(bad, {}), std::invalid_argument);
  bad = run;
  bad.folds[1].cell = bad.folds[0].cell;
  EXPECT_THROW(foldResiduals(bad, {}), std::invalid_argument);
  bad = run;
  bad.folds[2].force_n = 0;
  EXPECT_THROW(foldFitProblem({bad}, {"modulus_factor"}, {}), std::invalid_argument);
  EXPECT_THROW(foldFitProblem({run}, {"thickness_factor"}, {}), sim::ParamError);
}

TEST(FoldCalibration, ABatchOfVirtualRowsIsRecovered) {
  // Six rows of different hinges from one batch: modulus 25 % up, every hinge 0.04 mm thick, each hinge its
  // own 0.01 mm scatter; the compressions at the fold as the model assumes.
  sim::FoldRowDeviation batch;
  batch.modulus_factor = 1.25;
  batch.hinge_offset_mm = 0.04;
  batch.hinge_scatter_mm = 0.01;
  const std::vector<std::vector<double>> rows = {{0.6, 0.8, 0.4, 1.0}, {0.4, 0.6},      {0.5, 0.7, 0.9},
                                                 {1.0, 0.8, 0.6},      {0.3, 0.9, 1.2}, {0.7, 0.5, 1.1, 0.4}};
  std::vector<FoldRunData> runs;
  for (std::size_t i = 0; i < rows.size(); ++i)
    runs.push_back(measuredRun(static_cast<std::int64_t>(i + 1), rowSpec(rows[i]), batch));

  FitOptions options;
  options.extra_starts = 2;
  const FitResult f = fitLeastSquares(
      foldFitProblem(runs, {"modulus_factor", "hinge_offset_mm", "prefold_factor"}, {}), options);
  std::cout << "modulus " << f.value[0] << " ± " << f.sigma[0] << ", offset " << f.value[1] << " ± "
            << f.sigma[1] << " mm, prefold " << f.value[2] << " ± " << f.sigma[2] << "; RMS " << f.rms_start
            << " % -> " << f.rms << " %, clusters " << f.clusters << "\n";
  EXPECT_TRUE(f.unidentified.empty());
  EXPECT_EQ(f.clusters, rows.size());
  EXPECT_NEAR(f.value[0], 1.25, 3 * f.sigma[0] + 0.01);
  EXPECT_NEAR(f.value[1], 0.04, 3 * f.sigma[1] + 0.005);
  EXPECT_NEAR(f.value[2], 1.0, 0.02);  // the virtual rows fold at the model's compression
  EXPECT_GT(f.rms_start, 5 * f.rms);

  // The modulus alone, with the hinges' offset left nominal, absorbs the offset into an effective modulus:
  // higher than the true one, and the fit is worse.
  const FitResult m = fitLeastSquares(foldFitProblem(runs, {"modulus_factor"}, {}), options);
  std::cout << "modulus alone " << m.value[0] << " ± " << m.sigma[0] << "; RMS " << m.rms << " %\n";
  EXPECT_GT(m.value[0], 1.25);
  EXPECT_GT(m.rms, f.rms);
}

TEST(FoldCalibration, OneRowOfForcesIdentifiesTheModulusOnly) {
  // The thesis's row (fold forces only, no compressions): the law's F0 and beta were fitted to these four
  // points, so the modulus that fits them is the nominal one, to within the fit's own scatter.
  const auto spec = rowSpec({0.6, 0.8, 0.4, 1.0});
  FoldRunData run;
  run.run_id = 1;
  run.spec = spec;
  const auto& thesis = sim::thesisFoldRow();
  std::vector<int> order = {2, 0, 1, 3};  // the thinnest hinge first
  for (int cell : order) run.folds.push_back({cell, thesis[cell].fold_force_n, std::nullopt});

  FitOptions options;
  options.extra_starts = 2;
  const auto problem = foldFitProblem({run}, {"modulus_factor"}, {});
  EXPECT_FALSE(problem.blocks_are_clusters);  // one row: its folds are the observations
  const FitResult m = fitLeastSquares(problem, options);
  std::cout << "thesis row: modulus " << m.value[0] << " ± " << m.sigma[0] << "; RMS " << m.rms_start
            << " % -> " << m.rms << " %\n";
  EXPECT_TRUE(m.unidentified.empty());
  EXPECT_NEAR(m.value[0], 1.0, 2 * m.sigma[0]);
  EXPECT_EQ(m.clusters, 0u);

  // Every parameter from it: no compression, so the compression at the fold is not identified, and held.
  const FitResult all = fitLeastSquares(
      foldFitProblem({run}, {"modulus_factor", "hinge_offset_mm", "prefold_factor"}, {}), options);
  std::cout << "thesis row, all parameters:";
  for (std::size_t j = 0; j < all.names.size(); ++j)
    std::cout << " " << all.names[j] << " " << all.value[j] << (all.held[j] ? " (held)" : "");
  std::cout << "\n";
  EXPECT_TRUE(heldOf(all, "prefold_factor"));
  EXPECT_EQ(valueOf(all, "prefold_factor"), 1.0);
  // Four hinges could in principle tell a hinge offset from the modulus; these four cannot (the law was
  // fitted to them): it is held too, and the modulus is what the modulus alone gave.
  EXPECT_TRUE(heldOf(all, "hinge_offset_mm"));
  EXPECT_NEAR(valueOf(all, "modulus_factor"), m.value[0], 1e-6);
}

}  // namespace
}  // namespace metabench::analysis
