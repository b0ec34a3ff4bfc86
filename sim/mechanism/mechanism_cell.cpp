// The mechanism cell type.
#include "sim/mechanism/mechanism_cell.h"

#include <cmath>

#include "sim/mechanism/mechanism_wear.h"
#include "sim/mechanism/virtual_mechanism.h"

namespace metabench::sim {

namespace {
constexpr const char* kDirectionFromPath = "direction_from_path";
constexpr const char* kDirectionDeg = "direction_deg";
constexpr const char* kMarkers = "markers";
constexpr const char* kMarkerIdBase = "marker_id_base";
}  // namespace

std::vector<ListParamSpec> MechanismType::listParams() const {
  return {
      {kMarkers, 0, 999,
       "marker id on each tracked vertex, in the order of the file's \"track\" (default: marker_id_base + "
       "k)"}};
}

std::vector<int> markerIdsOf(const CellSpec& spec, const mechanism::MechanismSpec& mechanism) {
  std::vector<int> ids;
  if (auto it = spec.lists.find(kMarkers); it != spec.lists.end()) {
    for (double v : it->second) ids.push_back(static_cast<int>(v));
    return ids;
  }
  auto base = spec.params.find(kMarkerIdBase);
  const int first = base == spec.params.end() ? 0 : static_cast<int>(base->second);
  for (std::size_t k = 0; k < mechanism.track.size(); ++k) ids.push_back(first + static_cast<int>(k));
  return ids;
}

std::vector<ParamSpec> MechanismType::params(const std::string& model,
                                             const std::string& /*material*/) const {
  if (!model.empty() && model != "slot-drive")
    throw ParamError("unknown mechanism model '" + model + "' (known: slot-drive)");
  return {
      {"cell_size_mm", 20, 0.5, 500, "printed cell edge (one cell length of the file)"},
      {"hinge_stiffness_nmm", 5, 1e-4, 1e4,
       "hinge energy per rad^2 per unit of the file's stiffness (N mm): a cell stores k k_i (alpha - "
       "pi/2)^2"},
      {"stroke_mm", 0, 0, 10000, "handle stroke along the stage axis; 0: the path's extent along it"},
      {kDirectionDeg, 0, -360, 360,
       "stage axis in the file's frame, counter-clockwise from +x (used when direction_from_path=0)"},
      {kDirectionFromPath, 1, 0, 1, "1: the stage axis is the direction of the handle path's start", true},
      {kMarkerIdBase, 0, 0, 999,
       "marker id of the first tracked vertex (vertex k of track: base + k), unless markers lists them",
       true},
  };
}

mechanism::MechanismSpec mechanismOf(const CellSpec& spec) {
  if (spec.design.empty())
    throw ParamError("a mechanism specimen needs its mechanism file (the design document is empty)");
  try {
    return mechanism::parseMechanism(spec.design, "mechanism file");
  } catch (const mechanism::MechanismError& e) {
    throw ParamError(e.what());
  }
}

mechanism::SlotOptions slotOptionsOf(const CellSpec& spec) {
  mechanism::SlotOptions o;
  const auto& p = spec.params;
  o.cell_size_mm = p.at("cell_size_mm");
  o.hinge_stiffness_nmm = p.at("hinge_stiffness_nmm");
  o.stroke_cells = p.at("stroke_mm") / o.cell_size_mm;
  if (p.at(kDirectionFromPath) == 0) {
    const double a = p.at(kDirectionDeg) * M_PI / 180.0;
    o.direction = Eigen::Vector2d(std::cos(a), std::sin(a));
  }
  return o;
}

CellSpec MechanismType::resolve(CellSpec given) const {
  if (given.model.empty()) given.model = "slot-drive";
  const auto specs = params(given.model, given.material);
  // One marker id is a list of one (a mechanism that tracks one vertex).
  if (auto it = given.params.find(kMarkers); it != given.params.end()) {
    given.lists[kMarkers] = {it->second};
    given.params.erase(it);
  }
  checkLists(listParams(), given.lists);
  const bool listed = given.lists.count(kMarkers) > 0;
  if (listed && given.params.count(kMarkerIdBase)) {
    throw ParamError(std::string("parameters '") + kMarkers + "' and '" + kMarkerIdBase +
                     "' both give the marker ids: give one of them");
  }
  // An explicit direction means "not from the path", unless the path is asked for too.
  const bool angle = given.params.count(kDirectionDeg) > 0;
  if (angle) {
    auto it = given.params.find(kDirectionFromPath);
    if (it == given.params.end()) {
      given.params[kDirectionFromPath] = 0;
    } else if (it->second != 0) {
      throw ParamError(std::string("parameters '") + kDirectionDeg + "' and '" + kDirectionFromPath +
                       "=1' contradict each other: give the angle, or take the direction from the path");
    }
  }
  given.params = resolveParams(specs, given.params);
  const mechanism::MechanismSpec m = mechanismOf(given);
  if (listed) {
    const auto& ids = given.lists.at(kMarkers);
    if (ids.size() != m.track.size()) {
      throw ParamError(std::string("parameter '") + kMarkers + "' lists " + std::to_string(ids.size()) +
                       " marker ids for the file's " + std::to_string(m.track.size()) +
                       " tracked vertices (one id per vertex of \"track\", in its order)");
    }
    for (std::size_t k = 0; k < ids.size(); ++k) {
      if (ids[k] != std::floor(ids[k]))
        throw ParamError(std::string("parameter '") + kMarkers + "'[" + std::to_string(k) +
                         "] must be a whole marker id");
      for (std::size_t l = 0; l < k; ++l) {
        if (ids[l] == ids[k])
          throw ParamError(std::string("parameter '") + kMarkers + "': marker id " +
                           std::to_string(static_cast<int>(ids[k])) + " is given twice (vertices " +
                           std::to_string(l) + " and " + std::to_string(k) + " of \"track\")");
      }
    }
  }
  try {
    mechanism::slotAxis(m, slotOptionsOf(given));
  } catch (const mechanism::MechanismError& e) {
    throw ParamError(e.what());
  }
  return given;
}

std::vector<ParamSpec> MechanismType::calibrationParams(const std::string& model) const {
  if (!model.empty() && model != "slot-drive")
    throw ParamError("unknown mechanism model '" + model + "' (known: slot-drive)");
  return mechanism::slotCalibrationParams();
}

mechanism::SlotPrediction calibrationTableOf(const CellSpec& spec, double stroke_mm) {
  const mechanism::MechanismSpec m = mechanismOf(spec);
  const mechanism::SlotOptions o = slotOptionsOf(spec);
  try {
    return mechanism::predictSlotCached(
        m, mechanism::calibrationTableOptions(o, mechanism::slotAxis(m, o), stroke_mm));
  } catch (const mechanism::MechanismError& e) {
    throw ParamError(e.what());
  }
}

mechanism::CalibratedSlot calibratedSlotOf(const CellSpec& spec, double stroke_mm) {
  const mechanism::SlotCalibration c = mechanism::slotCalibrationOf(spec.calibration);
  try {
    return mechanism::CalibratedSlot(calibrationTableOf(spec, stroke_mm), c);
  } catch (const mechanism::MechanismError& e) {
    throw ParamError(e.what());
  }
}

CellPrediction MechanismType::predict(const CellSpec& spec, double travel_mm) const {
  if (!spec.calibration.empty()) {
    const double stroke = travel_mm > 0 ? travel_mm : strokeMm(spec);
    const mechanism::CalibratedSlot drive = calibratedSlotOf(spec, stroke);
    CellPrediction out;
    out.travel_mm = stroke;
    const int n = mechanism::SlotOptions{}.samples;
    for (int k = 0; k < n; ++k) {
      const double d = stroke * k / (n - 1);
      out.push.push_back({d, drive.gaugeForce(d, +1)});
    }
    for (int k = n - 1; k >= 0; --k) {
      const double d = stroke * k / (n - 1);
      out.back.push_back({d, drive.gaugeForce(d, -1)});
    }
    return out;
  }
  const mechanism::MechanismSpec m = mechanismOf(spec);
  mechanism::SlotOptions o = slotOptionsOf(spec);
  if (travel_mm > 0) o.stroke_cells = travel_mm / o.cell_size_mm;
  mechanism::SlotPrediction p;
  try {
    p = mechanism::predictSlot(m, o);
  } catch (const mechanism::MechanismError& e) {
    throw ParamError(e.what());
  }
  CellPrediction out;
  out.travel_mm = p.stroke_mm;
  for (const auto& s : p.forward) out.push.push_back({s.s_mm, s.force_n});
  for (const auto& s : p.back) out.back.push_back({s.s_mm, s.force_n});
  return out;
}

double MechanismType::strokeMm(const CellSpec& spec) const {
  const mechanism::MechanismSpec m = mechanismOf(spec);
  const mechanism::SlotOptions o = slotOptionsOf(spec);
  try {
    return mechanism::slotAxis(m, o).stroke_cells * o.cell_size_mm;
  } catch (const mechanism::MechanismError& e) {
    throw ParamError(e.what());
  }
}

std::vector<ParamSpec> MechanismType::worldParams() const {
  const mechanism::MechanismDeviation d;
  const mechanism::MechanismFatigue f;
  return {
      {"mech_hinge_scatter_pct", d.hinge_scatter_pct, 0, 100,
       "standard deviation of ln(printed / nominal hinge stiffness) per cell, in percent"},
      {"mech_hinge_stiffness_factor", d.hinge_stiffness_factor, 0.1, 10,
       "printed / nominal hinge stiffness of the batch, every cell (the scatter is around it)"},
      {"mech_scale_factor", d.scale_factor, 0.5, 2, "printed cell size / nominal"},
      {"mech_hinge_compliance_mm_per_n", d.hinge_compliance_mm_per_n, 0, 1,
       "series compliance between the slot pin and the handle (the handle lags the stage by F c)"},
      {"mech_friction_n", d.friction_n, 0, 10, "constant friction of the pin along the stage axis"},
      {"mech_fatigue_life_cycles", f.life_cycles, 0, 1e12,
       "full cycles to crack for the most flexed hinge of a full stroke; 0 = no fatigue"},
      {"mech_fatigue_exponent", f.exponent, 1, 20, "damage per cycle grows with (angle range)^m"},
      {"mech_fatigue_stiffness_loss", f.stiffness_loss, 0, 0.95,
       "share of a hinge's stiffness lost as its damage reaches 1 (it then cracks)"},
      {"mech_fatigue_compliance_mm_per_n", f.compliance_mm_per_n, 0, 10,
       "hinge compliance that wear multiplies: a worn print lags its pin by a further c (1/share - 1) F"},
      {"mech_fatigue_scatter_pct", f.scatter_pct, 0, 100,
       "standard deviation of ln(life) per hinge (cell), in percent"},
  };
}

std::shared_ptr<SpecimenModel> MechanismType::virtualSpecimen(const CellSpec& spec, const ParamValues& world,
                                                              std::uint64_t seed,
                                                              std::int64_t specimen_id) const {
  const auto specs = worldParams();
  auto value = [&](const char* key) { return worldValue(specs, world, key); };
  mechanism::MechanismDeviation batch;
  batch.hinge_scatter_pct = value("mech_hinge_scatter_pct");
  batch.hinge_stiffness_factor = value("mech_hinge_stiffness_factor");
  batch.scale_factor = value("mech_scale_factor");
  batch.hinge_compliance_mm_per_n = value("mech_hinge_compliance_mm_per_n");
  batch.friction_n = value("mech_friction_n");
  mechanism::MechanismFatigue fatigue;
  fatigue.life_cycles = value("mech_fatigue_life_cycles");
  fatigue.exponent = value("mech_fatigue_exponent");
  fatigue.stiffness_loss = value("mech_fatigue_stiffness_loss");
  fatigue.compliance_mm_per_n = value("mech_fatigue_compliance_mm_per_n");
  fatigue.scatter_pct = value("mech_fatigue_scatter_pct");
  const mechanism::MechanismSpec m = mechanismOf(spec);
  try {
    const auto deviation = mechanism::scatterMechanismDeviation(batch, m, seed, specimen_id);
    if (fatigue.life_cycles > 0) {
      return std::make_shared<mechanism::WearingMechanism>(
          m, slotOptionsOf(spec), deviation, mechanism::scatterHingeLives(fatigue, m, seed, specimen_id), 0,
          markerIdsOf(spec, m));
    }
    return std::make_shared<mechanism::VirtualMechanism>(m, slotOptionsOf(spec), deviation, 0,
                                                         markerIdsOf(spec, m));
  } catch (const mechanism::MechanismError& e) {
    throw ParamError(e.what());
  }
}

}  // namespace metabench::sim
