// The virtual print of a specimen on the simulated bench: its cell type's virtual specimen, with the batch's
// hidden deviations from [world] and this print's own scatter. Shared by every method that mounts one.
#pragma once

#include <memory>

#include "daemon/bench.h"
#include "daemon/methods/method.h"
#include "sim/spring/virtual_spring.h"

namespace metabench::daemon {

// The [world] values the cell types' virtual specimens read (CellType::worldParams()).
sim::ParamValues worldValues(const WorldSettings& world);
// The deviations of this spring print (deterministic: seed and specimen id).
sim::SpringDeviation virtualSpringDeviation(const WorldSettings& world, std::int64_t specimen_id);
// The virtual print of `specimen`, any cell type; throws MethodError for parameters the simulator refuses.
std::shared_ptr<sim::SpecimenModel> virtualPrint(const SpecimenInfo& specimen, const WorldSettings& world);
// The same for a bistable spring, as the spring it is; throws MethodError for another cell type.
std::shared_ptr<sim::VirtualSpring> virtualSpring(const SpecimenInfo& specimen, const WorldSettings& world);

}  // namespace metabench::daemon
