// Motion along handle paths: closed-form cases, reduced vs direct agreement, unreachable targets, the Ipopt
// lock.
#include <cmath>
#include <filesystem>
#include <numbers>
#include <thread>

#include <gtest/gtest.h>
#include <Eigen/LU>

#include "sim/ipopt_lock.h"
#include "sim/mechanism/motion.h"
#include "sim/mechanism/reduced.h"

namespace metabench::sim::mechanism {
namespace {

constexpr double kTol = 1e-7;

MechanismSpec spec(const std::vector<std::string>& cells, std::vector<GridVertex> anchors, GridVertex handle,
                   std::vector<Eigen::Vector2d> path, std::vector<GridVertex> track, double k = 1.0) {
  MechanismSpec s = makeGrid(cells);
  s.name = "test";
  s.anchors = std::move(anchors);
  s.handle = handle;
  s.path = std::move(path);
  s.track = std::move(track);
  s.stiffness.assign(s.cells.size(), k);
  return s;
}

void expectNear(const Eigen::Vector2d& a, const Eigen::Vector2d& b, double tol, const std::string& what) {
  EXPECT_NEAR(a.x(), b.x(), tol) << what;
  EXPECT_NEAR(a.y(), b.y(), tol) << what;
}

TEST(MechanismMotion, SingleShearCellFollowsItsCircleWithExactAngleEnergy) {
  // Anchored bottom edge; the top edge is the left edge vector x = (cos phi, sin phi) turned by 90 degrees.
  const double k = 2.5;
  std::vector<double> phis;
  std::vector<Eigen::Vector2d> path;
  for (int s = 0; s <= 12; ++s) {
    const double phi = 1.2 * s / 12.0;  // up to 69 degrees of shear: far from the small-angle regime
    phis.push_back(phi);
    path.emplace_back(1 - std::sin(phi), std::cos(phi));
  }
  const MotionResult r = simulate(spec({"S"}, {{0, 0}, {1, 0}}, {1, 1}, path, {{0, 1}, {1, 1}}, k));
  EXPECT_EQ(r.dof, 2);
  EXPECT_EQ(r.dof_anchored, 1);
  ASSERT_EQ(r.frames.size(), path.size());
  for (size_t s = 0; s < path.size(); ++s) {
    const Frame& f = r.frames[s];
    const double phi = phis[s];
    SCOPED_TRACE(s);
    EXPECT_TRUE(f.reached);
    EXPECT_FALSE(f.fallback);
    EXPECT_NEAR(f.energy, k * phi * phi, 1e-9);  // k (alpha - pi/2)^2, alpha = pi/2 - phi
    expectNear(f.tracked[0], {-std::sin(phi), std::cos(phi)}, kTol, "top-left corner");
    // dE/ds along the unit tangent (-cos, -sin) is 2 k phi; no component across the circle.
    expectNear(f.force, -2 * k * phi * Eigen::Vector2d(std::cos(phi), std::sin(phi)), 1e-6, "force");
    if (s > 0) {
      EXPECT_EQ(f.mobile_directions, 1);
    }
  }
}

TEST(MechanismMotion, UnevenAndReversingPathsStayExact) {
  // Steps of changing length and a reversal: the path predictor must not carry the motion past the turn.
  const std::vector<double> phis{0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.32, 0.34, 0.36, 0.3, 0.2, 0.1, -0.1, -0.4};
  std::vector<Eigen::Vector2d> path;
  for (double phi : phis) path.emplace_back(1 - std::sin(phi), std::cos(phi));
  for (FormulationKind kind : {FormulationKind::kReduced, FormulationKind::kDirect}) {
    const MotionResult r = simulate(spec({"S"}, {{0, 0}, {1, 0}}, {1, 1}, path, {{0, 1}}), kind);
    for (size_t s = 0; s < phis.size(); ++s) {
      SCOPED_TRACE(s);
      EXPECT_TRUE(r.frames[s].reached);
      EXPECT_NEAR(r.frames[s].energy, phis[s] * phis[s], 1e-9);
      expectNear(r.frames[s].tracked[0], {-std::sin(phis[s]), std::cos(phis[s])}, kTol, "top-left");
    }
  }
}

TEST(MechanismMotion, DoorLatchPullsTheLatchInClosedForm) {
  const MechanismSpec s = loadMechanism("config/mechanisms/door_latch.json");
  const MotionResult r = simulate(s);
  EXPECT_EQ(r.dof, 2);
  EXPECT_EQ(r.dof_anchored, 1);
  for (size_t n = 0; n < r.frames.size(); ++n) {
    const Frame& f = r.frames[n];
    SCOPED_TRACE(n);
    const double theta = -0.3 * static_cast<double>(n) / 15.0;  // lever angle of the file's path
    ASSERT_TRUE(f.reached);
    // 15 shear cells each sheared by |theta|.
    EXPECT_NEAR(f.energy, 15 * theta * theta, 1e-9);
    // Tracked: [1,4] handle, [4,0] latch corner, [7,0] latch tip, [7,1], [4,4] lever top right.
    expectNear(f.tracked[2], {7 + 3 * (std::cos(theta) - 1), 3 * std::sin(theta)}, kTol, "latch tip");
    expectNear(f.tracked[1], {4 + 3 * (std::cos(theta) - 1), 3 * std::sin(theta)}, kTol, "latch corner");
    expectNear(f.tracked[4],
               Eigen::Vector2d(1, 1) +
                   3 * Eigen::Vector2d(std::cos(theta) - std::sin(theta), std::sin(theta) + std::cos(theta)),
               kTol, "lever corner");
    expectNear(f.force, 10 * theta * Eigen::Vector2d(-std::cos(theta), -std::sin(theta)), 1e-6, "force");
  }
}

struct OneDofCase {
  const char* file;
  Eigen::Vector2d centre;  // the handle turns about this point
  Eigen::Vector2d rest;    // handle rest position
  int shear_cells;         // cells that shear by the turning angle (energy n theta^2 at k = 1)
};

class OneDofExamples : public ::testing::TestWithParam<OneDofCase> {};

// Every 1-DoF example moves its handle on a circle; its exactly reachable path must be followed exactly (the
// degenerate-handle case), with the energy n theta^2 and the force along the circle 2 n theta / r.
TEST_P(OneDofExamples, FollowTheirCircleExactly) {
  const OneDofCase& c = GetParam();
  const MechanismSpec s = loadMechanism(c.file);
  const MotionResult r = simulate(s);
  EXPECT_EQ(r.dof_anchored, 1);
  const Eigen::Vector2d u0 = c.rest - c.centre;
  const double radius = u0.norm();
  for (size_t n = 0; n < r.frames.size(); ++n) {
    const Frame& f = r.frames[n];
    SCOPED_TRACE(n);
    ASSERT_TRUE(f.reached);
    EXPECT_FALSE(f.fallback);
    const Eigen::Vector2d u = f.handle - c.centre;
    EXPECT_NEAR(u.norm(), radius, 1e-9);
    const double theta = std::atan2(u0.x() * u.y() - u0.y() * u.x(), u0.dot(u));
    EXPECT_NEAR(f.energy, c.shear_cells * theta * theta, 1e-9);
    const Eigen::Vector2d tangent = Eigen::Vector2d(-u.y(), u.x()) / radius;  // direction of increasing theta
    EXPECT_NEAR(f.force.dot(tangent), 2 * c.shear_cells * theta / radius, 1e-6);
    EXPECT_NEAR(f.force.dot(u / radius), 0.0, 1e-9);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Examples, OneDofExamples,
    ::testing::Values(OneDofCase{"config/mechanisms/single_shear_cell.json", {1, 0}, {1, 1}, 1},
                      OneDofCase{"config/mechanisms/four_bar.json", {4, 2}, {4, 3}, 4},
                      OneDofCase{"config/mechanisms/pliers.json", {4, 0}, {5, 0}, 2},
                      OneDofCase{"config/mechanisms/checkerboard_3x3.json", {2, 2}, {3, 3}, 4},
                      OneDofCase{"config/mechanisms/door_latch.json", {1, 1}, {1, 4}, 15}));

TEST(MechanismMotion, Figure48TwoDofHandleDeterminesTheShape) {
  // Free: column 1 (angle a) and row 0 (angle b). Handle (2,2) = (1 + cos a - sin b, 1 + sin a + cos b).
  std::vector<Eigen::Vector2d> path;
  std::vector<std::pair<double, double>> ab;
  for (int s = 0; s <= 8; ++s) {
    const double t = s / 8.0, a = 0.35 * t, b = -0.3 * t;
    ab.emplace_back(a, b);
    path.emplace_back(1 + std::cos(a) - std::sin(b), 1 + std::sin(a) + std::cos(b));
  }
  const double k = 0.7;
  const MotionResult r =
      simulate(spec({"RS", "SS"}, {{0, 0}, {1, 0}}, {2, 2}, path, {{1, 1}, {2, 1}, {0, 2}}, k));
  EXPECT_EQ(r.dof, 3);
  EXPECT_EQ(r.dof_anchored, 2);
  for (size_t s = 0; s < path.size(); ++s) {
    const auto [a, b] = ab[s];
    const Frame& f = r.frames[s];
    SCOPED_TRACE(s);
    ASSERT_TRUE(f.reached);
    EXPECT_EQ(f.mobile_directions, 2);
    // Cells (0,0): b; (1,0): b - a; (1,1): -a; rigid (0,1): 0.
    EXPECT_NEAR(f.energy, k * (b * b + (b - a) * (b - a) + a * a), 1e-9);
    expectNear(f.tracked[0], {1 - std::sin(b), std::cos(b)}, kTol, "(1,1)");
    expectNear(f.tracked[1], {1 + std::cos(a) - std::sin(b), std::sin(a) + std::cos(b)}, kTol, "(2,1)");
    // Row 1 belongs to the anchored component (the rigid cell ties it to column 0).
    expectNear(f.tracked[2], {-std::sin(b), 1 + std::cos(b)}, kTol, "(0,2)");
    // Force: J^T F = grad D with J = dp/d(a, b).
    Eigen::Matrix2d J;
    J << -std::sin(a), -std::cos(b), std::cos(a), -std::sin(b);
    const Eigen::Vector2d grad = k * Eigen::Vector2d(4 * a - 2 * b, 4 * b - 2 * a);
    expectNear(f.force, J.transpose().partialPivLu().solve(grad), 1e-6, "force");
  }
}

TEST(MechanismMotion, ThreeDofChainSharesTheShearEvenly) {
  // One row "SSS": free columns 1, 2 (angles a1, a2) and row 0 (b); the handle fixes two of three. By
  // symmetry the energy minimum has a1 = a2 = a: handle (3,1) = (1 + 2 cos a - sin b, 2 sin a + cos b).
  std::vector<Eigen::Vector2d> path;
  std::vector<std::pair<double, double>> ab;
  for (int s = 0; s <= 8; ++s) {
    const double t = s / 8.0, a = 0.25 * t, b = -0.15 * t;
    ab.emplace_back(a, b);
    path.emplace_back(1 + 2 * std::cos(a) - std::sin(b), 2 * std::sin(a) + std::cos(b));
  }
  const MotionResult r = simulate(spec({"SSS"}, {{0, 0}, {1, 0}}, {3, 1}, path, {{2, 0}, {3, 0}, {0, 1}}));
  EXPECT_EQ(r.dof_anchored, 3);
  for (size_t s = 0; s < path.size(); ++s) {
    const auto [a, b] = ab[s];
    const Frame& f = r.frames[s];
    SCOPED_TRACE(s);
    ASSERT_TRUE(f.reached);
    EXPECT_NEAR(f.energy, b * b + 2 * (b - a) * (b - a), 1e-8);
    expectNear(f.tracked[0], {1 + std::cos(a), std::sin(a)}, 1e-6, "(2,0)");
    expectNear(f.tracked[1], {1 + 2 * std::cos(a), 2 * std::sin(a)}, 1e-6, "(3,0)");
    expectNear(f.tracked[2], {-std::sin(b), std::cos(b)}, 1e-6, "(0,1)");
  }
}

TEST(MechanismMotion, UnreachableTargetFallsBackToClosestPoint) {
  // The single cell's handle can only be on the unit circle about (1, 0).
  const Eigen::Vector2d far(1.5, 1.5);
  const MotionResult r = simulate(
      spec({"S"}, {{0, 0}, {1, 0}}, {1, 1}, {{1, 1}, far, {1 - std::sin(0.1), std::cos(0.1)}}, {{1, 1}}));
  const Frame& f = r.frames[1];
  EXPECT_FALSE(f.reached);
  EXPECT_TRUE(f.fallback);
  const Eigen::Vector2d closest = Eigen::Vector2d(1, 0) + (far - Eigen::Vector2d(1, 0)).normalized();
  expectNear(f.handle, closest, 1e-6, "closest point");
  const double phi = std::asin(-(closest.x() - 1));
  EXPECT_NEAR(f.energy, phi * phi, 1e-6);
  EXPECT_NEAR(f.force.norm(), 2 * std::abs(phi), 1e-5);  // held along the tangent there
  // The next, reachable sample is reached again.
  EXPECT_TRUE(r.frames[2].reached);
  EXPECT_FALSE(r.frames[2].fallback);
  EXPECT_NEAR(r.frames[2].energy, 0.01, 1e-9);
}

TEST(MechanismMotion, UnreachableTargetOfManyDofMechanism) {
  // Fig. 4.8: the handle stays within 2 of (1, 1). Far target straight up-left.
  const Eigen::Vector2d far(-3, 6);
  const MotionResult r = simulate(spec({"RS", "SS"}, {{0, 0}, {1, 0}}, {2, 2}, {{2, 2}, {1.9, 2.1}, far},
                                       {{1, 1}, {2, 1}, {2, 2}, {1, 0}, {0, 1}}));
  const Frame& f = r.frames[2];
  EXPECT_TRUE(r.frames[1].reached);
  EXPECT_FALSE(f.reached);
  EXPECT_TRUE(f.fallback);
  const double reach = (f.handle - Eigen::Vector2d(1, 1)).norm();
  EXPECT_LE(reach, 2 + 1e-7);
  // Closest possible: search the shape space (a, b) on a fine grid, keeping every cell's area >= 0
  // (cos b, cos(b - a), cos a for cells (0,0), (1,0), (1,1)). The solver must do at least as well.
  double best = 1e9;
  for (int i = 0; i <= 400; ++i)
    for (int j = 0; j <= 400; ++j) {
      const double a = -std::numbers::pi / 2 + std::numbers::pi * i / 400,
                   b = -std::numbers::pi / 2 + std::numbers::pi * j / 400;
      if (std::cos(a) < 0 || std::cos(b) < 0 || std::cos(b - a) < 0) continue;
      const Eigen::Vector2d p(1 + std::cos(a) - std::sin(b), 1 + std::sin(a) + std::cos(b));
      best = std::min(best, (p - far).norm());
    }
  EXPECT_LE((f.handle - far).norm(), best + 1e-9);
  EXPECT_GE((f.handle - far).norm(), best - 1e-2);
  // No cell inverted: cross products of the sheared cells' edges stay >= 0.
  const Eigen::Vector2d p11 = f.tracked[0], p21 = f.tracked[1], p22 = f.tracked[2], p10 = f.tracked[3];
  auto cross = [](Eigen::Vector2d u, Eigen::Vector2d v) { return u.x() * v.y() - u.y() * v.x(); };
  const Eigen::Vector2d p01 = f.tracked[4];
  EXPECT_GE(cross(p21 - p11, p22 - p21), -1e-7);        // cell (1,1): bottom x left
  EXPECT_GE(cross(p21 - p11, p11 - p10), -1e-7);        // cell (1,0)
  EXPECT_GE(cross(Eigen::Vector2d(1, 0), p01), -1e-7);  // cell (0,0)
  EXPECT_NEAR((p22 - p21).norm(), 1.0, 1e-7);           // edges keep unit length
}

TEST(MechanismMotion, ImmobileHandle) {
  // All rigid and anchored: nothing moves; only the rest position is reached.
  const MotionResult r = simulate(spec({"RR"}, {{0, 0}, {1, 0}}, {2, 1}, {{2, 1}, {2.2, 1}}, {{2, 1}}));
  EXPECT_EQ(r.dof_anchored, 0);
  EXPECT_TRUE(r.frames[0].reached);
  EXPECT_FALSE(r.frames[1].reached);
  expectNear(r.frames[1].handle, {2, 1}, 1e-12, "stays");
}

// --- reduced vs direct
// ----------------------------------------------------------------------------------------

void expectSameMotion(const MechanismSpec& s) {
  const MotionResult a = simulate(s, FormulationKind::kReduced);
  const MotionResult b = simulate(s, FormulationKind::kDirect);
  ASSERT_EQ(a.frames.size(), b.frames.size());
  for (size_t n = 0; n < a.frames.size(); ++n) {
    SCOPED_TRACE(s.name + " frame " + std::to_string(n));
    const Frame &fa = a.frames[n], &fb = b.frames[n];
    EXPECT_EQ(fa.reached, fb.reached);
    expectNear(fa.handle, fb.handle, 1e-6, "handle");
    EXPECT_NEAR(fa.energy, fb.energy, 1e-6);
    if (fa.reached) expectNear(fa.force, fb.force, 1e-5, "force");
    for (size_t v = 0; v < fa.tracked.size(); ++v) expectNear(fa.tracked[v], fb.tracked[v], 1e-6, "vertex");
  }
}

TEST(MechanismMotion, ReducedAndDirectAgreeOnEveryExample) {
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator("config/mechanisms")) {
    if (entry.path().extension() != ".json") continue;
    expectSameMotion(loadMechanism(entry.path()));
    ++count;
  }
  EXPECT_GE(count, 7);
}

TEST(MechanismMotion, ReducedAndDirectAgreeAroundAHole) {
  // A ring of shear cells: the loop around the void is a real closure constraint of the reduced model.
  std::vector<Eigen::Vector2d> path;
  for (int s = 0; s <= 10; ++s) path.emplace_back(3 - 0.04 * s, 3 + 0.02 * s);
  MechanismSpec ring = spec({"SSS", "S.S", "SSS"}, {{0, 0}, {1, 0}}, {3, 3}, path, {});
  ring.track = ring.vertices();
  ring.name = "ring";
  const MotionResult r = simulate(ring);
  for (const Frame& f : r.frames) EXPECT_TRUE(f.reached);
  EXPECT_GT(r.frames.back().energy, 0.0);
  expectSameMotion(ring);
}

TEST(MechanismMotion, NonUniformStiffnessShiftsTheShear) {
  // Chain "SSS" with a stiff middle column: the handle fixes two of three angles, the stiffer cell shears
  // less.
  std::vector<Eigen::Vector2d> path;
  for (int s = 0; s <= 6; ++s) path.emplace_back(3 - 0.05 * s, 1 + 0.08 * s);
  MechanismSpec s = spec({"SSS"}, {{0, 0}, {1, 0}}, {3, 1}, path, {{1, 1}, {2, 0}, {3, 0}});
  s.stiffness[1] = 10.0;  // cell (1, 0)
  s.name = "stiff middle";
  const MotionResult r = simulate(s);
  for (const Frame& f : r.frames) ASSERT_TRUE(f.reached);
  expectSameMotion(s);
  const Frame& last = r.frames.back();
  // Column 1 direction from (1,0) to (2,0) vs column 2 from (2,0) to (3,0); row 0 from (1,0) to (1,1).
  const Eigen::Vector2d c1 = last.tracked[1] - Eigen::Vector2d(1, 0), c2 = last.tracked[2] - last.tracked[1];
  const Eigen::Vector2d r0 = last.tracked[0] - Eigen::Vector2d(1, 0);
  const double b = std::atan2(-r0.x(), r0.y()), a1 = std::atan2(c1.y(), c1.x()),
               a2 = std::atan2(c2.y(), c2.x());
  EXPECT_LT(std::abs(b - a1), std::abs(b - a2));  // the stiff cell (1,0) is sheared less
}

TEST(MechanismMotion, IpoptLockIsProcessWideAndRecursive) {
  const MechanismSpec s = loadMechanism("config/mechanisms/single_shear_cell.json");
  IpoptGuard guard;  // e.g. a calibration holding the lock around its own solves
  bool otherThreadGotIt = true;
  std::thread probe([&] {
    otherThreadGotIt = ipoptMutex().try_lock();
    if (otherThreadGotIt) ipoptMutex().unlock();
  });
  probe.join();
  EXPECT_FALSE(otherThreadGotIt);
  // The same thread may still simulate (recursive lock), without deadlock.
  EXPECT_TRUE(simulate(s).frames.back().reached);
}

TEST(MechanismMotion, ConcurrentSimulationsAreSerialisedAndIdentical) {
  const MechanismSpec s = loadMechanism("config/mechanisms/fig4_8_2x2.json");
  const MotionResult reference = simulate(s);
  MotionResult a, b;
  std::thread ta([&] { a = simulate(s); });
  std::thread tb([&] { b = simulate(s); });
  ta.join();
  tb.join();
  for (size_t n = 0; n < reference.frames.size(); ++n) {
    EXPECT_EQ(a.frames[n].energy, reference.frames[n].energy);
    EXPECT_EQ(b.frames[n].energy, reference.frames[n].energy);
  }
}

// Solver failure is not unreachability: with Ipopt stopped after one iteration, the fallback's stage 2
// settles wherever the failed stage 1 stopped; such frames must say converged = false.
TEST(MechanismMotion, FailedSolvesAreNotReportedAsClosestReachablePoints) {
  const MechanismSpec spec = loadMechanism("config/mechanisms/four_bar.json");
  MotionOptions options;
  options.nlp.max_iterations = 1;
  const MotionResult r = simulate(spec, FormulationKind::kReduced, options);
  EXPECT_EQ(r.solver_failures, 10);
  for (std::size_t k = 1; k < r.frames.size(); ++k) {
    SCOPED_TRACE(k);
    EXPECT_FALSE(r.frames[k].reached);
    EXPECT_FALSE(r.frames[k].converged);
  }
  const MotionResult ok = simulate(spec);
  EXPECT_EQ(ok.solver_failures, 0);
}

TEST(MechanismMotion, SimulateRefusesMechanismsBeyondTheSizeBound) {
  MechanismSpec spec = makeGrid(std::vector<std::string>(30, std::string(30, 'S')));
  spec.anchors = {{0, 0}, {1, 0}};
  spec.handle = {1, 1};
  spec.path = {Eigen::Vector2d(1, 1)};
  spec.track = {{1, 1}};
  EXPECT_THROW(simulate(spec), MechanismError);
  MechanismSpec small = makeGrid(std::vector<std::string>(21, std::string(21, 'R')));
  small.anchors = {{0, 0}};
  small.handle = {1, 1};
  small.path = {Eigen::Vector2d(1, 1)};
  EXPECT_NO_THROW(simulate(small));                                         // 441 cells, reduced
  EXPECT_THROW(simulate(small, FormulationKind::kDirect), MechanismError);  // direct bound 400
}

}  // namespace
}  // namespace metabench::sim::mechanism
