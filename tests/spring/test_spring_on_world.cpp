// A virtual spring mounted in the simulated world: a displacement-controlled push and return through the load
// frame, analysed like a measurement, reproduces the specimen's hidden truth.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "analysis/spring/spring_features.h"
#include "sim/clock.h"
#include "sim/spring/virtual_spring.h"
#include "sim/world.h"

using namespace metabench;

namespace {

struct Stroke {
  std::vector<analysis::CurvePoint> forward, back;
};

// Stage from 0 to contact + travel and back at `speed`, sampled every `dt`; d is the stage position minus the
// contact position (what a spring test records).
Stroke runStroke(sim::World& world, double contact, double travel, double speed, double dt) {
  Stroke s;
  const double out_s = (contact + travel) / speed + 0.5;
  world.commandMove(contact + travel, speed, 200, 0);
  double t = 0;
  for (; t < out_s; t += dt) {
    const double f = world.forceAt(t);
    const double x = world.kinematicsAt(t).position_mm;
    if (x >= contact) s.forward.push_back({x - contact, f});
  }
  world.commandMove(0, speed, 200, t);
  const double back_until = t + (contact + travel) / speed + 0.5;
  for (; t < back_until; t += dt) {
    const double f = world.forceAt(t);
    const double x = world.kinematicsAt(t).position_mm;
    if (x >= contact) s.back.push_back({x - contact, f});
  }
  return s;
}

}  // namespace

TEST(SpringOnWorld, MeasuredQuantitiesMatchTheHiddenTruth) {
  sim::SimClock clock;
  sim::WorldConfig config;
  config.frame_compliance_mm_per_n = 0.002;
  sim::World world(clock, config);
  world.setPosition(0);
  auto spring =
      std::make_shared<sim::VirtualSpring>("bit-cell", sim::ParamValues{}, sim::springDeviationFromSeed(9));
  const double travel = spring->trueModel().travelMm();
  world.mount(spring, 2.0);
  const auto measured = runStroke(world, 2.0, travel, 1.0, 0.002);
  ASSERT_GT(measured.forward.size(), 1000u);
  const auto m = analysis::springQuantities(measured.forward, measured.back);
  const auto truth = analysis::virtualSpringTruth(*spring, travel, 4000).quantities;
  ASSERT_TRUE(m.bistable);
  // Zero-force positions do not see the frame compliance; forces and energies only slightly (c F d ≪ F d).
  EXPECT_NEAR(m.stroke_mm, truth.stroke_mm, 0.01);
  EXPECT_NEAR(m.charge_force_n, truth.charge_force_n, 0.02 * truth.charge_force_n);
  EXPECT_NEAR(m.trigger_force_n, truth.trigger_force_n, 0.03 * truth.trigger_force_n);
  EXPECT_NEAR(m.charge_energy_mj, truth.charge_energy_mj, 0.02 * truth.charge_energy_mj);
  EXPECT_NEAR(m.output_energy_mj, truth.output_energy_mj, 0.02 * truth.output_energy_mj);
  // The losses are visible in the measurement.
  const double ratio = m.output_energy_mj / m.charge_energy_mj;
  EXPECT_GT(ratio, 0.65);
  EXPECT_LT(ratio, 0.75);
}
