// The bistable spring cell type.
#include "sim/spring/spring_cell.h"

namespace metabench::sim {

std::vector<std::string> BistableSpringType::models() const {
  // The default first.
  std::vector<std::string> out{kDefaultSpringModel};
  for (const auto& m : springModelNames()) {
    if (m != kDefaultSpringModel) out.push_back(m);
  }
  return out;
}

std::vector<ParamSpec> BistableSpringType::params(const std::string& model, const std::string&) const {
  return springParamSpecs(model.empty() ? kDefaultSpringModel : model);
}

CellSpec BistableSpringType::resolve(CellSpec given) const {
  if (given.model.empty()) given.model = kDefaultSpringModel;
  if (!given.lists.empty())
    throw ParamError("parameter '" + given.lists.begin()->first + "' takes one number, not a list");
  given.params = resolveParams(springParamSpecs(given.model), given.params);
  makeSpringModel(given.model, given.params);  // validates combinations the ranges cannot
  return given;
}

std::unique_ptr<SpringModel> springModelOf(const CellSpec& spec) {
  return makeSpringModel(spec.model.empty() ? kDefaultSpringModel : spec.model, spec.params);
}

std::vector<ParamSpec> BistableSpringType::calibrationParams(const std::string&) const {
  // The same for both models: every spring model has youngs_modulus_mpa and thickness_mm.
  return {
      {"modulus_factor", 1, 0.2, 5, "as-printed Young's modulus / nominal youngs_modulus_mpa"},
      {"thickness_factor", 1, 0.5, 2, "as-printed thickness / nominal thickness_mm"},
      {"loss_factor", 0, 0, 0.9,
       "hysteresis loss factor: the push needs (1 + loss) and the return gives (1 - loss) of the elastic "
       "force"},
      {"loss_width_mm", 0.05, 0.001, 5, "travel over which the loss turns round after a reversal"},
  };
}

SpringDeviation springCalibrationDeviation(const ParamValues& c) {
  SpringDeviation d;
  d.youngs_factor = c.at("modulus_factor");
  d.thickness_factor = c.at("thickness_factor");
  d.hysteresis_eta = c.at("loss_factor");
  d.hysteresis_width_mm = c.at("loss_width_mm");
  d.viscous_n_s_per_mm = 0;
  d.fatigue_life_cycles = 0;
  return d;
}

std::unique_ptr<VirtualSpring> springPredictorOf(const CellSpec& spec) {
  const BistableSpringType type;
  const std::string model = spec.model.empty() ? kDefaultSpringModel : spec.model;
  return std::make_unique<VirtualSpring>(
      model, spec.params, springCalibrationDeviation(resolveCalibration(type, model, spec.calibration)));
}

CellPrediction BistableSpringType::predict(const CellSpec& spec, double travel_mm) const {
  auto predictor = springPredictorOf(spec);
  CellPrediction out;
  out.travel_mm = travel_mm > 0 ? travel_mm : predictor->trueModel().travelMm();
  auto [push, back] = predictor->quasiStaticStroke(out.travel_mm, 400);
  for (const auto& [d, f] : push) out.push.push_back({d, f});
  for (const auto& [d, f] : back) out.back.push_back({d, f});
  return out;
}

double BistableSpringType::strokeMm(const CellSpec& spec) const {
  return springPredictorOf(spec)->trueModel().travelMm();
}

std::vector<ParamSpec> BistableSpringType::worldParams() const {
  return {
      {"youngs_modulus_factor", 1.15, 0.2, 5, "as-printed modulus / nominal"},
      {"thickness_factor", 1.02, 0.5, 2, "as-printed thickness / nominal (every thickness_mm key)"},
      {"hysteresis", 0.17, 0, 0.9, "loss factor of the virtual spring"},
      {"damping_n_s_per_mm", 0.0005, 0, 10, "viscous force per stage speed"},
      {"specimen_scatter_pct", 1.0, 0, 10, "print-to-print scatter of the stiffness and geometry factors"},
      {"fatigue_life_cycles", 20000, 0, 1e12, "cycles to crack at the reference amplitude; 0 = no fatigue"},
      {"fatigue_exponent", 3, 1, 20, "exponent of the amplitude law"},
      {"fatigue_stiffness_loss", 0.3, 0, 0.95, "share of stiffness lost by the crack"},
      {"fatigue_set", 0.005, 0, 1, "bistability-loss (set) coefficient"},
      {"fatigue_scatter_pct", 20, 0, 100, "each print's lognormal scatter of its fatigue life"},
  };
}

SpringDeviation springBatchDeviation(const ParamValues& world) {
  const auto specs = BistableSpringType().worldParams();
  auto v = [&](const char* key) { return worldValue(specs, world, key); };
  SpringDeviation d;
  d.youngs_factor = v("youngs_modulus_factor");
  d.thickness_factor = v("thickness_factor");
  d.hysteresis_eta = v("hysteresis");
  d.viscous_n_s_per_mm = v("damping_n_s_per_mm");
  d.fatigue_life_cycles = v("fatigue_life_cycles");
  d.fatigue_exponent = v("fatigue_exponent");
  d.fatigue_stiffness_loss = v("fatigue_stiffness_loss");
  d.fatigue_set = v("fatigue_set");
  return d;
}

SpringDeviation springPrintDeviation(const ParamValues& world, std::uint64_t seed, std::int64_t specimen_id) {
  const auto specs = BistableSpringType().worldParams();
  SpringDeviation d = scatterSpringDeviation(springBatchDeviation(world), seed, specimen_id,
                                             worldValue(specs, world, "specimen_scatter_pct"));
  return scatterFatigueLife(d, seed, specimen_id, worldValue(specs, world, "fatigue_scatter_pct"));
}

std::shared_ptr<SpecimenModel> BistableSpringType::virtualSpecimen(const CellSpec& spec,
                                                                   const ParamValues& world,
                                                                   std::uint64_t seed,
                                                                   std::int64_t specimen_id) const {
  return std::make_shared<VirtualSpring>(spec.model.empty() ? kDefaultSpringModel : spec.model, spec.params,
                                         springPrintDeviation(world, seed, specimen_id));
}

}  // namespace metabench::sim
