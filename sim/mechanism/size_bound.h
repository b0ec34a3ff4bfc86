// The size bound of the mechanism solver: what `simulate` and the file loader accept (README "Size bound").
// The reduced NLP has dense derivatives, so its cost grows with (constraints x unknowns); the bound is
// checked on an upper estimate of that product computed from the constraint graph, before anything large is
// allocated.
#pragma once

#include <cstdint>

#include "sim/mechanism/mechanism.h"

namespace metabench::sim::mechanism {

inline constexpr int kMaxGridCells = 10000;            // cols x rows, void cells included (e.g. 100 x 100)
inline constexpr int kMaxPathFrames = 10000;           // path samples of one file
inline constexpr std::int64_t kMaxNlpEntries = 50000;  // estimated (constraints x unknowns), reduced form
inline constexpr int kMaxDirectCells = 400;        // non-void cells for the direct formulation (e.g. 20 x 20)
inline constexpr double kMaxStiffness = 1e6;       // per-cell hinge stiffness
inline constexpr double kMaxPathCoordinate = 1e6;  // |x|, |y| of a path sample, cell lengths

struct ProblemSize {
  int cells = 0;        // cols x rows
  int solid_cells = 0;  // non-void cells
  int components = 0;   // constraint-graph components (DoF before anchoring)
  int shear_cells = 0;  // cells that can shear (each adds at most one positive-area constraint)
  int frames = 0;       // path samples
  // Upper estimate of the reduced NLP's dense Jacobian: (unit-length rows + area rows + 2 handle rows) x
  // (2 unknowns per component); the area rows are at most one per pair of components.
  std::int64_t nlp_entries = 0;
};

// Sizes of a spec that satisfies MechanismSpec's invariants; O(cells), allocates O(cells).
ProblemSize problemSize(const MechanismSpec& spec);

// Throws MechanismError (prefixed with `source`) naming the first quantity over its bound, the bound and how
// to get under it. `direct`: the bound of the direct formulation applies too.
void requireWithinSizeBound(const MechanismSpec& spec, const std::string& source, bool direct = false);

}  // namespace metabench::sim::mechanism
