// Distinct mechanisms: brute force over all typings against the closed form of seed section 4.10.
#include <gtest/gtest.h>

#include "sim/mechanism/enumeration.h"

namespace metabench::sim::mechanism {
namespace {

TEST(Enumeration, FormulaMatchesBruteForceWhereverBothRun) {
  for (int cols = 1; cols <= 8; ++cols)
    for (int rows = 1; rows <= 8; ++rows) {
      if (cols * rows > 16) continue;
      SCOPED_TRACE(std::to_string(cols) + " x " + std::to_string(rows));
      const MechanismCount brute = enumerateBruteForce(cols, rows);
      const MechanismCount formula = countByFormula(cols, rows);
      EXPECT_EQ(brute.unique, formula.unique);
      EXPECT_EQ(brute.by_dof, formula.by_dof);
    }
}

TEST(Enumeration, SmallCasesByHand) {
  // 1 x 1: the cell is shear (2 components) or rigid (1).
  const MechanismCount one = countByFormula(1, 1);
  EXPECT_EQ(one.unique, 2u);
  EXPECT_EQ(one.by_dof.at(1), 1u);
  EXPECT_EQ(one.by_dof.at(2), 1u);
  // 1 x 2: column c, rows r0, r1. Partitions where every mixed block holds the column:
  // {c}{r0}{r1}, {c r0}{r1}, {c r1}{r0}, {c r0 r1} -> 4 (both rows without the column cannot merge).
  const MechanismCount line = enumerateBruteForce(1, 2);
  EXPECT_EQ(line.unique, 4u);
  EXPECT_EQ(line.by_dof.at(3), 1u);
  EXPECT_EQ(line.by_dof.at(2), 2u);
  EXPECT_EQ(line.by_dof.at(1), 1u);
}

TEST(Enumeration, ByDofSumsToUniqueAndSpansOneToColsPlusRows) {
  for (int n = 1; n <= 9; ++n) {
    const MechanismCount c = countByFormula(n, n);
    std::uint64_t sum = 0;
    for (const auto& [k, v] : c.by_dof) sum += v;
    EXPECT_EQ(sum, c.unique);
    EXPECT_EQ(c.by_dof.begin()->first, 1);
    EXPECT_EQ(c.by_dof.rbegin()->first, 2 * n);
    EXPECT_EQ(c.by_dof.rbegin()->second, 1u);  // only the all-shear grid has n + m components
  }
  // Unique mechanisms are far fewer than typings on a 9 x 9 grid but still many.
  EXPECT_GT(countByFormula(9, 9).unique, 1000000000ull);
}

TEST(Enumeration, RejectsOutOfRangeGrids) {
  EXPECT_THROW(enumerateBruteForce(6, 6), std::invalid_argument);
  EXPECT_THROW(countByFormula(0, 3), std::invalid_argument);
  EXPECT_THROW(countByFormula(21, 3), std::invalid_argument);
}

}  // namespace
}  // namespace metabench::sim::mechanism
