// The constraint graph of a cell grid (thesis 4.3): cell edges linked by parallelism and rigidity; its
// connected components are the mechanism's degrees of freedom.
#pragma once

#include <vector>

#include "sim/mechanism/mechanism.h"

namespace metabench::sim::mechanism {

// Built from the edges themselves (not the row/column shortcut), so voids and irregular outlines are handled.
// Every edge of an axis-aligned grid is, in its component, either the component vector x_c (horizontal edges,
// pointing +x at rest) or x_c rotated by +90 degrees (vertical edges, pointing +y at rest); a component's
// rest vector is therefore (1, 0). Immutable after construction; safe to share between threads.
class ConstraintGraph {
 public:
  explicit ConstraintGraph(const MechanismSpec& spec);

  int componentCount() const { return components_; }
  // Component of the horizontal edge (i, j)-(i+1, j), or -1 if no non-void cell touches it.
  int horizontalComponent(int i, int j) const;
  // Component of the vertical edge (i, j)-(i, j+1), or -1.
  int verticalComponent(int i, int j) const;
  // Components of a non-void cell's bottom and left edges (its two independent edge directions).
  int bottomComponent(int i, int j) const { return horizontalComponent(i, j); }
  int leftComponent(int i, int j) const { return verticalComponent(i, j); }
  // True if the cell is non-void and its two edge directions are independent (it can shear). A shear cell
  // whose edges fall into one component cannot shear (thesis 4.4).
  bool canShear(int i, int j) const;
  // Shear-typed cells that cannot shear, as (i, j) cell coordinates.
  std::vector<GridVertex> lockedShearCells() const;

 private:
  int hIndex(int i, int j) const { return j * cols_ + i; }
  int vIndex(int i, int j) const { return hCount_ + j * (cols_ + 1) + i; }

  const MechanismSpec* spec_;
  int cols_, rows_, hCount_;
  std::vector<int> edgeComponent_;  // -1 for absent edges
  int components_ = 0;
};

// The fast row/column view for full grids without voids (seed 4.3.3): nodes 0..cols-1 are the columns,
// cols..cols+rows-1 the rows; cell (i, j) is rigid if bit (j * cols + i) of `rigid_mask` is set. Fills
// `label` (size cols + rows) with canonical component labels (first occurrence order) and returns the
// component count. Precondition: cols * rows <= 64, cols + rows <= 32.
int rowColumnComponents(int cols, int rows, unsigned long long rigid_mask, int* label);

}  // namespace metabench::sim::mechanism
