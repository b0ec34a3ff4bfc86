// The `spring` test method: approach to contact, a displacement-controlled stroke through both stable states
// of a bistable spring and back, with a force limit; results compared with the simulator's prediction.
#pragma once

#include "daemon/methods/method.h"
#include "sim/spring/spring_model.h"

namespace metabench::daemon {

class SpringMethod final : public Method {
 public:
  std::string name() const override { return "spring"; }
  std::string summary() const override {
    return "bistable spring characterization: charge/trigger force, stroke, energies";
  }
  const std::vector<sim::ParamSpec>& params() const override;
  Prepared prepare(const SpecimenInfo& specimen, const sim::ParamValues& given, Bench& bench) const override;
  void mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench) const override;
  std::vector<ResultRow> analyse(const SpecimenInfo& specimen, const Prepared& prepared,
                                 const RunSamples& samples) const override;
};

// The spring model of a specimen (bit-cell unless the specimen names another). Throws MethodError.
std::unique_ptr<sim::SpringModel> specimenSpringModel(const SpecimenInfo& specimen);

// Result names and units of a spring test, in display order.
struct SpringQuantity {
  const char* name;
  const char* unit;
};
const std::vector<SpringQuantity>& springQuantityNames();

}  // namespace metabench::daemon
