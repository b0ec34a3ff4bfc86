// libFuzzer target: the mechanism JSON loader (sim/mechanism/mechanism.h) and the solver's size bound.
// Invariants: only MechanismError escapes; an accepted mechanism satisfies MechanismSpec's invariants and
// lies within the size bound, and its constraint graph can be built.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "sim/mechanism/constraint_graph.h"
#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/size_bound.h"

namespace mech = metabench::sim::mechanism;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  mech::MechanismSpec spec;
  try {
    spec = mech::parseMechanism(text, "fuzz.json");
  } catch (const mech::MechanismError& e) {
    if (std::string(e.what()).rfind("fuzz.json: ", 0) != 0) std::abort();  // errors name the source
    return 0;
  }
  if (spec.cols < 1 || spec.rows < 1 || spec.cols * spec.rows > mech::kMaxGridCells) std::abort();
  if (spec.cells.size() != static_cast<std::size_t>(spec.cols) * static_cast<std::size_t>(spec.rows))
    std::abort();
  if (spec.stiffness.size() != spec.cells.size()) std::abort();
  for (double k : spec.stiffness)
    if (!std::isfinite(k) || k < 0 || k > mech::kMaxStiffness) std::abort();
  if (spec.anchors.empty() || !spec.hasVertex(spec.handle)) std::abort();
  for (const auto& a : spec.anchors)
    if (!spec.hasVertex(a)) std::abort();
  for (const auto& t : spec.track)
    if (!spec.hasVertex(t)) std::abort();
  if (spec.path.empty() || static_cast<int>(spec.path.size()) > mech::kMaxPathFrames) std::abort();
  for (const auto& p : spec.path)
    if (!p.allFinite()) std::abort();
  const mech::ProblemSize s = mech::problemSize(spec);
  if (s.cells > mech::kMaxGridCells || s.nlp_entries > mech::kMaxNlpEntries) std::abort();
  mech::ConstraintGraph graph(spec);
  if (graph.componentCount() != s.components) std::abort();
  return 0;
}
