// Counting the distinct mechanisms (constraint-graph partitions) on an n x m grid of rigid/shear cells.
#pragma once

#include <cstdint>
#include <map>

namespace metabench::sim::mechanism {

struct MechanismCount {
  int cols = 0;
  int rows = 0;
  std::uint64_t unique = 0;             // distinct partitions of the rows and columns into components
  std::map<int, std::uint64_t> by_dof;  // number of unique mechanisms per degree of freedom (components)
};

// Enumerates all 2^(cols*rows) R/S typings and counts distinct component partitions.
// Precondition: cols, rows >= 1, cols * rows <= 30 and cols + rows <= 16; throws std::invalid_argument
// otherwise. Time grows as 2^(cols*rows): 4 x 4 takes milliseconds, 5 x 5 seconds.
MechanismCount enumerateBruteForce(int cols, int rows);

// The closed form of seed section 4.10: sum over x empty columns, y empty rows and z mixed components of
// C(n,x) C(m,y) S(n-x,z) S(m-y,z) z! (S = Stirling numbers of the second kind), grouped by k = x + y + z.
// Throws std::invalid_argument for cols or rows outside [1, 20] and std::overflow_error past 2^64.
MechanismCount countByFormula(int cols, int rows);

}  // namespace metabench::sim::mechanism
