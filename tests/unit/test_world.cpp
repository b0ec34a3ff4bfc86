// The simulated world and the sim stage/gauge: motion profiles, force following position, compliance.
#include <gtest/gtest.h>

#include <cmath>

#include "config/section.h"
#include "drivers/registry.h"
#include "drivers/sim/sim_gauge.h"
#include "drivers/sim/sim_stage.h"
#include "sim/world.h"
#include "tests/fixtures/linear_specimen.h"

using namespace metabench;

namespace {

using metabench::testing::LinearSpecimen;

}  // namespace

TEST(World, TrapezoidReachesTargetAtPredictedTime) {
  sim::SimClock clock;
  sim::World world(clock, {});
  world.setPosition(0);
  world.commandMove(10, 5, 50, 0);  // 0.1 s accel (0.25 mm), cruise, 0.1 s decel
  EXPECT_NEAR(world.kinematicsAt(0.1).velocity_mm_s, 5, 1e-9);
  EXPECT_NEAR(world.kinematicsAt(0.1).position_mm, 0.25, 1e-9);
  double t_end = 0.1 + (10 - 0.5) / 5 + 0.1;
  EXPECT_TRUE(world.kinematicsAt(t_end - 0.01).moving);
  auto end = world.kinematicsAt(t_end + 1e-9);
  EXPECT_FALSE(end.moving);
  EXPECT_NEAR(end.position_mm, 10, 1e-9);
}

TEST(World, ReversalBrakesFirst) {
  sim::SimClock clock;
  sim::World world(clock, {});
  world.setPosition(0);
  world.commandMove(10, 5, 50, 0);
  world.commandMove(0, 5, 50, 1.0);  // moving +5 mm/s at 1 s; brakes 0.1 s, then returns
  auto k = world.kinematicsAt(1.05);
  EXPECT_GT(k.velocity_mm_s, 0);
  double x_turn = world.kinematicsAt(1.1).position_mm;
  EXPECT_NEAR(world.kinematicsAt(1.1).velocity_mm_s, 0, 1e-9);
  EXPECT_GT(x_turn, world.kinematicsAt(1.0).position_mm);
  EXPECT_NEAR(world.kinematicsAt(100).position_mm, 0, 1e-9);
}

TEST(World, StopDeceleratesToRest) {
  sim::SimClock clock;
  sim::World world(clock, {});
  world.commandMove(10, 5, 50, 0);
  world.commandStop(500, 0.5);  // 5 mm/s at 500 mm/s^2: 0.01 s, 0.025 mm
  double x = world.kinematicsAt(0.5).position_mm;
  auto rest = world.kinematicsAt(0.52);
  EXPECT_FALSE(rest.moving);
  EXPECT_NEAR(rest.position_mm, x + 0.025, 1e-9);
}

TEST(World, GaugeForceFollowsStageThroughCompliantFrame) {
  sim::SimClock clock;
  sim::World world(clock, {.frame_compliance_mm_per_n = 0.01, .seed = 1});
  world.mount(std::make_shared<LinearSpecimen>(2.0), 5.0);
  world.setPosition(7.0);  // 2 mm past contact: d + 0.01 * 2 d = 2 -> d = 2 / 1.02
  double f = world.forceAt(0);
  EXPECT_NEAR(world.lastDeflectionMm(), 2.0 / 1.02, 1e-6);
  EXPECT_NEAR(f, 2.0 * 2.0 / 1.02, 1e-5);
  world.setPosition(4.0);  // behind contact the tip is free
  EXPECT_EQ(world.forceAt(0), 0.0);
}

TEST(SimDrivers, StageRefusesOutOfTravelAndGaugeReadsSpecimen) {
  sim::SimClock clock;
  sim::World world(clock, {.frame_compliance_mm_per_n = 0, .seed = 1});
  auto opts = config::Section::parse("driver='sim-stage'\nmax_mm = 20\nmax_speed_mm_s = 10\n", "b.toml");
  auto gopts = config::Section::parse("driver='sim-gauge'\nnoise_n = 0\nresolution_n = 0.0001\n", "b.toml");
  drivers::DriverContext ctx{clock, &world};
  auto stage = drivers::createDevice({"stage", "sim-stage", opts}, ctx);
  auto gauge = drivers::createDevice({"gauge", "sim-gauge", gopts}, ctx);
  opts->markUsed("driver");
  gopts->markUsed("driver");
  EXPECT_NO_THROW(opts->finish());
  auto& s = dynamic_cast<drivers::LinearStage&>(*stage);
  auto& g = dynamic_cast<drivers::ForceGauge&>(*gauge);
  EXPECT_EQ(s.moveTo(5, 1).error().code, drivers::Errc::kNotReady);  // closed
  s.open();
  g.open();
  EXPECT_EQ(s.moveTo(25, 1).error().code, drivers::Errc::kOutOfRange);
  EXPECT_EQ(s.moveTo(5, 11).error().code, drivers::Errc::kOutOfRange);
  world.mount(std::make_shared<LinearSpecimen>(3.0), 2.0);
  ASSERT_TRUE(s.moveTo(4, 10).ok());
  clock.advance(5);
  auto st = s.status();
  ASSERT_TRUE(st.ok());
  EXPECT_NEAR(st.value().position_mm, 4, 1e-3);
  EXPECT_FALSE(st.value().moving);
  auto r = g.read();
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r.value().force_n, 6.0, 1e-3);
}

TEST(Registry, UnknownDriverNamesKeyAndKnownDrivers) {
  sim::SimClock clock;
  auto opts = config::Section::parse("driver = 'mark-11'\n", "b.toml");
  drivers::DriverContext ctx{clock, nullptr};
  try {
    drivers::createDevice({"gauge", "mark-11", opts}, ctx);
    FAIL();
  } catch (const config::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown driver 'mark-11'"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("sim-gauge"), std::string::npos);
  }
}
