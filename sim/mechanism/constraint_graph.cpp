// Constraint graph: union-find over cell edges.
#include "sim/mechanism/constraint_graph.h"

#include <numeric>

namespace metabench::sim::mechanism {

namespace {

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(static_cast<size_t>(n)) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int a) {
    while (parent[static_cast<size_t>(a)] != a) {
      parent[static_cast<size_t>(a)] = parent[static_cast<size_t>(parent[static_cast<size_t>(a)])];
      a = parent[static_cast<size_t>(a)];
    }
    return a;
  }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[static_cast<size_t>(std::max(a, b))] = std::min(a, b);
  }
};

}  // namespace

ConstraintGraph::ConstraintGraph(const MechanismSpec& spec)
    : spec_(&spec), cols_(spec.cols), rows_(spec.rows), hCount_(spec.cols * (spec.rows + 1)) {
  const int total = hCount_ + (cols_ + 1) * rows_;
  UnionFind uf(total);
  std::vector<bool> present(static_cast<size_t>(total), false);
  for (int j = 0; j < rows_; ++j) {
    for (int i = 0; i < cols_; ++i) {
      const CellType t = spec.cell(i, j);
      if (t == CellType::kVoid) continue;
      const int bottom = hIndex(i, j), top = hIndex(i, j + 1), left = vIndex(i, j), right = vIndex(i + 1, j);
      for (int e : {bottom, top, left, right}) present[static_cast<size_t>(e)] = true;
      uf.unite(bottom, top);  // opposite edges stay parallel (and equal: unit length)
      uf.unite(left, right);
      if (t == CellType::kRigid) uf.unite(bottom, left);  // left = bottom rotated by +90 degrees
    }
  }
  edgeComponent_.assign(static_cast<size_t>(total), -1);
  std::vector<int> rootLabel(static_cast<size_t>(total), -1);
  for (int e = 0; e < total; ++e) {
    if (!present[static_cast<size_t>(e)]) continue;
    const int r = uf.find(e);
    if (rootLabel[static_cast<size_t>(r)] < 0) rootLabel[static_cast<size_t>(r)] = components_++;
    edgeComponent_[static_cast<size_t>(e)] = rootLabel[static_cast<size_t>(r)];
  }
}

int ConstraintGraph::horizontalComponent(int i, int j) const {
  if (i < 0 || i >= cols_ || j < 0 || j > rows_) return -1;
  return edgeComponent_[static_cast<size_t>(hIndex(i, j))];
}

int ConstraintGraph::verticalComponent(int i, int j) const {
  if (i < 0 || i > cols_ || j < 0 || j >= rows_) return -1;
  return edgeComponent_[static_cast<size_t>(vIndex(i, j))];
}

bool ConstraintGraph::canShear(int i, int j) const {
  if (!spec_->solid(i, j)) return false;
  return bottomComponent(i, j) != leftComponent(i, j);
}

std::vector<GridVertex> ConstraintGraph::lockedShearCells() const {
  std::vector<GridVertex> out;
  for (int j = 0; j < rows_; ++j)
    for (int i = 0; i < cols_; ++i)
      if (spec_->cell(i, j) == CellType::kShear && !canShear(i, j)) out.push_back({i, j});
  return out;
}

int rowColumnComponents(int cols, int rows, unsigned long long rigid_mask, int* label) {
  int parent[32];
  const int n = cols + rows;
  for (int k = 0; k < n; ++k) parent[k] = k;
  auto find = [&](int a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  while (rigid_mask) {
    const int bit = __builtin_ctzll(rigid_mask);
    rigid_mask &= rigid_mask - 1;
    const int a = find(bit % cols), b = find(cols + bit / cols);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
  int rootLabel[32];
  for (int k = 0; k < n; ++k) rootLabel[k] = -1;
  int count = 0;
  for (int k = 0; k < n; ++k) {
    const int r = find(k);
    if (rootLabel[r] < 0) rootLabel[r] = count++;
    label[k] = rootLabel[r];
  }
  return count;
}

}  // namespace metabench::sim::mechanism
