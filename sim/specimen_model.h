// What the simulated bench needs of a virtual specimen: a force for each deflection, with memory.
#pragma once

#include <map>
#include <string>

namespace metabench::sim {

// A specimen mounted between the gauge and the stage, as the simulated world sees it. Stateful (hysteresis,
// snapped branch, fatigue): force() is called in time order. Not thread-safe; the World serialises calls.
class SpecimenModel {
 public:
  virtual ~SpecimenModel() = default;
  // Force in N that the specimen pushes back with (compression positive) at deflection `deflection_mm` from
  // its mounted rest position, moving at `velocity_mm_s`. Updates internal state.
  virtual double force(double deflection_mm, double velocity_mm_s) = 0;
  // The same without changing state (for solving the load-frame compliance).
  virtual double peekForce(double deflection_mm, double velocity_mm_s) const = 0;
  // Resets the memory to the as-mounted state.
  virtual void reset() = 0;
  // The hidden "as printed" truth, for tests and the demo: parameter name -> value.
  virtual std::map<std::string, double> truth() const = 0;
};

}  // namespace metabench::sim
