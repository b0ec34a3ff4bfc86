// The virtual print of a specimen.
#include "daemon/methods/virtual_specimen.h"

#include "sim/spring/spring_cell.h"

namespace metabench::daemon {

sim::ParamValues worldValues(const WorldSettings& w) {
  return w.cells;
}

sim::SpringDeviation virtualSpringDeviation(const WorldSettings& w, std::int64_t specimen_id) {
  return sim::springPrintDeviation(worldValues(w), w.seed, specimen_id);
}

std::shared_ptr<sim::SpecimenModel> virtualPrint(const SpecimenInfo& specimen, const WorldSettings& w) {
  try {
    const sim::CellType& type = sim::cellType(specimen.cell_type);
    return type.virtualSpecimen(specimen.cell(), worldValues(w), w.seed, specimen.id);
  } catch (const sim::ParamError& e) {
    throw MethodError(std::string("virtual specimen: ") + e.what());
  }
}

std::shared_ptr<sim::VirtualSpring> virtualSpring(const SpecimenInfo& specimen, const WorldSettings& w) {
  auto spring = std::dynamic_pointer_cast<sim::VirtualSpring>(virtualPrint(specimen, w));
  if (!spring) throw MethodError("virtual specimen: " + specimen.label + " is not a bistable spring");
  return spring;
}

}  // namespace metabench::daemon
