// The fold row cell type.
#include "sim/fold/fold_cell.h"

#include <sstream>

#include "sim/fold/virtual_fold_row.h"

namespace metabench::sim {

std::vector<std::string> FoldRowType::materials() const {
  std::vector<std::string> out;
  for (const auto& m : foldMaterials()) out.push_back(m.name);
  return out;
}

std::vector<ParamSpec> FoldRowType::params(const std::string& model, const std::string& material) const {
  if (!model.empty() && model != "fold-row")
    throw ParamError("unknown fold model '" + model + "' (known: fold-row)");
  return foldParamSpecs(material.empty() ? kDefaultFoldMaterial : material);
}

std::vector<ListParamSpec> FoldRowType::listParams() const {
  return {{kHingeThicknessKey, 0.05, 5.0,
           "hinge thickness of each cell, left to right (cell 0 is the leftmost, at the stage)"}};
}

CellSpec FoldRowType::resolve(CellSpec given) const {
  if (given.model.empty()) given.model = "fold-row";
  if (given.material.empty()) given.material = kDefaultFoldMaterial;
  const auto specs = params(given.model, given.material);
  // A list key given as one number is a row of one cell.
  for (const auto& l : listParams()) {
    if (auto it = given.params.find(l.name); it != given.params.end()) {
      given.lists[l.name] = {it->second};
      given.params.erase(it);
    }
  }
  checkLists(listParams(), given.lists);
  if (!given.lists.count(kHingeThicknessKey)) {
    throw ParamError(std::string("parameter '") + kHingeThicknessKey +
                     "' is required: one hinge thickness per cell, left to right (e.g. " +
                     kHingeThicknessKey + "=0.6,0.8,0.4,1.0)");
  }
  given.params = resolveParams(specs, given.params);
  foldRowModelOf(given);  // validates the geometry the ranges cannot
  return given;
}

FoldRowModel foldRowModelOf(const CellSpec& spec) {
  FoldRowModel nominal(spec.material.empty() ? kDefaultFoldMaterial : spec.material, spec.params, spec.lists);
  if (spec.calibration.empty()) return nominal;
  return foldRowCalibrated(nominal, spec.calibration);
}

std::vector<ParamSpec> FoldRowType::calibrationParams(const std::string&) const {
  // What fold forces and compressions can tell apart (README.md, "Calibration"): the modulus scales every
  // force alike, a hinge offset changes thin and thick hinges' forces differently (dF/dt grows with t^2),
  // and only the compressions see the compression at the fold (they do not depend on the modulus at all).
  return {
      {"modulus_factor", 1, 0.2, 5,
       "as-printed modulus / youngs_modulus_mpa: every fold force and stiffness scales with it"},
      {"hinge_offset_mm", 0, -0.25, 0.25, "as-printed hinge = nominal + offset, every cell"},
      {"prefold_factor", 1, 0.2, 5,
       "compression of a cell at its fold / prefold_compression_mm: the compressions, not the forces"},
  };
}

FoldRowModel foldRowCalibrated(const FoldRowModel& nominal, const ParamValues& calibration) {
  const FoldRowType type;
  const ParamValues c = resolveCalibration(type, "fold-row", calibration);
  ParamValues params = nominal.params();
  params["youngs_modulus_mpa"] *= c.at("modulus_factor");
  params["prefold_compression_mm"] *= c.at("prefold_factor");
  const double offset = c.at("hinge_offset_mm");
  std::vector<double> hinges = nominal.hingeThicknessMm();
  const double member = params.at("member_thickness_mm");
  for (std::size_t i = 0; i < hinges.size(); ++i) {
    const double t = hinges[i] + offset;
    if (!(t > 0) || t >= member) {
      std::ostringstream msg;
      msg << "calibration: hinge_offset_mm = " << offset << " makes cell " << i << "'s hinge " << t
          << " mm (nominal " << hinges[i] << " mm), which is "
          << (t > 0 ? "not thinner than member_thickness_mm" : "not positive");
      throw ParamError(msg.str());
    }
    hinges[i] = t;
  }
  try {
    return FoldRowModel(nominal.material(), params, {{kHingeThicknessKey, hinges}});
  } catch (const ParamError& e) {
    throw ParamError(std::string("calibrated fold row: ") + e.what());
  }
}

CellPrediction FoldRowType::predict(const CellSpec& spec, double travel_mm) const {
  const FoldRowModel model = foldRowModelOf(spec);
  const FoldRowPrediction p = model.predict();
  CellPrediction out;
  out.travel_mm = travel_mm > 0 ? travel_mm : p.max_compression_mm;
  for (const auto& pt : p.curve) {
    if (pt.position_mm > out.travel_mm + 1e-9) break;
    out.push.push_back({pt.position_mm, pt.force_n});
  }
  for (const auto& e : p.events) {
    if (e.position_mm > out.travel_mm + 1e-9) break;
    out.events.push_back({"fold", static_cast<int>(e.cell), e.force_n, e.position_mm});
  }
  return out;
}

double FoldRowType::strokeMm(const CellSpec& spec) const {
  return foldRowModelOf(spec).predict().max_compression_mm;
}

std::vector<ParamSpec> FoldRowType::worldParams() const {
  const FoldRowDeviation d;
  return {
      {"fold_modulus_factor", d.modulus_factor, 0.2, 5, "as-printed modulus / nominal"},
      {"fold_hinge_offset_mm", d.hinge_offset_mm, -0.2, 0.2,
       "systematic error of every printed hinge (printed = nominal + offset + its own scatter)"},
      {"fold_hinge_scatter_mm", d.hinge_scatter_mm, 0, 0.5,
       "standard deviation of each printed hinge's thickness error (0.4 mm nozzle: about 0.02-0.05, "
       "assumed)"},
      {"fold_relaxation_fraction", d.relaxation_fraction, 0, 0.9,
       "share of the force after each snap that relaxes (TPU)"},
      {"fold_relaxation_s", d.relaxation_s, 0.001, 1e4, "time constant of that relaxation"},
      {"fold_marker_id_base", 10, 0, 999, "id of the marker on cell 0's top (cell i: base + i)", true},
  };
}

std::shared_ptr<SpecimenModel> FoldRowType::virtualSpecimen(const CellSpec& spec, const ParamValues& world,
                                                            std::uint64_t seed,
                                                            std::int64_t specimen_id) const {
  const auto specs = worldParams();
  auto value = [&](const char* key) { return worldValue(specs, world, key); };
  FoldRowDeviation batch;
  batch.modulus_factor = value("fold_modulus_factor");
  batch.hinge_offset_mm = value("fold_hinge_offset_mm");
  batch.hinge_scatter_mm = value("fold_hinge_scatter_mm");
  batch.relaxation_fraction = value("fold_relaxation_fraction");
  batch.relaxation_s = value("fold_relaxation_s");
  const auto& hinges = spec.lists.at(kHingeThicknessKey);
  return std::make_shared<VirtualFoldRow>(spec.material.empty() ? kDefaultFoldMaterial : spec.material,
                                          spec.params, spec.lists,
                                          scatterFoldRowDeviation(batch, hinges, seed, specimen_id),
                                          static_cast<int>(value("fold_marker_id_base")));
}

}  // namespace metabench::sim
