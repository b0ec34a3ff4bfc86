// Spring curve features on analytic curves with known closed forms, under noise and quantisation, and on
// curves that are not bistable or stop early.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "analysis/spring/spring_features.h"

using namespace metabench::analysis;

namespace {

// F = k d (d − a)(d − b): stable at 0 and b, unstable at a.
struct Cubic {
  double k, a, b;
  double f(double d) const { return k * d * (d - a) * (d - b); }
  // ∫0^x F dd
  double work(double x) const {
    return k * (std::pow(x, 4) / 4 - (a + b) * std::pow(x, 3) / 3 + a * b * x * x / 2);
  }
  // Extremes of F: roots of 3d² − 2(a + b)d + ab.
  double peakAt() const { return ((a + b) - std::sqrt((a + b) * (a + b) - 3 * a * b)) / 3; }
  double valleyAt() const { return ((a + b) + std::sqrt((a + b) * (a + b) - 3 * a * b)) / 3; }
};

struct Sampled {
  std::vector<CurvePoint> forward, back;
};

// Push 0 → travel, return travel → 0; optional Gaussian noise and quantisation of the force.
Sampled sample(const Cubic& c, double travel, int n, double noise = 0, double quantum = 0,
               unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0, noise > 0 ? noise : 1);
  auto measure = [&](double d) {
    double f = c.f(d);
    if (noise > 0) f += gauss(rng);
    if (quantum > 0) f = quantum * std::round(f / quantum);
    return f;
  };
  Sampled s;
  for (int i = 0; i < n; ++i) {
    const double d = travel * i / (n - 1);
    s.forward.push_back({d, measure(d)});
  }
  for (int i = n - 1; i >= 0; --i) {
    const double d = travel * i / (n - 1);
    s.back.push_back({d, measure(d)});
  }
  return s;
}

}  // namespace

TEST(SpringFeatures, CubicClosedForms) {
  const Cubic c{2.0, 1.5, 4.0};  // peak ≈ 4.2 N at 0.64 mm, valley ≈ −7.5 N at 3.1 mm
  const auto s = sample(c, 4.6, 2001);
  const auto a = analyzeSpring(s.forward, s.back);
  const auto& q = a.quantities;
  ASSERT_TRUE(q.bistable);
  EXPECT_NEAR(q.charge_force_n, c.f(c.peakAt()), 1e-4);
  EXPECT_NEAR(a.points.charge_peak_mm, c.peakAt(), 0.003);
  EXPECT_NEAR(q.trigger_force_n, -c.f(c.valleyAt()), 1e-4);
  EXPECT_NEAR(a.points.unstable_mm, c.a, 1e-4);
  EXPECT_NEAR(q.stroke_mm, c.b, 1e-4);
  EXPECT_NEAR(q.charge_energy_mj, c.work(c.a), 1e-4);
  EXPECT_NEAR(q.trigger_energy_mj, c.work(c.a) - c.work(c.b), 1e-4);
  EXPECT_NEAR(q.output_energy_mj, c.work(c.a), 1e-4);
}

// 0.003 N noise and 0.001 N quantisation on thousands of samples: the features stay within a few noise
// levels.
TEST(SpringFeatures, RobustToNoiseAndQuantisation) {
  const Cubic c{0.4, 1.2, 3.0};  // peak ≈ 0.35 N, valley ≈ −0.55 N: noise is about 1 % of the forces
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const auto s = sample(c, 3.5, 5000, 0.003, 0.001, seed);
    const auto a = analyzeSpring(s.forward, s.back);
    const auto& q = a.quantities;
    ASSERT_TRUE(q.bistable) << "seed " << seed;
    EXPECT_NEAR(q.charge_force_n, c.f(c.peakAt()), 0.004) << "seed " << seed;
    EXPECT_NEAR(q.trigger_force_n, -c.f(c.valleyAt()), 0.004) << "seed " << seed;
    EXPECT_NEAR(q.stroke_mm, c.b, 0.01) << "seed " << seed;
    EXPECT_NEAR(a.points.unstable_mm, c.a, 0.01) << "seed " << seed;
    EXPECT_NEAR(q.charge_energy_mj, c.work(c.a), 0.005 * c.work(c.a)) << "seed " << seed;
    EXPECT_NEAR(q.output_energy_mj, c.work(c.a), 0.005 * c.work(c.a)) << "seed " << seed;
    EXPECT_NEAR(q.trigger_energy_mj, c.work(c.a) - c.work(c.b), 0.01 * (c.work(c.a) - c.work(c.b)))
        << "seed " << seed;
    EXPECT_GT(a.noise_n, 0.002);
    EXPECT_LT(a.noise_n, 0.005);
  }
}

// Position readings jitter too (encoder noise, 0.002 mm): steps that go back and forth must cancel in the
// energies.
TEST(SpringFeatures, RobustToPositionJitter) {
  const Cubic c{0.4, 1.2, 3.0};
  std::mt19937 rng(11);
  std::normal_distribution<double> jitter(0, 0.002), noise(0, 0.003);
  std::vector<CurvePoint> fw, bk;
  const int n = 5000;
  for (int i = 0; i < n; ++i) {
    const double d = 3.5 * i / (n - 1);
    fw.push_back({d + jitter(rng), c.f(d) + noise(rng)});
  }
  for (int i = n - 1; i >= 0; --i) {
    const double d = 3.5 * i / (n - 1);
    bk.push_back({d + jitter(rng), c.f(d) + noise(rng)});
  }
  const auto q = springQuantities(fw, bk);
  ASSERT_TRUE(q.bistable);
  EXPECT_NEAR(q.stroke_mm, c.b, 0.01);
  EXPECT_NEAR(q.charge_energy_mj, c.work(c.a), 0.01 * c.work(c.a));
  EXPECT_NEAR(q.output_energy_mj, c.work(c.a), 0.01 * c.work(c.a));
  EXPECT_NEAR(q.trigger_energy_mj, c.work(c.a) - c.work(c.b), 0.02 * (c.work(c.a) - c.work(c.b)));
}

// Noise that dithers around zero near the crossings must not create extra lobes.
TEST(SpringFeatures, NoiseAtZeroDoesNotSplitLobes) {
  // A shallow cubic: the force stays within a few noise levels of zero over long stretches near its roots.
  const Cubic c{0.05, 1.0, 2.0};
  const auto s = sample(c, 2.4, 4000, 0.003, 0.001, 7);
  const auto q = springQuantities(s.forward, s.back);
  ASSERT_TRUE(q.bistable);
  EXPECT_NEAR(q.stroke_mm, 2.0, 0.05);
  EXPECT_NEAR(q.charge_energy_mj, c.work(1.0), 0.1 * c.work(1.0));
}

TEST(SpringFeatures, MonostableSpringReportsWorkAndNoStroke) {
  // F = 2 d + d³: always pushes back.
  std::vector<CurvePoint> fw, bk;
  for (int i = 0; i <= 1000; ++i) {
    const double d = 2.0 * i / 1000;
    fw.push_back({d, 2 * d + d * d * d});
  }
  for (int i = 1000; i >= 0; --i) {
    const double d = 2.0 * i / 1000;
    bk.push_back({d, 0.8 * (2 * d + d * d * d)});  // 20 % loss on the way back
  }
  const auto q = springQuantities(fw, bk);
  EXPECT_FALSE(q.bistable);
  EXPECT_EQ(q.stroke_mm, 0);
  EXPECT_EQ(q.trigger_force_n, 0);
  EXPECT_EQ(q.trigger_energy_mj, 0);
  EXPECT_NEAR(q.charge_force_n, 12, 1e-9);
  EXPECT_NEAR(q.charge_energy_mj, 4 + 4, 1e-4);  // ∫ 2d + d³ = d² + d⁴/4 at 2
  EXPECT_NEAR(q.output_energy_mj, 0.8 * 8, 1e-4);
}

// A spring that snaps but never comes back up inside the travel (no second stable state) is not bistable.
TEST(SpringFeatures, SnapWithoutSecondStateIsNotBistable) {
  const Cubic c{1.0, 1.0, 3.0};
  const auto s = sample(c, 2.5, 1001);  // stops in the negative lobe
  const auto q = springQuantities(s.forward, s.back);
  EXPECT_FALSE(q.bistable);
}

TEST(SpringFeatures, ReturnThatStopsInsideTheLobeGivesNaN) {
  const Cubic c{1.0, 1.0, 3.0};
  auto s = sample(c, 3.5, 1001);
  // Keep only the return from 3.5 down to 2.0 mm.
  std::vector<CurvePoint> partial;
  for (const auto& p : s.back) {
    if (p.d_mm >= 2.0) partial.push_back(p);
  }
  const auto q = springQuantities(s.forward, partial);
  ASSERT_TRUE(q.bistable);
  EXPECT_TRUE(std::isnan(q.trigger_energy_mj));
  EXPECT_TRUE(std::isnan(q.output_energy_mj));
  EXPECT_NEAR(q.stroke_mm, 3.0, 1e-3);
}

TEST(SpringFeatures, PreContactSamplesAreIgnored) {
  // Stage travels 0.5 mm before touching; the spring's own coordinate starts there.
  const Cubic c{2.0, 1.5, 4.0};
  std::vector<CurvePoint> fw, bk;
  for (int i = 0; i <= 2000; ++i) {
    const double x = 5.0 * i / 2000;
    fw.push_back({x, x < 0.5 ? 0.0 : c.f(x - 0.5)});
  }
  for (int i = 2000; i >= 0; --i) {
    const double x = 5.0 * i / 2000;
    bk.push_back({x, x < 0.5 ? 0.0 : c.f(x - 0.5)});
  }
  const auto a = analyzeSpring(fw, bk);
  EXPECT_NEAR(a.points.start_mm, 0.5, 3e-3);
  EXPECT_NEAR(a.quantities.stroke_mm, 4.0, 3e-3);
  EXPECT_NEAR(a.quantities.charge_energy_mj, c.work(1.5), 1e-3);
}

TEST(SpringFeatures, RejectsTooFewSamples) {
  EXPECT_THROW(springQuantities({{0, 0}, {1, 1}}, {}), std::invalid_argument);
}
