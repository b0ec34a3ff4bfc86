// The virtual print of a specimen.
#include "daemon/methods/virtual_specimen.h"

namespace metabench::daemon {

sim::SpringDeviation virtualSpringDeviation(const WorldSettings& w, std::int64_t specimen_id) {
  sim::SpringDeviation d;
  d.youngs_factor = w.youngs_modulus_factor;
  d.thickness_factor = w.thickness_factor;
  d.hysteresis_eta = w.hysteresis;
  d.viscous_n_s_per_mm = w.damping_n_s_per_mm;
  d.fatigue_life_cycles = w.fatigue_life_cycles;
  d.fatigue_exponent = w.fatigue_exponent;
  d.fatigue_stiffness_loss = w.fatigue_stiffness_loss;
  d.fatigue_set = w.fatigue_set;
  d = sim::scatterSpringDeviation(d, w.seed, specimen_id, w.specimen_scatter_pct);
  return sim::scatterFatigueLife(d, w.seed, specimen_id, w.fatigue_scatter_pct);
}

std::shared_ptr<sim::VirtualSpring> virtualSpring(const SpecimenInfo& specimen, const WorldSettings& w) {
  try {
    return std::make_shared<sim::VirtualSpring>(specimen.model.empty() ? "bit-cell" : specimen.model,
                                                specimen.params, virtualSpringDeviation(w, specimen.id));
  } catch (const sim::ParamError& e) {
    throw MethodError(std::string("virtual specimen: ") + e.what());
  }
}

}  // namespace metabench::daemon
