// The solver's size bound, checked from the constraint graph.
#include "sim/mechanism/size_bound.h"

#include <algorithm>

#include "sim/mechanism/constraint_graph.h"

namespace metabench::sim::mechanism {

ProblemSize problemSize(const MechanismSpec& spec) {
  ProblemSize s;
  s.cells = spec.cols * spec.rows;
  s.frames = static_cast<int>(spec.path.size());
  const ConstraintGraph graph(spec);
  s.components = graph.componentCount();
  for (int j = 0; j < spec.rows; ++j)
    for (int i = 0; i < spec.cols; ++i) {
      s.solid_cells += spec.solid(i, j) ? 1 : 0;
      s.shear_cells += graph.canShear(i, j) ? 1 : 0;
    }
  const std::int64_t k = s.components;
  const std::int64_t pairs = std::min<std::int64_t>(s.shear_cells, k * (k - 1) / 2);
  s.nlp_entries = (k + pairs + 2) * 2 * k;
  return s;
}

void requireWithinSizeBound(const MechanismSpec& spec, const std::string& source, bool direct) {
  auto refuse = [&](const std::string& what) {
    throw MechanismError(source + ": too large for the solver: " + what + " (see the size bound in " +
                         "sim/mechanism/README.md)");
  };
  const std::int64_t cells = static_cast<std::int64_t>(spec.cols) * spec.rows;
  if (cells > kMaxGridCells)
    refuse(std::to_string(spec.cols) + " x " + std::to_string(spec.rows) + " = " + std::to_string(cells) +
           " cells, the bound is " + std::to_string(kMaxGridCells));
  if (spec.path.size() > static_cast<std::size_t>(kMaxPathFrames))
    refuse(std::to_string(spec.path.size()) + " path samples, the bound is " +
           std::to_string(kMaxPathFrames));
  const ProblemSize s = problemSize(spec);
  if (s.nlp_entries > kMaxNlpEntries)
    refuse(std::to_string(s.components) + " constraint-graph components and " +
           std::to_string(s.shear_cells) + " shearing cells give about " + std::to_string(s.nlp_entries) +
           " constraint-Jacobian entries, the bound is " + std::to_string(kMaxNlpEntries) +
           "; fewer independent rows and columns of shear cells (more rigid cells) reduce it");
  if (direct && s.solid_cells > kMaxDirectCells)
    refuse(std::to_string(s.solid_cells) + " cells for the direct formulation, its bound is " +
           std::to_string(kMaxDirectCells) + "; the reduced formulation (without --direct) takes more");
}

}  // namespace metabench::sim::mechanism
