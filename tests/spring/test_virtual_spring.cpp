// The virtual spring: hidden as-printed parameters, hysteresis that dissipates, state handling.
#include <gtest/gtest.h>

#include <cmath>

#include "analysis/spring/spring_features.h"
#include "sim/spring/virtual_spring.h"

using namespace metabench;

TEST(VirtualSpring, DeviationFromSeedIsDeterministicAndInRange) {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const auto a = sim::springDeviationFromSeed(seed), b = sim::springDeviationFromSeed(seed);
    EXPECT_EQ(a.youngs_factor, b.youngs_factor);
    EXPECT_GE(a.youngs_factor, 1.10);
    EXPECT_LE(a.youngs_factor, 1.20);
    EXPECT_GE(a.hysteresis_eta, 0.16);
    EXPECT_LE(a.hysteresis_eta, 0.20);
  }
  EXPECT_NE(sim::springDeviationFromSeed(1).youngs_factor, sim::springDeviationFromSeed(2).youngs_factor);
}

TEST(VirtualSpring, TruthHoldsTheAsPrintedParameters) {
  sim::SpringDeviation dev;
  dev.youngs_factor = 1.15;
  dev.thickness_factor = 1.02;
  sim::VirtualSpring spring("bit-cell", {{"youngs_modulus_mpa", 2000}}, dev);
  const auto t = spring.truth();
  EXPECT_DOUBLE_EQ(t.at("youngs_modulus_mpa"), 2300);
  EXPECT_DOUBLE_EQ(t.at("thickness_mm"), 0.18 * 1.02);
  EXPECT_DOUBLE_EQ(t.at("hysteresis_eta"), dev.hysteresis_eta);
  EXPECT_DOUBLE_EQ(spring.nominal().at("youngs_modulus_mpa"), 2000);
}

// Thesis 5.4.4: output energy 66–73 % of the charge energy; the hysteresis puts the virtual spring there.
TEST(VirtualSpring, OutputIsTwoThirdsToThreeQuartersOfCharge) {
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    sim::VirtualSpring spring("bit-cell", {}, sim::springDeviationFromSeed(seed));
    const auto truth = analysis::virtualSpringTruth(spring, 0, 2000);
    ASSERT_TRUE(truth.quantities.bistable) << "seed " << seed;
    const double ratio = truth.quantities.output_energy_mj / truth.quantities.charge_energy_mj;
    EXPECT_GT(ratio, 0.65) << "seed " << seed;
    EXPECT_LT(ratio, 0.75) << "seed " << seed;
  }
}

// The as-printed spring is stiffer than predicted (E factor > 1), so it pushes harder than the nominal model.
TEST(VirtualSpring, DiffersFromTheNominalPrediction) {
  sim::VirtualSpring spring("bit-cell", {}, sim::springDeviationFromSeed(3));
  auto nominal = sim::makeSpringModel("bit-cell", {});
  const auto pred = analysis::predictSpring(*nominal, 0, 1000);
  const auto truth = analysis::virtualSpringTruth(spring, nominal->travelMm(), 1000);
  EXPECT_GT(truth.quantities.charge_force_n, 1.1 * pred.quantities.charge_force_n);
}

// Around any closed loop of deflection the hysteresis takes energy out: ∮ F dd > 0.
TEST(VirtualSpring, HysteresisDissipatesOnEveryLoop) {
  sim::SpringDeviation dev;
  dev.viscous_n_s_per_mm = 0;
  sim::VirtualSpring spring("curved-beam", {}, dev);
  for (double amplitude : {0.3, 1.5, 4.0}) {
    spring.reset();
    double work = 0, prev_d = 0, prev_f = spring.force(0, 0);
    const int n = 4000;
    for (int i = 1; i <= n; ++i) {
      const double d = amplitude * 0.5 * (1 - std::cos(2 * M_PI * i / n));
      const double f = spring.force(d, 0);
      work += 0.5 * (f + prev_f) * (d - prev_d);
      prev_d = d;
      prev_f = f;
    }
    EXPECT_GT(work, 0) << "amplitude " << amplitude;
  }
}

TEST(VirtualSpring, PeekDoesNotChangeStateAndResetRestores) {
  sim::VirtualSpring spring("bit-cell", {}, sim::springDeviationFromSeed(5));
  std::vector<double> first;
  for (int i = 0; i <= 100; ++i) first.push_back(spring.force(0.045 * i, 1.0));
  spring.reset();
  for (int i = 0; i <= 100; ++i) {
    const double d = 0.045 * i;
    const double peek = spring.peekForce(d, 1.0);
    spring.peekForce(d + 0.3, -2.0);  // must not disturb
    EXPECT_DOUBLE_EQ(spring.force(d, 1.0), first[i]);
    EXPECT_DOUBLE_EQ(peek, first[i]);
  }
}

TEST(VirtualSpring, ViscousTermFollowsVelocity) {
  sim::SpringDeviation dev;
  dev.viscous_n_s_per_mm = 0.01;
  sim::VirtualSpring spring("bit-cell", {}, dev);
  spring.force(1.0, 0);
  EXPECT_NEAR(spring.peekForce(1.0, 5.0) - spring.peekForce(1.0, 0.0), 0.05, 1e-12);
}

TEST(VirtualSpring, RejectsBadDeviation) {
  sim::SpringDeviation dev;
  dev.hysteresis_eta = 1.5;
  EXPECT_THROW(sim::VirtualSpring("bit-cell", {}, dev), sim::ParamError);
  EXPECT_THROW(sim::VirtualSpring("bit-cell", {{"nope", 1}}, {}), sim::ParamError);
}

TEST(VirtualSpring, SpecimenScatterIsPerSpecimenDeterministicAndOfTheSetSize) {
  sim::SpringDeviation batch;
  batch.youngs_factor = 1.15;
  batch.thickness_factor = 1.02;
  // The same specimen always gets the same draw; another specimen or another world seed a different one.
  const auto a = sim::scatterSpringDeviation(batch, 42, 7, 1.0);
  const auto b = sim::scatterSpringDeviation(batch, 42, 7, 1.0);
  EXPECT_EQ(a.youngs_factor, b.youngs_factor);
  EXPECT_EQ(a.thickness_factor, b.thickness_factor);
  EXPECT_NE(a.youngs_factor, sim::scatterSpringDeviation(batch, 42, 8, 1.0).youngs_factor);
  EXPECT_NE(a.youngs_factor, sim::scatterSpringDeviation(batch, 43, 7, 1.0).youngs_factor);
  // Only stiffness and geometry scatter; the losses are the batch's.
  EXPECT_EQ(a.hysteresis_eta, batch.hysteresis_eta);
  EXPECT_EQ(a.viscous_n_s_per_mm, batch.viscous_n_s_per_mm);
  // 0 % is the batch itself.
  const auto none = sim::scatterSpringDeviation(batch, 42, 7, 0.0);
  EXPECT_EQ(none.youngs_factor, batch.youngs_factor);
  EXPECT_EQ(none.thickness_factor, batch.thickness_factor);
  EXPECT_THROW(sim::scatterSpringDeviation(batch, 42, 7, -1), sim::ParamError);
  EXPECT_THROW(sim::scatterSpringDeviation(batch, 42, 7, 11), sim::ParamError);

  // Over 2000 specimens: each factor has the set relative standard deviation (2 %), mean at the batch value,
  // no draw beyond 3 standard deviations, and the two factors are uncorrelated.
  const int n = 2000;
  double sy = 0, syy = 0, st = 0, stt = 0, syt = 0;
  for (int id = 1; id <= n; ++id) {
    const auto d = sim::scatterSpringDeviation(batch, 42, id, 2.0);
    const double y = d.youngs_factor / batch.youngs_factor - 1,
                 t = d.thickness_factor / batch.thickness_factor - 1;
    EXPECT_LE(std::abs(y), 0.06 + 1e-12);
    EXPECT_LE(std::abs(t), 0.06 + 1e-12);
    sy += y;
    syy += y * y;
    st += t;
    stt += t * t;
    syt += y * t;
  }
  const double my = sy / n, mt = st / n;
  const double sdy = std::sqrt(syy / n - my * my), sdt = std::sqrt(stt / n - mt * mt);
  EXPECT_NEAR(my, 0, 0.002);
  EXPECT_NEAR(mt, 0, 0.002);
  EXPECT_NEAR(sdy, 0.02, 0.002);
  EXPECT_NEAR(sdt, 0.02, 0.002);
  EXPECT_LT(std::abs((syt / n - my * mt) / (sdy * sdt)), 0.1);
}
