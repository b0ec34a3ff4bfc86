// The cell-type registry: one line per type.
#include <cmath>
#include <sstream>

#include "sim/cells/cell_type.h"
#include "sim/fold/fold_cell.h"
#include "sim/mechanism/mechanism_cell.h"
#include "sim/spring/spring_cell.h"
#include "sim/stop/rigid_stop.h"

namespace metabench::sim {

const std::vector<const CellType*>& cellTypes() {
  static const BistableSpringType spring;
  static const FoldRowType fold_row;
  static const MechanismType mechanism;
  static const RigidStopType rigid_stop;
  static const std::vector<const CellType*> table{&spring, &fold_row, &mechanism, &rigid_stop};
  return table;
}

const CellType* findCellType(const std::string& name) {
  for (const CellType* t : cellTypes()) {
    if (t->name() == name) return t;
  }
  return nullptr;
}

std::string cellTypeNames() {
  std::string out;
  for (const CellType* t : cellTypes()) out += (out.empty() ? "" : ", ") + t->name();
  return out;
}

const CellType& cellType(const std::string& name) {
  if (const CellType* t = findCellType(name)) return *t;
  throw ParamError("unknown cell type '" + name + "' (known: " + cellTypeNames() + ")");
}

double worldValue(const std::vector<ParamSpec>& specs, const ParamValues& world, const std::string& key) {
  for (const auto& s : specs) {
    if (s.name != key) continue;
    auto it = world.find(key);
    return it != world.end() ? it->second : s.fallback;
  }
  throw ParamError("no [world] key '" + key + "'");
}

ParamValues resolveCalibration(const CellType& type, const std::string& model,
                               const ParamValues& calibration) {
  const auto specs = type.calibrationParams(model);
  if (specs.empty() && !calibration.empty())
    throw ParamError("the " + type.name() + " predictor has no calibration parameters");
  try {
    return resolveParams(specs, calibration);
  } catch (const ParamError& e) {
    throw ParamError(std::string("calibration: ") + e.what());
  }
}

void checkLists(const std::vector<ListParamSpec>& specs, const ParamLists& lists) {
  for (const auto& [key, values] : lists) {
    const ListParamSpec* spec = nullptr;
    for (const auto& s : specs) {
      if (s.name == key) spec = &s;
    }
    if (!spec) {
      std::string names;
      for (const auto& s : specs) names += (names.empty() ? "" : ", ") + s.name;
      throw ParamError("parameter '" + key + "' takes one number, not a list" +
                       (names.empty() ? std::string() : " (list parameters: " + names + ")"));
    }
    if (values.empty()) throw ParamError("parameter '" + key + "': the list is empty");
    for (std::size_t i = 0; i < values.size(); ++i) {
      if (!std::isfinite(values[i]) || values[i] < spec->min || values[i] > spec->max) {
        std::ostringstream msg;
        msg << "parameter '" << key << "'[" << i << "] = " << values[i] << " is out of range [" << spec->min
            << ", " << spec->max << "]";
        throw ParamError(msg.str());
      }
    }
  }
}

}  // namespace metabench::sim
