// Constraint graph: DoF of the thesis's examples, locked shear cells, voids, and the row/column shortcut.
#include <random>

#include <gtest/gtest.h>

#include "sim/mechanism/constraint_graph.h"
#include "sim/mechanism/reduced.h"

namespace metabench::sim::mechanism {
namespace {

std::vector<std::string> uniform(int cols, int rows, char c) {
  return std::vector<std::string>(static_cast<size_t>(rows), std::string(static_cast<size_t>(cols), c));
}

TEST(ConstraintGraph, AllShearGridHasColsPlusRowsComponents) {
  for (int cols = 1; cols <= 6; ++cols)
    for (int rows = 1; rows <= 6; ++rows) {
      const MechanismSpec s = makeGrid(uniform(cols, rows, 'S'));
      EXPECT_EQ(ConstraintGraph(s).componentCount(), cols + rows) << cols << " x " << rows;
    }
}

TEST(ConstraintGraph, AllRigidGridIsOneComponent) {
  EXPECT_EQ(ConstraintGraph(makeGrid(uniform(5, 3, 'R'))).componentCount(), 1);
}

TEST(ConstraintGraph, Figure48HasThreeComponents) {
  const MechanismSpec s = makeGrid({"RS", "SS"});
  const ConstraintGraph g(s);
  EXPECT_EQ(g.componentCount(), 3);
  // The rigid top-left cell ties the left column to the top row.
  EXPECT_EQ(g.bottomComponent(0, 0), g.leftComponent(1, 1));
  EXPECT_TRUE(g.canShear(0, 0));
  EXPECT_TRUE(g.canShear(1, 0));
  EXPECT_TRUE(g.canShear(1, 1));
  EXPECT_FALSE(g.canShear(0, 1));  // rigid
}

TEST(ConstraintGraph, ShearCellsLockedByRigidCycle) {
  // Rigid (0,0), (1,0), (0,1): column 1 and row 1 join the same component, so shear cell (1,1) cannot shear
  // (thesis Fig. 4.10 situation).
  const MechanismSpec s = makeGrid({"RS", "RR"});
  const ConstraintGraph g(s);
  EXPECT_EQ(g.componentCount(), 1);
  ASSERT_EQ(g.lockedShearCells().size(), 1u);
  EXPECT_EQ(g.lockedShearCells()[0], (GridVertex{1, 1}));
}

TEST(ConstraintGraph, VoidSplitsRowAndColumnClasses) {
  // A ring of shear cells around a hole: the middle row and column are each cut in two.
  const MechanismSpec s = makeGrid({"SSS", "S.S", "SSS"});
  const ConstraintGraph g(s);
  EXPECT_EQ(g.componentCount(), 8);
  EXPECT_NE(g.verticalComponent(0, 1), g.verticalComponent(3, 1));
  EXPECT_EQ(g.verticalComponent(0, 1), g.verticalComponent(1, 1));
  EXPECT_EQ(g.horizontalComponent(1, 1), g.horizontalComponent(1, 0));
  EXPECT_NE(g.horizontalComponent(1, 1), g.horizontalComponent(1, 2));
}

TEST(ConstraintGraph, EdgeGraphMatchesRowColumnShortcutOnFullGrids) {
  std::mt19937_64 rng(42);
  for (int trial = 0; trial < 300; ++trial) {
    const int cols = 1 + static_cast<int>(rng() % 6), rows = 1 + static_cast<int>(rng() % 6);
    const unsigned long long mask = rng() & ((1ULL << (cols * rows)) - 1);
    std::vector<std::string> text(static_cast<size_t>(rows), std::string(static_cast<size_t>(cols), 'S'));
    for (int j = 0; j < rows; ++j)
      for (int i = 0; i < cols; ++i)
        if (mask >> (j * cols + i) & 1) text[static_cast<size_t>(rows - 1 - j)][static_cast<size_t>(i)] = 'R';
    int label[32];
    const int shortcut = rowColumnComponents(cols, rows, mask, label);
    const ConstraintGraph g(makeGrid(text));
    ASSERT_EQ(g.componentCount(), shortcut) << trial;
    // Same partition: a cell's two directions share a component exactly when its column and row do.
    for (int j = 0; j < rows; ++j)
      for (int i = 0; i < cols; ++i)
        EXPECT_EQ(g.bottomComponent(i, j) == g.leftComponent(i, j), label[i] == label[cols + j]);
  }
}

TEST(ReducedModel, AnchoredEdgeFixesItsComponent) {
  MechanismSpec s = makeGrid({"RS", "SS"});
  s.anchors = {{0, 0}, {1, 0}};
  const ReducedModel m(s);
  EXPECT_EQ(m.components(), 3);
  EXPECT_EQ(m.freeComponents(), 2);
  EXPECT_EQ(m.dimension(), 4);  // two free 2D vectors
  s.anchors = {{0, 0}};         // a single anchored vertex fixes no direction
  EXPECT_EQ(ReducedModel(s).freeComponents(), 3);
}

TEST(ReducedModel, VertexPositionsAreLinearAndPathIndependent) {
  MechanismSpec s = makeGrid({"RS", "SS"});
  s.anchors = {{0, 0}, {1, 0}};
  const ReducedModel m(s);
  // x = (x_c0 fixed, ...) set the free components to arbitrary unit vectors and compare with a hand walk.
  Eigen::VectorXd x = m.restState();
  const ConstraintGraph& g = m.graph();
  const int c1 = g.bottomComponent(1, 0), r0 = g.leftComponent(0, 0);
  const double a = 0.3, b = -0.2;
  x.segment<2>(2 * c1) << std::cos(a), std::sin(a);
  x.segment<2>(2 * r0) << std::cos(b), std::sin(b);
  const Eigen::Vector2d p22 = m.position({2, 2}, x);
  EXPECT_NEAR(p22.x(), 1 + std::cos(a) - std::sin(b), 1e-14);
  EXPECT_NEAR(p22.y(), 1 + std::sin(a) + std::cos(b), 1e-14);
  const Eigen::Vector2d p21 = m.position({2, 1}, x);
  EXPECT_NEAR(p21.x(), 1 + std::cos(a) - std::sin(b), 1e-14);
  EXPECT_NEAR(p21.y(), std::sin(a) + std::cos(b), 1e-14);
}

TEST(ReducedModel, HoleClosureTiesComponents) {
  // Ring: 8 components; the loop around the hole forces x(bottom of hole) + R x(right) = x(top) + R x(left).
  MechanismSpec s = makeGrid({"SSS", "S.S", "SSS"});
  s.anchors = {{0, 0}, {1, 0}};
  const ReducedModel m(s);
  EXPECT_EQ(m.components(), 8);
  EXPECT_EQ(m.dimension(), 16 - 2 - 2);  // 2 from the anchored edge, 2 from the closure
}

TEST(ReducedModel, UnanchoredPartIsAnError) {
  MechanismSpec s = makeGrid({"S.S"});
  s.anchors = {{0, 0}};
  try {
    ReducedModel m(s);
    FAIL();
  } catch (const MechanismError& e) {
    EXPECT_NE(std::string(e.what()).find("not connected to any anchor"), std::string::npos);
  }
}

}  // namespace
}  // namespace metabench::sim::mechanism
