// The virtual print of a specimen on the simulated bench: the batch's hidden deviations from [world], then
// this print's own scatter. Shared by every method that mounts a spring.
#pragma once

#include <memory>

#include "daemon/bench.h"
#include "daemon/methods/method.h"
#include "sim/spring/virtual_spring.h"

namespace metabench::daemon {

// The deviations of this specimen's print (deterministic: seed and specimen id).
sim::SpringDeviation virtualSpringDeviation(const WorldSettings& world, std::int64_t specimen_id);
// The virtual spring for `specimen`; throws MethodError for parameters the simulator refuses.
std::shared_ptr<sim::VirtualSpring> virtualSpring(const SpecimenInfo& specimen, const WorldSettings& world);

}  // namespace metabench::daemon
