// Brute-force and closed-form counts of distinct mechanisms.
#include "sim/mechanism/enumeration.h"

#include <limits>
#include <stdexcept>
#include <string>
#include <unordered_set>
#include <vector>

#include "sim/mechanism/constraint_graph.h"

namespace metabench::sim::mechanism {

MechanismCount enumerateBruteForce(int cols, int rows) {
  if (cols < 1 || rows < 1 || cols * rows > 30 || cols + rows > 16)
    throw std::invalid_argument(
        "brute-force enumeration needs 1 <= cols, rows, cols*rows <= 30, cols+rows <= 16 (got " +
        std::to_string(cols) + " x " + std::to_string(rows) + ")");
  const int cells = cols * rows;
  const int nodes = cols + rows;
  const unsigned long long count = 1ULL << cells;
  std::unordered_set<std::uint64_t> seen;
  seen.reserve(1 << 16);
  std::map<int, std::uint64_t> by_dof;
  int label[32];
  for (unsigned long long mask = 0; mask < count; ++mask) {
    const int k = rowColumnComponents(cols, rows, mask, label);
    std::uint64_t key = 0;  // canonical labels, 4 bits per node (labels < 16 since nodes <= 16)
    for (int n = 0; n < nodes; ++n) key |= static_cast<std::uint64_t>(label[n]) << (4 * n);
    if (seen.insert(key).second) ++by_dof[k];
  }
  MechanismCount out{cols, rows, seen.size(), by_dof};
  return out;
}

MechanismCount countByFormula(int cols, int rows) {
  if (cols < 1 || rows < 1 || cols > 20 || rows > 20)
    throw std::invalid_argument("formula count needs 1 <= cols, rows <= 20 (got " + std::to_string(cols) +
                                " x " + std::to_string(rows) + ")");
  using U = unsigned __int128;
  const int top = std::max(cols, rows);
  std::vector<std::vector<U>> binom(top + 1, std::vector<U>(top + 1, 0)), stirling = binom;
  for (int a = 0; a <= top; ++a) {
    binom[a][0] = 1;
    for (int b = 1; b <= a; ++b) binom[a][b] = binom[a - 1][b - 1] + (b <= a - 1 ? binom[a - 1][b] : 0);
  }
  stirling[0][0] = 1;
  for (int a = 1; a <= top; ++a)
    for (int b = 1; b <= a; ++b) stirling[a][b] = U(b) * stirling[a - 1][b] + stirling[a - 1][b - 1];
  const U limit = std::numeric_limits<std::uint64_t>::max();
  auto checked = [&](U v) {
    if (v > limit) throw std::overflow_error("mechanism count exceeds 2^64 on this grid");
    return v;
  };
  MechanismCount out{cols, rows, 0, {}};
  U total = 0;
  std::map<int, U> by;
  for (int x = 0; x <= cols; ++x)
    for (int y = 0; y <= rows; ++y)
      for (int z = 0; z <= std::min(cols - x, rows - y); ++z) {
        U term = checked(binom[cols][x] * binom[rows][y]);
        term = checked(term * stirling[cols - x][z]);
        term = checked(term * stirling[rows - y][z]);
        for (int f = 2; f <= z; ++f) term = checked(term * U(f));
        if (term == 0) continue;
        by[x + y + z] = checked(by[x + y + z] + term);
        total = checked(total + term);
      }
  out.unique = static_cast<std::uint64_t>(total);
  for (auto& [k, v] : by) out.by_dof[k] = static_cast<std::uint64_t>(v);
  return out;
}

}  // namespace metabench::sim::mechanism
