// The slot drive: handle held along the stage axis only, force from the energy, refused directions.
#include <cmath>

#include <gtest/gtest.h>

#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/motion.h"
#include "sim/mechanism/reduced.h"
#include "sim/mechanism/slot.h"

using namespace metabench::sim::mechanism;

namespace {

SlotOptions quick(int samples = 41) {
  SlotOptions o;
  o.samples = samples;
  o.cell_size_mm = 20;
  o.hinge_stiffness_nmm = 5;
  return o;
}

// A 3-DoF mechanism with a curved path: a 2 x 2 all-shear grid anchored at its bottom-left cell's bottom
// edge (the right column's horizontal edges turn freely), the handle at the top right, free to move in both
// directions at rest; holding one coordinate leaves the other to the energy.
MechanismSpec twoDof() {
  MechanismSpec s = makeGrid({"SS", "SS"});
  s.name = "2x2 shear";
  s.anchors = {{0, 0}, {1, 0}};
  s.handle = {2, 2};
  s.path = {{2, 2}, {1.9, 2.05}, {1.8, 2.12}};
  s.track = {{2, 2}, {0, 2}, {2, 1}};
  return s;
}

// The energy (N·mm) of the minimum with the handle's coordinate along d at s_mm, by a fresh solve.
double energyAt(const MechanismSpec& spec, double s_mm) {
  SlotOptions o = quick(2);
  o.return_stroke = false;
  o.stroke_cells = s_mm / o.cell_size_mm;
  return predictSlot(spec, o).forward.back().energy_nmm;
}

class SlotExamples : public ::testing::TestWithParam<const char*> {};

TEST_P(SlotExamples, ConvergesHoldsTheHandleAlongDAndFollowsTheFilePath) {
  const MechanismSpec spec = loadMechanism(GetParam());
  const SlotPrediction p = predictSlot(spec, quick());
  EXPECT_EQ(p.solver_failures, 0);
  ASSERT_EQ(p.forward.size(), 41u);
  ASSERT_EQ(p.back.size(), 41u);
  // d is the direction of the path's start.
  const Eigen::Vector2d d0 = (spec.path[1] - spec.path[0]).normalized();
  EXPECT_NEAR(p.axis.direction.dot(d0), 1.0, 1e-12);
  for (const SlotSample& s : p.forward) {
    ASSERT_TRUE(s.converged) << s.s_mm;
    EXPECT_NEAR(s.handle_mm.x(), s.s_mm, 1e-4) << "the handle's coordinate along d is the stage's";
    ASSERT_EQ(s.tracked_mm.size(), spec.track.size());
  }
  EXPECT_NEAR(p.forward.back().s_mm, p.stroke_mm, 1e-9);
  // A 1-DoF mechanism follows its circle: the handle leaves the axis (y != 0) as the path does.
  const Eigen::Vector2d end = p.axis.toBench(spec.path.back(), p.cell_size_mm);
  EXPECT_NEAR(p.forward.back().handle_mm.y(), end.y(), 0.05 * std::abs(end.y()) + 1e-3);
  // Forward and back agree (an elastic mechanism without branches).
  for (std::size_t k = 0; k < p.forward.size(); ++k) {
    const SlotSample& b = p.back[p.back.size() - 1 - k];
    EXPECT_NEAR(b.s_mm, p.forward[k].s_mm, 1e-9);
    EXPECT_NEAR(b.force_n, p.forward[k].force_n, 1e-6);
  }
  // Rest data: every vertex and every non-void cell; the handle sits at the origin of the bench frame.
  EXPECT_EQ(p.rest_mm.size(), spec.vertices().size());
  for (std::size_t k = 0; k < p.vertices.size(); ++k) {
    if (p.vertices[k] == spec.handle) {
      EXPECT_LT(p.rest_mm[k].norm(), 1e-12);
    }
  }
  int solid = 0;
  for (int j = 0; j < spec.rows; ++j)
    for (int i = 0; i < spec.cols; ++i) solid += spec.solid(i, j) ? 1 : 0;
  EXPECT_EQ(static_cast<int>(p.outlines.size()), solid);
}

TEST_P(SlotExamples, ForceIsTheEnergyDerivative) {
  const MechanismSpec spec = loadMechanism(GetParam());
  const SlotPrediction p = predictSlot(spec, quick());
  double largest = 0;
  for (const SlotSample& s : p.forward) largest = std::max(largest, std::abs(s.force_n));
  ASSERT_GT(largest, 0.01) << "the drive must do work";
  // Central differences of the sampled energy against the force at the sample.
  for (std::size_t k = 1; k + 1 < p.forward.size(); k += 5) {
    const double dE = p.forward[k + 1].energy_nmm - p.forward[k - 1].energy_nmm;
    const double ds = p.forward[k + 1].s_mm - p.forward[k - 1].s_mm;
    EXPECT_NEAR(p.forward[k].force_n, dE / ds, 2e-3 * largest) << "s = " << p.forward[k].s_mm;
  }
  // Energy grows with the stroke from the rest minimum; the first sample is the rest state.
  EXPECT_NEAR(p.forward.front().energy_nmm, 0, 1e-12);
  EXPECT_GT(p.forward.back().energy_nmm, 0);
}

INSTANTIATE_TEST_SUITE_P(Files, SlotExamples,
                         ::testing::Values("config/mechanisms/four_bar.json",
                                           "config/mechanisms/door_latch.json"));

TEST(SlotDrive, OtherCoordinateIsFreeAndAtTheEnergyMinimum) {
  const MechanismSpec spec = twoDof();
  const SlotPrediction p = predictSlot(spec, quick(21));
  ASSERT_EQ(p.solver_failures, 0);
  const SlotSample& end = p.forward.back();
  // Held along d only, the handle does not follow the (curved) path's other coordinate ...
  MotionResult held = simulate(spec);
  ASSERT_TRUE(held.frames.back().converged);
  const Eigen::Vector2d pathHeld = p.axis.toBench(held.frames.back().handle, p.cell_size_mm);
  EXPECT_GT(std::abs(pathHeld.y() - end.handle_mm.y()), 1e-3)
      << "a slot-held handle must not be pinned to the file's path";
  // ... and it sits where the energy is lowest across d: moving the handle across d (both coordinates held)
  // can only raise the energy, to first order not at all.
  // Both coordinates held, reached from rest along a straight line.
  auto energyHeldAt = [&](double y_mm) {
    const Eigen::Vector2d target =
        p.axis.handle_rest + (end.s_mm * p.axis.direction + y_mm * p.axis.normal) / p.cell_size_mm;
    PathFollower follower(spec, makeFormulation(spec, FormulationKind::kReduced), MotionOptions{});
    Frame last;
    for (int k = 1; k <= 20; ++k)
      last = follower.step(p.axis.handle_rest + (target - p.axis.handle_rest) * k / 20.0);
    EXPECT_TRUE(last.converged && last.reached && last.mobile_directions == 2);
    return 5.0 * last.energy;
  };
  const double h = 0.05;  // mm
  const double e0 = energyHeldAt(end.handle_mm.y());
  const double ep = energyHeldAt(end.handle_mm.y() + h), em = energyHeldAt(end.handle_mm.y() - h);
  EXPECT_NEAR(e0, end.energy_nmm, 1e-6 * std::max(1.0, e0));
  const double across_n = (ep - em) / (2 * h);
  EXPECT_NEAR(across_n, 0, 1e-3 * std::abs(end.force_n) + 1e-6) << "force across the stage axis";
  EXPECT_GT(ep, e0);
  EXPECT_GT(em, e0);
  // The along-d force matches a finite difference of fresh solves too.
  const double fd = (energyAt(spec, end.s_mm + h) - energyAt(spec, end.s_mm - h)) / (2 * h);
  EXPECT_NEAR(end.force_n, fd, 1e-3 * std::abs(fd) + 1e-6);
}

TEST(SlotDrive, RefusesADirectionTheHandleCannotMove) {
  const MechanismSpec spec = loadMechanism("config/mechanisms/four_bar.json");
  // The four-bar's handle starts on a circle about (4, 2): at rest it moves only along x.
  SlotOptions o = quick();
  o.direction = {0, 1};
  o.stroke_cells = 0.2;
  try {
    predictSlot(spec, o);
    FAIL() << "expected MechanismError";
  } catch (const MechanismError& e) {
    EXPECT_NE(std::string(e.what()).find("the handle cannot move along the stage axis"), std::string::npos)
        << e.what();
  }
  // Along x it can.
  o.direction = {-1, 0};
  EXPECT_NO_THROW(slotAxis(spec, o));
}

TEST(SlotDrive, RefusesBadOptions) {
  const MechanismSpec spec = loadMechanism("config/mechanisms/four_bar.json");
  SlotOptions o = quick();
  o.samples = 1;
  EXPECT_THROW(predictSlot(spec, o), MechanismError);
  o = quick();
  o.cell_size_mm = 0;
  EXPECT_THROW(predictSlot(spec, o), MechanismError);
  o = quick();
  o.direction = {1, 0};  // away from the path: the path never advances along +x
  EXPECT_THROW(slotAxis(spec, o), MechanismError);
  MechanismSpec still = spec;
  still.path = {{4, 3}};
  EXPECT_THROW(slotAxis(still, quick()), MechanismError);
}

TEST(SlotDrive, InterpolatesBetweenConvergedSamples) {
  const MechanismSpec spec = loadMechanism("config/mechanisms/four_bar.json");
  const SlotPrediction p = predictSlot(spec, quick(11));
  const SlotSample& a = p.forward[3];
  const SlotSample& b = p.forward[4];
  const SlotSample mid = interpolateSlot(p.forward, 0.5 * (a.s_mm + b.s_mm));
  EXPECT_NEAR(mid.force_n, 0.5 * (a.force_n + b.force_n), 1e-12);
  EXPECT_NEAR(mid.tracked_mm[0].y(), 0.5 * (a.tracked_mm[0].y() + b.tracked_mm[0].y()), 1e-12);
  // The back stroke is ordered the other way round; the same s gives the same answer.
  EXPECT_NEAR(interpolateSlot(p.back, mid.s_mm).force_n, mid.force_n, 1e-6);
  EXPECT_NEAR(interpolateSlot(p.forward, -1).force_n, p.forward.front().force_n, 1e-12);
}

}  // namespace
