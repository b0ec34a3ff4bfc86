// Bistable spring models: force-displacement curves under displacement control.
#pragma once

#include <memory>
#include <string>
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

}  // namespace metabench::sim
