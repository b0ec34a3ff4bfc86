// The calibration fitter: recovers known parameters, flags what the data cannot identify, refuses bad
// problems; the spring residuals recover a virtual print's stiffness, geometry and loss, also when each run
// took contact a little late.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "analysis/calibration/calibration_problem.h"
#include "analysis/calibration/fit.h"
#include "analysis/calibration/spring_fit.h"
#include "analysis/spring/spring_features.h"
#include "sim/spring/spring_cell.h"

namespace metabench::analysis {
namespace {

TEST(CalibrationFit, RecoversAnExponentialDecayWithItsUncertainty) {
  // y = a exp(-t / tau) + noise: a known answer with a textbook standard error.
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0, 0.01);
  std::vector<double> t, y;
  for (int i = 0; i < 200; ++i) {
    t.push_back(i * 0.05);
    y.push_back(3.0 * std::exp(-t.back() / 2.5) + noise(rng));
  }
  FitProblem p;
  p.params = {{"a", 1, 0.01, 100, true}, {"tau", 1, 0.01, 100, true}};
  p.residuals = [&](const std::vector<double>& x, Eigen::VectorXd& r) {
    r.resize(t.size());
    for (std::size_t i = 0; i < t.size(); ++i) r[i] = x[0] * std::exp(-t[i] / x[1]) - y[i];
  };
  p.block_ends = {50, 100, 150, 200};  // four independent series
  const FitResult f = fitLeastSquares(p);
  ASSERT_TRUE(f.converged);
  EXPECT_NEAR(f.value[0], 3.0, 4 * f.sigma[0]);
  EXPECT_NEAR(f.value[1], 2.5, 4 * f.sigma[1]);
  EXPECT_GT(f.sigma[0], 0.001);
  EXPECT_LT(f.sigma[0], 0.02);
  EXPECT_NEAR(f.rms, 0.01, 0.002);
  EXPECT_GT(f.rms_start, 10 * f.rms);
  EXPECT_TRUE(f.unidentified.empty());
  ASSERT_EQ(f.block_rms.size(), 4u);
  // A larger amplitude with a shorter decay time fits almost as well: negatively correlated.
  EXPECT_LT(f.correlation(0, 1), -0.1);
  EXPECT_GT(f.correlation(0, 1), -1.0);
}

TEST(CalibrationFit, AProductTheDataCannotSplitIsFlaggedAndOneFactorHeld) {
  // y = a b t: only the product is determined.
  std::vector<double> t, y;
  for (int i = 1; i <= 50; ++i) {
    t.push_back(i);
    y.push_back(6.0 * i);
  }
  FitProblem p;
  p.params = {{"a", 1, 0.1, 10, true}, {"b", 1.5, 0.1, 10, true}};
  p.residuals = [&](const std::vector<double>& x, Eigen::VectorXd& r) {
    r.resize(t.size());
    for (std::size_t i = 0; i < t.size(); ++i) r[i] = x[0] * x[1] * t[i] - y[i];
  };
  const FitResult f = fitLeastSquares(p);
  ASSERT_EQ(f.unidentified.size(), 1u);
  const auto& dir = f.unidentified[0];
  ASSERT_EQ(dir.weights.size(), 2u);
  // log a - log b (or its negative) is the direction without information.
  EXPECT_NEAR(std::abs(dir.weights[0].second), std::sqrt(0.5), 1e-3);
  EXPECT_LT(dir.weights[0].second * dir.weights[1].second, 0);
  const int held = dir.held == "a" ? 0 : 1;
  EXPECT_TRUE(f.held[held]);
  EXPECT_FALSE(f.held[1 - held]);
  EXPECT_EQ(f.value[held], p.params[held].start);  // held at its start, not moved
  EXPECT_TRUE(std::isnan(f.sigma[held]));
  EXPECT_NEAR(f.value[0] * f.value[1], 6.0, 1e-6);  // the product is fitted
}

TEST(CalibrationFit, FewerRunsThanParametersPlusOneCannotTellTheBatchFromAPrint) {
  // Two series (two prints), each y = a exp(-t / tau) with its own a: with two parameters and two clusters
  // only one direction is spanned by the prints' scores; the other is flagged and held.
  std::vector<double> t, y;
  for (int k = 0; k < 2; ++k)
    for (int i = 0; i < 100; ++i) {
      t.push_back(i * 0.05);
      y.push_back((k == 0 ? 2.9 : 3.1) * std::exp(-t.back() / 2.5));
    }
  FitProblem p;
  p.params = {{"a", 1, 0.01, 100, true}, {"tau", 1, 0.01, 100, true}};
  p.residuals = [&](const std::vector<double>& x, Eigen::VectorXd& r) {
    r.resize(t.size());
    for (std::size_t i = 0; i < t.size(); ++i) r[i] = x[0] * std::exp(-t[i] / x[1]) - y[i];
  };
  p.block_ends = {100, 200};
  const FitResult two = fitLeastSquares(p);
  ASSERT_EQ(two.unidentified.size(), 1u);
  EXPECT_EQ(std::count(two.held.begin(), two.held.end(), true), 1);
  p.block_ends = {200};  // one print: nothing can be told apart from its own scatter
  const FitResult one = fitLeastSquares(p);
  EXPECT_EQ(std::count(one.held.begin(), one.held.end(), true), 2);
  p.block_ends = {};  // no clusters: the noise alone decides (exact data here)
  EXPECT_TRUE(fitLeastSquares(p).unidentified.empty());
}

TEST(CalibrationFit, BoundsAreRespectedAndReported) {
  FitProblem p;
  p.params = {{"k", 1, 0.5, 2, true}};
  p.residuals = [](const std::vector<double>& x, Eigen::VectorXd& r) {
    r.resize(10);
    for (int i = 0; i < 10; ++i) r[i] = x[0] * (i + 1) - 5.0 * (i + 1);  // wants k = 5
  };
  const FitResult f = fitLeastSquares(p);
  EXPECT_NEAR(f.value[0], 2.0, 1e-9);
  EXPECT_TRUE(f.at_bound[0]);
}

TEST(CalibrationFit, SeveralStartsFindTheGlobalMinimum) {
  // The frequency of a sine: every other frequency is a local minimum of the squared error.
  std::vector<double> t, y;
  for (int i = 0; i < 400; ++i) {
    t.push_back(i * 0.025);
    y.push_back(std::sin(4.2 * t.back()));
  }
  FitProblem p;
  p.params = {{"omega", 1.0, 0.5, 6, true}};
  p.residuals = [&](const std::vector<double>& x, Eigen::VectorXd& r) {
    r.resize(t.size());
    for (std::size_t i = 0; i < t.size(); ++i) r[i] = std::sin(x[0] * t[i]) - y[i];
  };
  FitOptions many;
  many.extra_starts = 12;
  const FitResult one = fitLeastSquares(p);
  const FitResult best = fitLeastSquares(p, many);
  EXPECT_GT(std::abs(one.value[0] - 4.2), 0.5);  // stuck in a local minimum near its start
  EXPECT_EQ(best.starts, 13);
  EXPECT_NEAR(best.value[0], 4.2, 1e-6);
  EXPECT_LT(best.rms, 1e-6);
}

TEST(CalibrationFit, RefusesProblemsItCannotSolve) {
  FitProblem p;
  EXPECT_THROW(fitLeastSquares(p), std::invalid_argument);  // no parameters
  p.params = {{"k", 1, 0, 2, true}};
  p.residuals = [](const std::vector<double>&, Eigen::VectorXd& r) { r = Eigen::VectorXd::Zero(5); };
  EXPECT_THROW(fitLeastSquares(p), std::invalid_argument);  // log space with min 0
  p.params = {{"k", 3, 0.5, 2, true}};
  EXPECT_THROW(fitLeastSquares(p), std::invalid_argument);  // start outside
  p.params = {{"a", 1, 0.5, 2, true}, {"b", 1, 0.5, 2, true}};
  p.residuals = [](const std::vector<double>&, Eigen::VectorXd& r) { r = Eigen::VectorXd::Zero(1); };
  EXPECT_THROW(fitLeastSquares(p), std::invalid_argument);  // fewer residuals than parameters
  p.residuals = [](const std::vector<double>&, Eigen::VectorXd& r) {
    r = Eigen::VectorXd::Constant(4, std::nan(""));
  };
  EXPECT_THROW(fitLeastSquares(p), std::invalid_argument);  // not finite at the start
}

// A bistable spring of `geometry`, resolved as the cell registry resolves a specimen.
sim::CellSpec springSpec(const sim::ParamValues& geometry) {
  return sim::BistableSpringType().resolve({"bistable_spring", "", "", geometry, {}, "", {}});
}

// A printed batch's deviation from the design: stiffness, thickness and loss (eta, turn-round width), with
// neither viscous loss nor fatigue.
sim::SpringDeviation batchDeviation(double youngs_factor, double thickness_factor, double hysteresis_eta,
                                    double hysteresis_width_mm) {
  sim::SpringDeviation d;
  d.youngs_factor = youngs_factor;
  d.thickness_factor = thickness_factor;
  d.hysteresis_eta = hysteresis_eta;
  d.hysteresis_width_mm = hysteresis_width_mm;
  d.viscous_n_s_per_mm = 0;
  d.fatigue_life_cycles = 0;
  return d;
}

// A virtual print pushed to its travel and back, quasi-statically, as a run's samples.
SpringRunData printedRun(const sim::ParamValues& geometry, const sim::SpringDeviation& deviation,
                         double noise_n, std::uint32_t seed) {
  const sim::CellSpec spec = springSpec(geometry);
  sim::VirtualSpring print(spec.model, spec.params, deviation);
  auto [push, back] = print.quasiStaticStroke(print.trueModel().travelMm(), 1500);
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0, noise_n);
  SpringRunData run;
  run.spec = spec;
  for (const auto& s : {push, back}) {
    for (auto [d, f] : s) {
      run.path_mm.push_back(d);
      run.force_n.push_back(f + (noise_n > 0 ? n(rng) : 0));
    }
  }
  return run;
}

TEST(SpringCalibrationFit, RecoversStiffnessGeometryAndLossOfAPrintedBatch) {
  const sim::SpringDeviation truth = batchDeviation(1.17, 1.03, 0.16, 0.06);
  std::vector<SpringRunData> runs;
  const double angles[] = {20, 30, 40};
  const double lengths[] = {0.45, 0.65, 0.85};
  std::uint32_t seed = 1;
  for (double a : angles)
    for (double l : lengths)
      runs.push_back(printedRun({{"arm_angle_deg", a}, {"bridge_length_ratio", l}}, truth, 0.005, seed++));
  const FitProblem p =
      springFitProblem(runs, {"modulus_factor", "thickness_factor", "loss_factor", "loss_width_mm"}, {});
  const FitResult f = fitLeastSquares(p);
  ASSERT_TRUE(f.converged);
  EXPECT_TRUE(f.unidentified.empty());
  EXPECT_NEAR(f.value[0], 1.17, 0.01);
  EXPECT_NEAR(f.value[1], 1.03, 0.005);
  EXPECT_NEAR(f.value[2], 0.16, 0.005);
  EXPECT_NEAR(f.value[3], 0.06, 0.01);
  EXPECT_NEAR(f.rms, 0.005, 0.001);  // down to the noise
  EXPECT_GT(f.rms_start, 20 * f.rms);
  for (double s : f.sigma) EXPECT_GT(s, 0);
  EXPECT_EQ(f.block_rms.size(), runs.size());
}

// A print pushed as the spring method pushes it (through the snap until the force is back up to half the
// charge force, then back to rest) at 1 µm per sample, its deflections recorded from a contact taken
// `late_mm` after the true one (recorded = true − late_mm), with the gauge's noise and 1 mN resolution.
SpringRunData lateContactRun(const sim::ParamValues& geometry, const sim::SpringDeviation& deviation,
                             double late_mm, std::uint32_t seed) {
  const sim::CellSpec spec = springSpec(geometry);
  sim::VirtualSpring print(spec.model, spec.params, deviation);
  const double travel_mm = print.trueModel().travelMm();
  const SpringPrediction full = virtualSpringTruth(print, travel_mm, 4000);
  double turn_mm = travel_mm;
  bool armed = false;
  for (const auto& p : full.forward) {
    armed = armed || p.f_n < -0.25 * full.quantities.trigger_force_n;
    if (armed && p.f_n >= 0.5 * full.quantities.charge_force_n) {
      turn_mm = p.d_mm;
      break;
    }
  }
  SpringRunData run;
  run.spec = spec;
  const int n = static_cast<int>(turn_mm / 0.001);
  for (int i = 0; i <= n; ++i) run.path_mm.push_back(turn_mm * i / n);
  for (int i = n - 1; i >= 0; --i) run.path_mm.push_back(turn_mm * i / n);
  print.quasiStaticForces(run.path_mm, run.force_n);
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, 0.003);
  for (std::size_t i = 0; i < run.path_mm.size(); ++i) {
    run.path_mm[i] -= late_mm;
    run.force_n[i] = std::round((run.force_n[i] + noise(rng)) / 0.001) * 0.001;
  }
  return run;
}

// The batch whose contacts were taken late.
sim::SpringDeviation lateBatchDeviation() {
  return batchDeviation(1.22, 1.02, 0.14, 0.05);
}

TEST(SpringCalibrationFit, ProfilesTheOffsetOfALateContact) {
  const sim::SpringDeviation d = lateBatchDeviation();
  const SpringRunData run = lateContactRun({{"arm_angle_deg", 35}}, d, 0.002, 3);
  sim::CellSpec spec = run.spec;
  spec.calibration = {{"modulus_factor", d.youngs_factor},
                      {"thickness_factor", d.thickness_factor},
                      {"loss_factor", d.hysteresis_eta},
                      {"loss_width_mm", d.hysteresis_width_mm}};
  const auto predictor = sim::springPredictorOf(spec);
  auto rms = [&](const std::vector<double>& predicted) {
    double sum = 0;
    for (std::size_t i = 0; i < predicted.size(); ++i)
      sum += (predicted[i] - run.force_n[i]) * (predicted[i] - run.force_n[i]);
    return std::sqrt(sum / static_cast<double>(predicted.size()));
  };
  std::vector<double> unshifted, shifted;
  predictor->quasiStaticForces(run.path_mm, unshifted);
  EXPECT_GT(rms(unshifted), 0.03);  // ten times the noise: 2 µm on the flanks
  EXPECT_NEAR(profileContactOffsetMm(*predictor, run, shifted), 0.002, 1e-4);
  // Near the noise (3 mN and the 1 mN steps): the shifted force is taken to first order, exact but at the
  // kinks.
  EXPECT_LT(rms(shifted), 0.1 * rms(unshifted));
  // No offset, none found.
  const SpringRunData on_time = lateContactRun({{"arm_angle_deg", 35}}, d, 0, 3);
  EXPECT_NEAR(profileContactOffsetMm(*predictor, on_time, shifted), 0, 1e-4);
}

TEST(SpringCalibrationFit, LateContactsLeaveTheLossWidthAndTheTriggerForceAlone) {
  // Five prints of a batch (each with its own 0.25 % modulus and thickness scatter) whose contacts were taken
  // 1.8-2.2 µm late, as the simulated bench's approach at 2 mm/s and 1 kHz takes them: the loss's turn-round
  // width is recovered, and with it the pull valley just past the push's turn.
  const sim::SpringDeviation d = lateBatchDeviation();
  const std::vector<sim::ParamValues> geometries = {
      {{"arm_angle_deg", 20}},
      {{"arm_angle_deg", 20}, {"bridge_thickness_factor", 1.45}, {"bridge_buckle_ratio", 0.24}},
      {{"arm_angle_deg", 25}},
      {{"arm_angle_deg", 25}, {"thickness_mm", 0.2}},
      {{"arm_angle_deg", 30}}};
  std::vector<SpringRunData> runs;
  for (std::size_t i = 0; i < geometries.size(); ++i)
    runs.push_back(lateContactRun(geometries[i],
                                  sim::scatterSpringDeviation(d, 42, static_cast<std::int64_t>(i) + 1, 0.25),
                                  0.0018 + 0.0001 * static_cast<double>(i), 11 + i));
  FitOptions options;
  options.extra_starts = 2;  // as `metabench calibrate` fits
  const FitResult f = fitLeastSquares(
      springFitProblem(runs, {"modulus_factor", "thickness_factor", "loss_factor", "loss_width_mm"}, {}),
      options);
  ASSERT_TRUE(f.converged);
  EXPECT_TRUE(f.unidentified.empty());
  EXPECT_NEAR(f.value[2], 0.14, 0.002);
  EXPECT_NEAR(f.value[3], 0.05, 0.003);
  EXPECT_LT(f.rms, 0.06);  // the prints' own scatter (0.25 % of up to 20 N), not the noise
  // A print not fitted: the calibrated predictor's trigger force along the same kind of stroke, against the
  // print's own noise-free one.
  const sim::ParamValues other{{"arm_angle_deg", 35}};
  sim::CellSpec spec = sim::BistableSpringType().resolve({"bistable_spring", "", "", other, {}, "", {}});
  spec.calibration = {{"modulus_factor", f.value[0]},
                      {"thickness_factor", f.value[1]},
                      {"loss_factor", f.value[2]},
                      {"loss_width_mm", f.value[3]}};
  const SpringRunData truth = lateContactRun(other, d, 0, 1);
  const double turn_mm = *std::max_element(truth.path_mm.begin(), truth.path_mm.end());
  const sim::VirtualSpring print(spec.model, spec.params, d);
  const double measured = virtualSpringTruth(print, turn_mm, 4000).quantities.trigger_force_n;
  const double predicted =
      virtualSpringTruth(*sim::springPredictorOf(spec), turn_mm, 4000).quantities.trigger_force_n;
  EXPECT_NEAR(predicted / measured, 1, 0.01) << "predicted " << predicted << " N, print " << measured << " N";
}

// The part of a calibration's problem every cell type shares: its parameters from the type's specs, one
// block per run in order, the fitted values in the calibration each run sees, a refused calibration NaN.
TEST(CalibrationProblem, StacksEachRunsResidualsInItsBlock) {
  const std::vector<sim::ParamSpec> specs = {{"gain_factor", 1, 0.5, 2, ""}, {"offset_mm", 0, -1, 1, ""}};
  const sim::ParamValues base{{"gain_factor", 1.25}, {"offset_mm", 0.5}};
  FitProblem p;
  p.params = calibrationFitParameters(specs, base, {"offset_mm", "gain_factor"}, "test");
  ASSERT_EQ(p.params.size(), 2u);
  EXPECT_EQ(p.params[0].name, "offset_mm");
  EXPECT_EQ(p.params[0].start, 0.5);
  EXPECT_FALSE(p.params[0].log_space);  // a lower bound that is not positive
  EXPECT_EQ(p.params[1].min, 0.5);
  EXPECT_EQ(p.params[1].max, 2);
  EXPECT_TRUE(p.params[1].log_space);
  try {
    calibrationFitParameters(specs, base, {"stiffness"}, "test");
    ADD_FAILURE() << "accepted an unknown parameter";
  } catch (const sim::ParamError& e) {
    EXPECT_EQ(std::string(e.what()), "the test predictor has no calibration parameter 'stiffness'");
  }

  // Run k has k + 1 residuals: gain * (k + i) + offset; a gain above 1.9 is refused for the last run only.
  struct Run {
    int k;
  };
  const std::vector<Run> runs = {{0}, {1}, {2}};
  const std::size_t n = stackRunResiduals(
      p, runs, [](const Run& run) { return static_cast<std::size_t>(run.k + 1); },
      {"offset_mm", "gain_factor"}, base,
      [](const Run& run, const sim::ParamValues& c, double* out) {
        if (run.k == 2 && c.at("gain_factor") > 1.9) throw sim::ParamError("gain_factor out of range");
        for (int i = 0; i <= run.k; ++i) out[i] = c.at("gain_factor") * (run.k + i) + c.at("offset_mm");
      });
  EXPECT_EQ(n, 6u);
  EXPECT_EQ(p.block_ends, (std::vector<std::size_t>{1, 3, 6}));
  Eigen::VectorXd r;
  p.residuals({0.25, 1.5}, r);
  ASSERT_EQ(r.size(), 6);
  const double expected[] = {0.25, 1.75, 3.25, 3.25, 4.75, 6.25};
  for (int i = 0; i < 6; ++i) EXPECT_EQ(r[i], expected[i]) << i;
  p.residuals({0.25, 1.95}, r);
  ASSERT_EQ(r.size(), 6);
  EXPECT_EQ(r[2], 1.95 * 2 + 0.25);
  for (int i = 3; i < 6; ++i) EXPECT_TRUE(std::isnan(r[i])) << i;
  // The fitted values at the fit's point, the others as given.
  const sim::ParamValues at = calibrationAt(base, {"offset_mm"}, {-0.5});
  EXPECT_EQ(at.at("offset_mm"), -0.5);
  EXPECT_EQ(at.at("gain_factor"), 1.25);

  // A run its count refuses: the error passes through.
  FitProblem q;
  EXPECT_THROW(stackRunResiduals(
                   q, runs, [](const Run&) -> std::size_t { throw std::invalid_argument("bad run"); },
                   {"offset_mm"}, base, [](const Run&, const sim::ParamValues&, double*) {}),
               std::invalid_argument);
}

TEST(SpringCalibrationFit, UnknownParameterIsRefusedByName) {
  EXPECT_THROW(springFitProblem({}, {"stiffness"}, {}), sim::ParamError);
}

}  // namespace
}  // namespace metabench::analysis
