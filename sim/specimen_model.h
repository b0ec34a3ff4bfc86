// What the simulated bench needs of a virtual specimen: a force for each deflection, with memory.
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

namespace metabench::sim {

// A fiducial marker printed on a specimen, in the specimen's own frame: x_mm along the stage axis from the
// contact point (the specimen's rest position at the end the stage pushes), increasing into the specimen;
// y_mm across it, in the direction its surface rises (a fold cell's bump).
struct SpecimenMarker {
  int id = 0;
  double x_mm = 0;
  double y_mm = 0;
};

// A part of the specimen that stands in front of its markers as the camera sees them (a member, a bar of a
// mechanism passing over a marker): a filled polygon in the specimen frame of SpecimenMarker, drawn over the
// markers, so a marker can be partly or wholly covered.
struct SpecimenOccluder {
  std::vector<std::pair<double, double>> polygon_mm;  // (x_mm, y_mm) vertices in order; simple, >= 3
  unsigned char grey = 40;                            // its grey level under unit illumination
};

// A specimen mounted between the gauge and the stage, as the simulated world sees it. Stateful (hysteresis,
// snapped branch, fatigue, relaxation): force() is called in time order. Not thread-safe; the World
// serialises calls.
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
  // The time in s at which the following force() and peekForce() calls are evaluated, for specimens whose
  // force depends on time itself (viscoelastic relaxation). The World calls it before every reading, with
  // non-decreasing times. Changes no memory: force() commits the time along with the deflection. The
  // default ignores it (a rate-independent specimen).
  virtual void setTime(double /*t_s*/) {}
  // The specimen's markers in its own frame at its present state (the last force()); none by default.
  virtual std::vector<SpecimenMarker> markers() const { return {}; }
  // The parts in front of the markers at the same state; none by default.
  virtual std::vector<SpecimenOccluder> occluders() const { return {}; }
};

}  // namespace metabench::sim
