// Bistable spring models: force-displacement curves under displacement control.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "sim/params.h"

namespace metabench::sim {

// Internal coordinates that pick the branch a displacement-controlled spring is on (empty for closed-form
// models). Evaluate a path in order, carrying the state, to follow snaps the way a stage does.
struct SpringState {
  std::vector<double> q;
};

// A spring under displacement control at its centre. d_mm is measured from the as-printed stable state
// towards the second one; the force is what the stage must push with (positive = push).
// Thread-safe for concurrent const calls with separate states.
class SpringModel {
 public:
  virtual ~SpringModel() = default;
  virtual std::string name() const = 0;  // "curved-beam", "bit-cell"
  virtual double forceN(double d_mm, SpringState& state) const = 0;
  // A stroke that passes the second stable state (or where it would be) with margin.
  virtual double travelMm() const = 0;
  virtual const ParamValues& params() const = 0;
};

// Parameter specs of each model; {"curved-beam", "bit-cell"}.
std::vector<std::string> springModelNames();
const std::vector<ParamSpec>& springParamSpecs(const std::string& model);
// Throws ParamError for an unknown model or bad parameters.
std::unique_ptr<SpringModel> makeSpringModel(const std::string& model, const ParamValues& params);

// The model pushed 0 → travel_mm and returned travel_mm → 0 with n_points each way (d_mm, force_n), one
// SpringState carried along the whole path so snaps happen where a stage would meet them. Precondition:
// travel_mm > 0, n_points >= 2.
using SpringPath = std::vector<std::pair<double, double>>;
std::pair<SpringPath, SpringPath> springStroke(const SpringModel& model, double travel_mm, int n_points);

// The model a `bistable_spring` specimen uses unless it names another one.
inline constexpr const char* kDefaultSpringModel = "bit-cell";

// The thesis's 75-spring evaluation (seed, 5.4.3) as bit-cell parameter sets: arm angle {20, 30, 40} deg ×
// bridge length {45, 55, 65, 75, 85} % of the wall distance × bridge strength {1.05 .. 1.85} × spring
// thickness with the buckle {8 .. 40} % of the bridge length varied with it, spring thickness 0.18 mm.
// Ordered arm angle, then bridge length, then strength (index = 25 a + 5 l + s). Only the swept keys and
// thickness_mm are set; the rest take the bit-cell defaults.
std::vector<ParamValues> thesisSpringSweep();
// The strength level (0..4) of a sweep entry's bridge_thickness_factor; -1 when it is not a sweep value.
int thesisStrengthLevel(double bridge_thickness_factor);

}  // namespace metabench::sim
