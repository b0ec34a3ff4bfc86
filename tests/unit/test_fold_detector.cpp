// The online fold detector on synthetic force records of a fold row: clean and noisy rows, one-sample
// spikes, close folds, relaxation after the snaps, curves without folds, 100 and 1000 Hz, the pre-fold
// stiffness, the delay of the online answer, a row predicted by sim::FoldRowModel, and refused input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "analysis/fold/fold_detector.h"
#include "sim/fold/fold_model.h"

using namespace metabench;
using analysis::DetectedFold;
using analysis::FoldDetector;
using analysis::FoldDetectorSettings;

namespace {

struct Fold {
  double position_mm;
  double force_n;
};

// A record: sample times, compression, the force the gauge reports and the noise-free force.
struct Record {
  std::vector<double> t_s, x_mm, f_n, clean_n;
  std::size_t size() const { return t_s.size(); }
};

// A piecewise-linear row compressed at constant speed from 0.1 mm before contact: the force rises linearly
// from 0 at contact to the first fold force, snaps to after_ratio × that force within snap_s, rises linearly
// to the next fold force, and so on; after the last fold it rises with tail_stiffness for tail_mm. Each snap
// starts a relaxation: the force sags by relax_fraction × its fold force, exponentially with relax_tau_s.
// With stage_s > 0 a snap comes in two stages: the force falls stage_fraction of the way down, stays there
// until stage_s after the peak, then falls the rest (a snap that stutters).
struct RowSignal {
  std::vector<Fold> folds;
  double speed_mm_s = 0.5;
  double rate_hz = 1000;
  double after_ratio = 0.3;
  double snap_s = 0.004;
  double tail_mm = 1.0;
  double tail_stiffness_n_per_mm = 1.0;
  double relax_fraction = 0;
  double relax_tau_s = 0.3;
  double stage_s = 0;
  double stage_fraction = 0.5;
  double noise_n = 0;
  unsigned seed = 1;

  static constexpr double kStartMm = -0.1;

  double foldTimeS(std::size_t j) const { return (folds[j].position_mm - kStartMm) / speed_mm_s; }

  // The force on the branch after k snaps at compression x.
  double elastic(std::size_t k, double x) const {
    if (x <= 0) return 0;
    const double x0 = k == 0 ? 0 : folds[k - 1].position_mm;
    const double f0 = k == 0 ? 0 : after_ratio * folds[k - 1].force_n;
    if (k == folds.size()) return f0 + tail_stiffness_n_per_mm * (x - x0);
    return f0 + (folds[k].force_n - f0) * (x - x0) / (folds[k].position_mm - x0);
  }

  // Relaxation of the snaps before t.
  double sag(double t) const {
    double s = 0;
    for (std::size_t j = 0; j < folds.size() && foldTimeS(j) < t; ++j) {
      s += relax_fraction * folds[j].force_n * (1 - std::exp(-(t - foldTimeS(j)) / relax_tau_s));
    }
    return s;
  }

  double clean(double t) const {
    // The branch follows from the time, so that the sample at a snap's instant is its peak.
    std::size_t k = 0;
    while (k < folds.size() && foldTimeS(k) < t) ++k;
    const double base = elastic(k, kStartMm + speed_mm_s * t) - sag(t);
    if (k == 0) return base;
    const double dt = t - foldTimeS(k - 1);
    if (dt >= stage_s + snap_s) return base;
    const double peak = folds[k - 1].force_n - sag(foldTimeS(k - 1));
    const double mid = stage_s > 0 ? base + stage_fraction * (peak - base) : base;
    if (dt < snap_s) return peak + (mid - peak) * dt / snap_s;
    if (dt < stage_s) return mid;
    return mid + (base - mid) * (dt - stage_s) / snap_s;
  }

  double endS() const {
    const double last = folds.empty() ? 0 : folds.back().position_mm;
    return (last + tail_mm - kStartMm) / speed_mm_s;
  }

  Record record() const {
    Record r;
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0, 1);
    const auto n = static_cast<std::size_t>(endS() * rate_hz);
    for (std::size_t i = 0; i < n; ++i) {
      const double t = static_cast<double>(i) / rate_hz;
      r.t_s.push_back(t);
      r.x_mm.push_back(kStartMm + speed_mm_s * t);
      r.clean_n.push_back(clean(t));
      r.f_n.push_back(r.clean_n.back() + noise_n * noise(rng));
    }
    return r;
  }

  // The last sample at or before fold j's snap: where the record peaks.
  std::size_t peakIndex(std::size_t j) const {
    return static_cast<std::size_t>(std::floor(foldTimeS(j) * rate_hz + 1e-9));
  }
};

// The thesis's fold forces (seed, Fig. 6.11) in the order they fold, at positions along a row.
std::vector<Fold> fourFolds() {
  return {{0.5, 3.0}, {4.5, 3.65}, {9.5, 6.4}, {13.5, 8.15}};
}

std::vector<DetectedFold> detect(const Record& r, FoldDetectorSettings s = {}) {
  return analysis::detectFolds(r.t_s, r.x_mm, r.f_n, s);
}

// How far a detected fold force may be from the noise-free record at the peak: the reported peak is the
// largest of the few (spike-filtered) samples just before the fall, so a few noise sd high at most, and with
// noise it may be a sample or two before the last one of the rise. Without noise it is that last sample.
double forceTolerance(const RowSignal& sig, const Record& r, std::size_t j) {
  const std::size_t p = sig.peakIndex(j);
  const double rise = r.clean_n[p] - r.clean_n[p - 1];
  return 4 * sig.noise_n + (sig.noise_n > 0 ? 2 * std::abs(rise) : 0) + 1e-9;
}

// Checks that `got` holds exactly the folds of `sig` (record `r`) at their forces and positions.
void expectFoldsOf(const RowSignal& sig, const Record& r, const std::vector<DetectedFold>& got) {
  ASSERT_EQ(got.size(), sig.folds.size());
  // The peak is picked within the fall window, so within that much travel of the true peak.
  const double position_tol = sig.speed_mm_s * (FoldDetectorSettings{}.max_drop_s + 3 / sig.rate_hz) + 1e-9;
  for (std::size_t j = 0; j < got.size(); ++j) {
    const std::size_t p = sig.peakIndex(j);
    SCOPED_TRACE("fold " + std::to_string(j));
    EXPECT_NEAR(got[j].force_n, r.clean_n[p], forceTolerance(sig, r, j));
    EXPECT_NEAR(got[j].position_mm, r.x_mm[p], position_tol);
    EXPECT_NEAR(got[j].t_s, r.t_s[p], position_tol / sig.speed_mm_s);
    EXPECT_DOUBLE_EQ(got[j].drop_n, got[j].force_n - got[j].force_after_n);
    // The valley: the lowest noise-free force after the snap before the next fold, within the noise.
    const std::size_t next = j + 1 < sig.folds.size() ? sig.peakIndex(j + 1) : r.size();
    const double valley = *std::min_element(r.clean_n.begin() + static_cast<std::ptrdiff_t>(p + 1),
                                            r.clean_n.begin() + static_cast<std::ptrdiff_t>(next));
    EXPECT_NEAR(got[j].force_after_n, valley, 5 * sig.noise_n + 1e-9);
  }
}

// Puts a spike of `size_n` on sample i.
void spike(Record& r, std::size_t i, double size_n) {
  r.f_n[i] += size_n;
}

class FoldDetectorAtRate : public ::testing::TestWithParam<double> {
 protected:
  RowSignal row(double noise_n, unsigned seed = 7) const {
    RowSignal s;
    s.folds = fourFolds();
    s.rate_hz = GetParam();
    s.noise_n = noise_n;
    s.seed = seed;
    return s;
  }
};

}  // namespace

INSTANTIATE_TEST_SUITE_P(Rates, FoldDetectorAtRate, ::testing::Values(100.0, 1000.0), [](const auto& info) {
  return std::to_string(static_cast<int>(info.param)) + "Hz";
});

TEST_P(FoldDetectorAtRate, CleanRowGivesOneEventPerFold) {
  const RowSignal sig = row(0);
  const Record r = sig.record();
  expectFoldsOf(sig, r, detect(r));
}

TEST_P(FoldDetectorAtRate, NoisyRowStillGivesExactlyFourAndEstimatesTheNoise) {
  for (const double sd : {0.01, 0.05}) {
    for (unsigned seed = 1; seed <= 3; ++seed) {
      SCOPED_TRACE("sd " + std::to_string(sd) + " seed " + std::to_string(seed));
      const RowSignal sig = row(sd, seed);
      const Record r = sig.record();
      FoldDetector d;
      for (std::size_t i = 0; i < r.size(); ++i) d.add(r.t_s[i], r.x_mm[i], r.f_n[i]);
      expectFoldsOf(sig, r, d.folds());
      // A median of 512 overlapping second differences: the worst of 600 such records was 20 % off.
      EXPECT_NEAR(d.noiseN(), sd, 0.25 * sd);
    }
  }
}

TEST_P(FoldDetectorAtRate, OneSampleSpikesAreNeitherFoldsNorPeaks) {
  const RowSignal sig = row(0.02, 11);
  const Record plain = sig.record();
  const auto without = detect(plain);
  ASSERT_EQ(without.size(), 4u);

  // Random spikes of ±2 N, at least 3 samples apart, anywhere in the record.
  Record r = plain;
  std::mt19937 rng(5);
  std::uniform_int_distribution<std::size_t> where(5, r.size() - 5);
  std::set<std::size_t> used;
  while (used.size() < 60) {
    const std::size_t i = where(rng);
    if (used.lower_bound(i - 3) != used.upper_bound(i + 3)) continue;
    used.insert(i);
    spike(r, i, used.size() % 2 ? 2.0 : -2.0);
  }
  // And the worst places: on a peak, just before one, on the first sample of a fall, two after the peak
  // (in the valley at 100 Hz, in the fall at 1000 Hz).
  spike(r, sig.peakIndex(0), 2.0);
  spike(r, sig.peakIndex(1) - 1, -2.0);
  spike(r, sig.peakIndex(2) + 1, 2.0);
  spike(r, sig.peakIndex(3) + 2, -2.0);

  const auto with = detect(r);
  expectFoldsOf(sig, plain, with);
  ASSERT_EQ(with.size(), without.size());
  for (std::size_t j = 0; j < with.size(); ++j) {
    EXPECT_NEAR(with[j].force_n, without[j].force_n, forceTolerance(sig, plain, j));
    EXPECT_NEAR(with[j].force_after_n, without[j].force_after_n, 5 * sig.noise_n);
  }
}

TEST_P(FoldDetectorAtRate, TwoFoldsCloseInForceAreTwoEvents) {
  for (const double gap_mm : {0.5, 2.0}) {
    RowSignal sig = row(0.02);
    sig.folds = {{0.5, 3.0}, {0.5 + gap_mm, 3.1}};
    const Record r = sig.record();
    SCOPED_TRACE("gap " + std::to_string(gap_mm));
    expectFoldsOf(sig, r, detect(r));
  }
}

TEST_P(FoldDetectorAtRate, RelaxationAfterTheSnapsIsNoFold) {
  // A slow row (slow rise after each snap) whose force sags by 8 % of the fold force after each snap.
  RowSignal sig = row(0.01);
  sig.speed_mm_s = 0.25;
  sig.folds = {{0.5, 3.0}, {5.5, 3.65}, {10.5, 6.4}, {15.5, 8.15}};
  sig.relax_fraction = 0.08;
  const Record r = sig.record();
  // The noise-free force really does fall after each snap, by far more than the noise, while the
  // compression goes on: without the re-arm rule this would be a second event.
  for (std::size_t j = 0; j < sig.folds.size(); ++j) {
    const std::size_t after = static_cast<std::size_t>((sig.foldTimeS(j) + sig.snap_s) * sig.rate_hz) + 1;
    const std::size_t one_s = after + static_cast<std::size_t>(sig.rate_hz);
    const double lowest = *std::min_element(r.clean_n.begin() + static_cast<std::ptrdiff_t>(after),
                                            r.clean_n.begin() + static_cast<std::ptrdiff_t>(one_s));
    EXPECT_GT(r.clean_n[after] - lowest, 8 * sig.noise_n) << "fold " << j;
  }
  expectFoldsOf(sig, r, detect(r));

  // The same relaxation on the faster row of the other tests, noisier.
  RowSignal fast = row(0.05, 3);
  fast.relax_fraction = 0.08;
  const Record rf = fast.record();
  expectFoldsOf(fast, rf, detect(rf));
}

TEST_P(FoldDetectorAtRate, ASnapInTwoStagesIsOneFold) {
  // Each snap falls halfway, rests for 60 ms (longer than the sustain time), then falls the rest.
  RowSignal sig = row(0.02, 6);
  sig.stage_s = 0.06;
  const Record r = sig.record();
  FoldDetector d;
  std::vector<DetectedFold> returned;
  for (std::size_t i = 0; i < r.size(); ++i) {
    if (auto fold = d.add(r.t_s[i], r.x_mm[i], r.f_n[i])) returned.push_back(*fold);
  }
  expectFoldsOf(sig, r, d.folds());
  // The fold was confirmed during the first stage: at that point the valley was the middle level; folds()
  // has the whole fall.
  ASSERT_EQ(returned.size(), d.folds().size());
  for (std::size_t j = 0; j < returned.size(); ++j) {
    EXPECT_EQ(returned[j].force_n, d.folds()[j].force_n);
    EXPECT_GT(returned[j].force_after_n, d.folds()[j].force_after_n + 0.3 * d.folds()[j].drop_n)
        << "fold " << j;
  }
}

TEST_P(FoldDetectorAtRate, GlitchesShorterThanTheSustainAreNoFolds) {
  const RowSignal sig = row(0.02, 8);
  Record r = sig.record();
  // Dips of 2 N lasting 2 samples at 100 Hz (fewer than sustain_samples) and 10 samples at 1000 Hz
  // (shorter than sustain_s), in the rising stretches between the folds.
  const std::size_t width = sig.rate_hz < 500 ? 2 : 10;
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> along(0.4, 0.9);
  for (std::size_t j = 0; j + 1 < sig.folds.size(); ++j) {
    for (int k = 0; k < 5; ++k) {
      const double t = sig.foldTimeS(j) + along(rng) * (sig.foldTimeS(j + 1) - sig.foldTimeS(j));
      const auto i = static_cast<std::size_t>(t * sig.rate_hz);
      for (std::size_t w = 0; w < width; ++w) r.f_n[i + w] -= 2.0;
    }
  }
  expectFoldsOf(sig, r, detect(r));
  // Without the sustain rule they would be folds.
  FoldDetectorSettings hasty;
  hasty.sustain_s = 0;
  hasty.sustain_samples = 1;
  EXPECT_GT(detect(r, hasty).size(), sig.folds.size() + 10);
}

TEST_P(FoldDetectorAtRate, CurvesWithoutSnapsGiveNoEvent) {
  const double rate = GetParam();
  std::mt19937 rng(9);
  std::normal_distribution<double> noise(0, 0.05);
  auto record = [&](double duration_s, const std::function<double(double)>& force, double speed_mm_s) {
    Record r;
    for (double t = 0; t < duration_s; t += 1 / rate) {
      r.t_s.push_back(t);
      r.x_mm.push_back(speed_mm_s * t);
      r.f_n.push_back(force(t) + noise(rng));
    }
    return r;
  };
  // A stiffening curve, rising all the way.
  const Record stiffening = record(
      16, [](double t) { return 0.8 * (0.5 * t) + 0.25 * std::pow(0.5 * t, 2); }, 0.5);
  EXPECT_EQ(detect(stiffening).size(), 0u);
  // A rounded maximum: up to 5 N at 2 mm, then a decline to 2.2 N at 3.5 mm.
  const Record rounded = record(
      7, [](double t) { return 5 * (0.25 * t) * (2 - 0.25 * t); }, 0.5);
  EXPECT_EQ(detect(rounded).size(), 0u);
  // Up to 5 N, a 3 s hold in which the force relaxes by 10 %, then on to 8 N.
  const Record hold = record(
      6,
      [](double t) {
        if (t < 1) return 5 * t;
        if (t < 4) return 5 - 0.5 * (1 - std::exp(-(t - 1) / 0.3));
        return 5 - 0.5 * (1 - std::exp(-3 / 0.3)) + 1.5 * (t - 4);
      },
      0.5);
  EXPECT_EQ(detect(hold).size(), 0u);
  // The detector is not merely blind: a 1 N snap in the hold is found.
  Record snapped = hold;
  for (std::size_t i = 0; i < snapped.size(); ++i) {
    if (snapped.t_s[i] > 2.5) snapped.f_n[i] -= 1.0;
  }
  EXPECT_EQ(detect(snapped).size(), 1u);
}

TEST_P(FoldDetectorAtRate, SmallFastStepsAreNoFolds) {
  // A quiet gauge (0.01 N) on a ramp to 10 N with three sudden steps down by 4 % of the force (the stage
  // slipping, say): far beyond the noise, but a snap sheds far more than that.
  const double rate = GetParam();
  std::mt19937 rng(12);
  std::normal_distribution<double> noise(0, 0.01);
  std::vector<double> t, x, f;
  for (std::size_t i = 0; i < static_cast<std::size_t>(5 * rate); ++i) {
    t.push_back(static_cast<double>(i) / rate);
    x.push_back(0.5 * t.back());
    double force = 2 * t.back();
    for (const double step_s : {2.0, 3.5, 4.5}) {
      if (t.back() > step_s) force -= 0.04 * 2 * step_s;
    }
    f.push_back(force + noise(rng));
  }
  EXPECT_EQ(analysis::detectFolds(t, x, f).size(), 0u);
  // They are caught by the fraction of the peak alone.
  FoldDetectorSettings any_fraction;
  any_fraction.drop_peak_fraction = 0;
  EXPECT_EQ(analysis::detectFolds(t, x, f, any_fraction).size(), 3u);
}

TEST_P(FoldDetectorAtRate, PrefoldStiffnessOfALinearRamp) {
  RowSignal sig = row(0.05);
  sig.folds = {{8.0 / 6.0, 8.0}};  // 6 N/mm from contact to the fold
  const Record r = sig.record();
  FoldDetector d;
  EXPECT_TRUE(std::isnan(d.prefoldStiffnessNPerMm()));
  double provisional = std::nan("");
  for (std::size_t i = 0; i < r.size(); ++i) {
    d.add(r.t_s[i], r.x_mm[i], r.f_n[i]);
    if (r.x_mm[i] <= 1.0) provisional = d.prefoldStiffnessNPerMm();  // before the fold: up to 6 N so far
  }
  ASSERT_EQ(d.folds().size(), 1u);
  EXPECT_NEAR(d.prefoldStiffnessNPerMm(), 6.0, 0.02 * 6.0);
  EXPECT_NEAR(provisional, 6.0, 0.02 * 6.0);

  // The four-fold row: 3 N at 0.5 mm.
  const RowSignal four = row(0.02);
  const Record rf = four.record();
  FoldDetector df;
  for (std::size_t i = 0; i < rf.size(); ++i) df.add(rf.t_s[i], rf.x_mm[i], rf.f_n[i]);
  EXPECT_NEAR(df.prefoldStiffnessNPerMm(), 6.0, 0.02 * 6.0);
}

TEST(FoldDetector, PrefoldStiffnessOfALongRampIsKeptThinnedNotLost) {
  // 0.02 mm/s at 1000 Hz: 67 000 samples before the fold, far more than the detector keeps.
  RowSignal sig;
  sig.folds = {{8.0 / 6.0, 8.0}};
  sig.speed_mm_s = 0.02;
  sig.tail_mm = 0.02;
  sig.noise_n = 0.05;
  const Record r = sig.record();
  ASSERT_GT(r.size(), 60000u);
  FoldDetector d;
  for (std::size_t i = 0; i < r.size(); ++i) d.add(r.t_s[i], r.x_mm[i], r.f_n[i]);
  ASSERT_EQ(d.folds().size(), 1u);
  EXPECT_NEAR(d.prefoldStiffnessNPerMm(), 6.0, 0.02 * 6.0);
}

TEST_P(FoldDetectorAtRate, EachFoldIsReturnedOnlineWithinATenthOfASecond) {
  const RowSignal sig = row(0.05, 4);
  const Record r = sig.record();
  FoldDetector d;
  std::vector<double> returned_at_s;
  for (std::size_t i = 0; i < r.size(); ++i) {
    const auto fold = d.add(r.t_s[i], r.x_mm[i], r.f_n[i]);
    if (!fold) continue;
    returned_at_s.push_back(r.t_s[i]);
    ASSERT_EQ(d.folds().size(), returned_at_s.size());
    EXPECT_EQ(fold->t_s, d.folds().back().t_s);
    EXPECT_EQ(fold->force_n, d.folds().back().force_n);
    EXPECT_EQ(fold->position_mm, d.folds().back().position_mm);
  }
  ASSERT_EQ(returned_at_s.size(), 4u);
  for (std::size_t j = 0; j < 4; ++j) {
    const double delay_s = returned_at_s[j] - d.folds()[j].t_s;
    EXPECT_GT(delay_s, 0) << "fold " << j;
    EXPECT_LT(delay_s, 0.1) << "fold " << j;
    // And never before the snap: the sample that confirms it lies after the true peak.
    EXPECT_GT(returned_at_s[j], sig.foldTimeS(j)) << "fold " << j;
  }
}

TEST_P(FoldDetectorAtRate, GaugeDropoutsAreIgnored) {
  const RowSignal sig = row(0.02);
  Record r = sig.record();
  for (std::size_t i = 17; i < r.size(); i += 997) r.f_n[i] = std::nan("");
  Record kept;
  for (std::size_t i = 0; i < r.size(); ++i) {
    if (std::isnan(r.f_n[i])) continue;
    kept.t_s.push_back(r.t_s[i]);
    kept.x_mm.push_back(r.x_mm[i]);
    kept.f_n.push_back(r.f_n[i]);
  }
  const auto with_gaps = detect(r);
  const auto without = detect(kept);
  ASSERT_EQ(with_gaps.size(), 4u);
  ASSERT_EQ(without.size(), 4u);
  for (std::size_t j = 0; j < 4; ++j) EXPECT_EQ(with_gaps[j].force_n, without[j].force_n);
}

TEST(FoldDetector, AnExplicitMinimumDropCountsOnlyTheDeeperSnaps) {
  RowSignal sig;
  sig.folds = fourFolds();
  sig.noise_n = 0.02;
  const Record r = sig.record();
  FoldDetectorSettings s;
  s.min_drop_n = 5.0;  // only 8.15 N → 2.45 N sheds more than 5 N; 6.4 N → 1.92 N sheds 4.5 N
  const auto got = detect(r, s);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_NEAR(got[0].force_n, r.clean_n[sig.peakIndex(3)], forceTolerance(sig, r, 3));
}

TEST(FoldDetector, FindsTheFoldsOfAPredictedThesisRow) {
  const sim::FoldRowModel model(sim::kDefaultFoldMaterial, {},
                                {{sim::kHingeThicknessKey, {0.6, 0.8, 0.4, 1.0}}});
  const auto prediction = model.predict(0.02);
  const auto& curve = prediction.curve;
  ASSERT_EQ(prediction.events.size(), 4u);

  // The predicted curve travelled at 1 mm/s, sampled at 200 Hz with 0.02 N of noise; a fold is a jump
  // between two curve points at the same position.
  const double speed_mm_s = 1, rate_hz = 200, sd_n = 0.02;
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, sd_n);
  std::vector<double> t, x, f;
  std::size_t seg = 0;
  for (std::size_t i = 0;; ++i) {
    const double xi = speed_mm_s * static_cast<double>(i) / rate_hz;
    if (xi > curve.back().position_mm) break;
    while (seg + 2 < curve.size() && curve[seg + 1].position_mm <= xi) ++seg;
    const auto& a = curve[seg];
    const auto& b = curve[seg + 1];
    const double u =
        b.position_mm > a.position_mm ? (xi - a.position_mm) / (b.position_mm - a.position_mm) : 1;
    t.push_back(static_cast<double>(i) / rate_hz);
    x.push_back(xi);
    f.push_back(a.force_n + u * (b.force_n - a.force_n) + noise(rng));
  }
  const auto got = analysis::detectFolds(t, x, f);
  ASSERT_EQ(got.size(), prediction.events.size());
  for (std::size_t j = 0; j < got.size(); ++j) {
    const auto& want = prediction.events[j];
    SCOPED_TRACE("fold of cell " + std::to_string(want.cell));
    EXPECT_NEAR(got[j].force_n, want.force_n, 4 * sd_n + 0.02);
    EXPECT_NEAR(got[j].position_mm, want.position_mm, 0.06);
    EXPECT_NEAR(got[j].force_after_n, want.force_after_n, 5 * sd_n);
  }
}

TEST(FoldDetector, BadSettingsAndInputAreRefusedNamingWhatIsWrong) {
  auto message = [](FoldDetectorSettings s) -> std::string {
    try {
      FoldDetector d(s);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  FoldDetectorSettings s;
  s.sustain_s = -0.1;
  EXPECT_NE(message(s).find("sustain_s"), std::string::npos);
  s = {};
  s.min_drop_n = std::nan("");
  EXPECT_NE(message(s).find("min_drop_n"), std::string::npos);
  s = {};
  s.sustain_samples = 0;
  EXPECT_NE(message(s).find("sustain_samples"), std::string::npos);
  s = {};
  s.max_drop_s = -1;
  EXPECT_NE(message(s).find("max_drop_s"), std::string::npos);
  EXPECT_EQ(message({}), "");

  try {
    analysis::detectFolds({0, 1}, {0, 1}, {0});
    ADD_FAILURE() << "vectors of different lengths were accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("differ in length"), std::string::npos);
  }
}
