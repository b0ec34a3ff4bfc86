// Spring models: Qiu's curved beam against its closed forms, the bit-cell energy model and its thesis trends,
// the 75-spring sweep and parameter errors.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "analysis/spring/spring_features.h"
#include "sim/spring/spring_model.h"
#include "sim/spring/spring_models.h"

using namespace metabench;

namespace {

constexpr double kPi4 = sim::kPi * sim::kPi * sim::kPi * sim::kPi;

sim::ParamValues beam(double q, bool twin) {
  // l = 40 mm, t = 0.3 mm, h = Q t.
  return {{"span_mm", 40}, {"apex_mm", q * 0.3},         {"thickness_mm", 0.3},
          {"width_mm", 5}, {"youngs_modulus_mpa", 2400}, {"twin", twin ? 1.0 : 0.0}};
}

}  // namespace

// Qiu's first branch as published (with its square roots), against the expanded form used by the model.
TEST(CurvedBeam, FirstBranchMatchesPublishedForm) {
  for (double q : {3.0, 6.0, 10.0}) {
    sim::CurvedBeamBranches b{q};
    const double r = std::sqrt(0.25 - 4 / (3 * q * q));
    for (double delta : {0.1, 0.7, 1.3, 1.9, 2.2}) {
      const double published = 1.5 * kPi4 * q * q * delta * (delta - 1.5 + r) * (delta - 1.5 - r);
      EXPECT_NEAR(b.f1(delta), published, 1e-9 * std::abs(published) + 1e-9)
          << "Q=" << q << " delta=" << delta;
    }
  }
}

// The higher-mode branches are bifurcations: they meet F1 where their amplitude becomes real.
TEST(CurvedBeam, BranchesJoinFirstModeAtTheirEnds) {
  for (double q : {4.0, 6.0, 10.0}) {
    sim::CurvedBeamBranches b{q};
    for (auto [range, f] : {std::pair{b.range2(), &sim::CurvedBeamBranches::f2},
                            std::pair{b.range3(), &sim::CurvedBeamBranches::f3}}) {
      ASSERT_LT(range.first, range.second);
      EXPECT_NEAR((b.*f)(range.first), b.f1(range.first), 1e-6 * kPi4) << "Q=" << q;
      EXPECT_NEAR((b.*f)(range.second), b.f1(range.second), 1e-6 * kPi4) << "Q=" << q;
    }
  }
}

// Qiu et al. 2004: twin-beam peak ≈ 735 (Q = 6) … 763 (Q = 10), valley ≈ −345 … −374 (units E I h / l³), F3
// through zero at Δ = 4/3, second stable state at Δ = 3/2 + sqrt(1/4 − 4/(3Q²)).
TEST(CurvedBeam, TwinBeamMatchesQiuWithinThreePercent) {
  struct Case {
    double q, peak, valley;
  };
  for (Case c : {Case{6, 735, -345}, Case{10, 763, -374}}) {
    auto model = sim::makeSpringModel("curved-beam", beam(c.q, true));
    const auto& cb = dynamic_cast<const sim::CurvedBeamModel&>(*model);
    const double unit = cb.forceScaleN(), h = c.q * 0.3;
    const auto p = analysis::predictSpring(*model, 0, 4001);
    ASSERT_TRUE(p.quantities.bistable);
    EXPECT_NEAR(p.quantities.charge_force_n / unit, c.peak, 0.03 * c.peak) << "Q=" << c.q;
    EXPECT_NEAR(-p.points.valley_n / unit, -c.valley, 0.03 * -c.valley) << "Q=" << c.q;
    EXPECT_NEAR(p.quantities.trigger_force_n / unit, -c.valley, 0.03 * -c.valley);
    EXPECT_NEAR(p.points.unstable_mm / h, 4.0 / 3.0, 0.01);
    const double second = 1.5 + std::sqrt(0.25 - 4 / (3 * c.q * c.q));
    EXPECT_NEAR(p.quantities.stroke_mm / h, second, 0.03 * second);
    // Path independent: the return retraces the push.
    EXPECT_NEAR(p.quantities.output_energy_mj, p.quantities.charge_energy_mj,
                1e-3 * p.quantities.charge_energy_mj);
  }
}

// A single beam snaps through the antisymmetric mode at a much lower force, and barely pulls back.
TEST(CurvedBeam, SingleBeamSnapsThroughSecondMode) {
  for (double q : {6.0, 10.0}) {
    auto twin = sim::makeSpringModel("curved-beam", beam(q, true));
    auto single = sim::makeSpringModel("curved-beam", beam(q, false));
    const double unit = dynamic_cast<const sim::CurvedBeamModel&>(*single).forceScaleN();
    const auto pt = analysis::predictSpring(*twin, 0, 2001);
    const auto ps = analysis::predictSpring(*single, 0, 2001);
    EXPECT_LT(ps.quantities.charge_force_n, 0.6 * pt.quantities.charge_force_n);
    // F2 = N2² π²/2 (1 − Δ) + 2π⁴ Δ: the peak is F2 at the start of its range.
    sim::CurvedBeamBranches b{q};
    EXPECT_NEAR(ps.quantities.charge_force_n / unit, b.f2(b.range2().first), 0.005 * b.f2(b.range2().first));
    EXPECT_LT(ps.quantities.trigger_force_n, 0.1 * pt.quantities.trigger_force_n);
  }
}

TEST(CurvedBeam, LowArchIsNotBistable) {
  auto model = sim::makeSpringModel("curved-beam", beam(2.0, true));  // Q < 4/sqrt(3)
  const auto p = analysis::predictSpring(*model, 2.0 * 0.6, 1001);
  EXPECT_FALSE(p.quantities.bistable);
  EXPECT_EQ(p.quantities.stroke_mm, 0);
}

// The force is the derivative of the energy.
TEST(BitCell, ForceIsEnergyDerivative) {
  auto model = sim::makeSpringModel("bit-cell", {});
  const auto& bc = dynamic_cast<const sim::BitCellModel&>(*model);
  for (double d : {0.05, 0.5, 1.7, 3.0, 3.9, 4.3}) {
    double f = 0;
    bc.energy(d, &f);
    const double h = 1e-5;
    const double numeric = (bc.energy(d + h) - bc.energy(d - h)) / (2 * h);
    EXPECT_NEAR(f, numeric, 1e-4 * std::max(1.0, std::abs(f))) << "d=" << d;
  }
}

TEST(BitCell, DefaultsAreABistableSpringOfAFewNewtons) {
  auto model = sim::makeSpringModel("bit-cell", {});
  const auto p = analysis::predictSpring(*model, 0, 1001);
  ASSERT_TRUE(p.quantities.bistable);
  EXPECT_GT(p.quantities.charge_force_n, 1);
  EXPECT_LT(p.quantities.charge_force_n, 30);
  EXPECT_GT(p.quantities.trigger_force_n, 0.3);
  EXPECT_GT(p.quantities.stroke_mm, 1);
  EXPECT_LT(p.quantities.stroke_mm, 6);
  // The second stable state lies inside the arms' mirror position, and the travel passes it.
  EXPECT_LT(p.points.stable_mm, model->travelMm());
}

// Far beyond the arms' reach the force stays finite and keeps resisting (a stage overshoot must not yield
// NaN).
TEST(BitCell, OvershootGivesFiniteStiffReaction) {
  auto model = sim::makeSpringModel("bit-cell", {});
  const auto& bc = dynamic_cast<const sim::BitCellModel&>(*model);
  sim::SpringState state;
  const double hi = bc.limitMm(true), lo = bc.limitMm(false);
  const double at_hi = model->forceN(hi, state), past_hi = model->forceN(hi + 5, state);
  EXPECT_TRUE(std::isfinite(past_hi));
  EXPECT_GT(past_hi, at_hi);
  const double at_lo = model->forceN(lo, state), past_lo = model->forceN(lo - 5, state);
  EXPECT_TRUE(std::isfinite(past_lo));
  EXPECT_LT(past_lo, at_lo);
  EXPECT_TRUE(std::isfinite(model->forceN(1e3, state)));
}

TEST(BitCell, BridgeForcePlateausAtSecondModeBuckling) {
  auto model = sim::makeSpringModel("bit-cell", {});
  const auto& bc = dynamic_cast<const sim::BitCellModel&>(*model);
  double small = 0, large = 0, s_small = 0, s_large = 0;
  bc.bridgeEnergy(1e-4, &small, &s_small);
  bc.bridgeEnergy(0.5, &large, &s_large);
  EXPECT_EQ(s_small, 0);  // below the buckling load only axial compression
  EXPECT_NEAR(small, bc.geometry().bridge_ea_n / bc.geometry().bridge_length_mm * 1e-4, 1e-9);
  EXPECT_GT(s_large, 0);
  EXPECT_NEAR(large, bc.bridgeBucklingLoadN(), 1e-6 * large);
}

TEST(SpringSweep, HasTheThesisGrid) {
  const auto sweep = sim::thesisSpringSweep();
  ASSERT_EQ(sweep.size(), 75u);
  std::set<std::tuple<double, double, double, double>> unique;
  for (const auto& p : sweep) {
    unique.insert({p.at("arm_angle_deg"), p.at("bridge_length_ratio"), p.at("bridge_thickness_factor"),
                   p.at("bridge_buckle_ratio")});
    EXPECT_DOUBLE_EQ(p.at("thickness_mm"), 0.18);
    EXPECT_GE(p.at("bridge_length_ratio"), 0.45);
    EXPECT_LE(p.at("bridge_length_ratio"), 0.85);
    EXPECT_GE(sim::thesisStrengthLevel(p.at("bridge_thickness_factor")), 0);
    EXPECT_NO_THROW(sim::makeSpringModel("bit-cell", p));
  }
  EXPECT_EQ(unique.size(), 75u);
  EXPECT_EQ(sweep[0].at("arm_angle_deg"), 20);
  EXPECT_EQ(sweep[74].at("arm_angle_deg"), 40);
}

namespace {

struct SweepGrid {
  analysis::SpringQuantities q[3][5][5];  // angle, length, strength
};

const SweepGrid& sweepGrid() {
  static const SweepGrid grid = [] {
    SweepGrid g;
    const auto sweep = sim::thesisSpringSweep();
    for (std::size_t i = 0; i < sweep.size(); ++i) {
      auto model = sim::makeSpringModel("bit-cell", sweep[i]);
      g.q[i / 25][(i / 5) % 5][i % 5] = analysis::predictSpring(*model, 0, 600).quantities;
    }
    return g;
  }();
  return grid;
}

}  // namespace

// Thesis 5.4.4: most 20° springs are not bistable; bistability does not fall with the arm angle.
TEST(SpringSweep, FewTwentyDegreeSpringsAreBistable) {
  const auto& g = sweepGrid();
  int count[3] = {0, 0, 0};
  for (int a = 0; a < 3; ++a)
    for (int l = 0; l < 5; ++l)
      for (int s = 0; s < 5; ++s) count[a] += g.q[a][l][s].bistable;
  EXPECT_LE(count[0], 8);
  EXPECT_GE(count[0], 1);
  EXPECT_GE(count[1], count[0]);
  EXPECT_GE(count[2], count[1]);
}

// Thesis 5.4.4: charge force, trigger force, stroke and output energy grow with arm angle and bridge strength
// and shrink with bridge length. Checked on every pair of neighbouring bistable springs.
TEST(SpringSweep, QuantitiesFollowTheThesisTrends) {
  const auto& g = sweepGrid();
  int pairs = 0;
  auto grows = [&](const analysis::SpringQuantities& lo, const analysis::SpringQuantities& hi,
                   const char* what) {
    if (!lo.bistable || !hi.bistable) return;
    ++pairs;
    EXPECT_GT(hi.charge_force_n, lo.charge_force_n) << what;
    EXPECT_GT(hi.trigger_force_n, lo.trigger_force_n) << what;
    EXPECT_GT(hi.output_energy_mj, lo.output_energy_mj) << what;
    EXPECT_GE(hi.stroke_mm, lo.stroke_mm - 1e-3) << what;
  };
  for (int a = 0; a < 3; ++a) {
    for (int l = 0; l < 5; ++l) {
      for (int s = 0; s < 5; ++s) {
        if (a + 1 < 3) grows(g.q[a][l][s], g.q[a + 1][l][s], "arm angle");
        if (s + 1 < 5) grows(g.q[a][l][s], g.q[a][l][s + 1], "bridge strength");
        if (l + 1 < 5) grows(g.q[a][l + 1][s], g.q[a][l][s], "shorter bridge");
      }
    }
  }
  EXPECT_GT(pairs, 20);
}

TEST(SpringModels, BadParametersNameTheKey) {
  try {
    sim::makeSpringModel("bit-cell", {{"arm_angle_deg", 90}});
    FAIL();
  } catch (const sim::ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("arm_angle_deg"), std::string::npos);
  }
  try {
    sim::makeSpringModel("curved-beam", {{"thickness", 1}});
    FAIL();
  } catch (const sim::ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("thickness"), std::string::npos);
  }
  EXPECT_THROW(sim::makeSpringModel("leaf", {}), sim::ParamError);
  EXPECT_EQ(sim::springModelNames().size(), 2u);
  EXPECT_EQ(std::string(sim::kDefaultSpringModel), "bit-cell");
}
