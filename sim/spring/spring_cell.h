// The bistable spring as a cell type (sim/cells/cell_type.h).
#pragma once

#include "sim/cells/cell_type.h"
#include "sim/spring/spring_model.h"
#include "sim/spring/virtual_spring.h"

namespace metabench::sim {

class BistableSpringType final : public CellType {
 public:
  std::string name() const override { return "bistable_spring"; }
  std::string summary() const override {
    return "bistable spring: charged by a push through its snap, triggered back";
  }
  std::vector<std::string> models() const override;
  std::vector<ParamSpec> params(const std::string& model, const std::string& material) const override;
  std::vector<std::string> methods() const override { return {"spring", "durability"}; }
  std::string cycle() const override {
    return "push through the snap into the second stable state, then back to the first";
  }
  CellSpec resolve(CellSpec given) const override;
  CellPrediction predict(const CellSpec& spec, double travel_mm) const override;
  double strokeMm(const CellSpec& spec) const override;
  std::vector<ParamSpec> calibrationParams(const std::string& model) const override;
  std::vector<ParamSpec> worldParams() const override;
  std::shared_ptr<SpecimenModel> virtualSpecimen(const CellSpec& spec, const ParamValues& world,
                                                 std::uint64_t seed, std::int64_t specimen_id) const override;
};

// The nominal model of a resolved spring spec.
std::unique_ptr<SpringModel> springModelOf(const CellSpec& spec);
// The calibrated predictor of a resolved spring spec: its nominal model with the calibration's modulus and
// thickness factors and its loss model (the hysteresis of VirtualSpring with the calibration's loss factor
// and width), without damping or fatigue. An empty calibration gives the nominal model's curve exactly.
std::unique_ptr<VirtualSpring> springPredictorOf(const CellSpec& spec);
// The deviation a spring calibration stands for (resolved values of calibrationParams()).
SpringDeviation springCalibrationDeviation(const ParamValues& calibration);

// The batch deviation the [world] values describe (missing keys take their defaults), before this print's
// scatter.
SpringDeviation springBatchDeviation(const ParamValues& world);
// This print's deviation: the batch's with its own stiffness, geometry and fatigue-life draw.
SpringDeviation springPrintDeviation(const ParamValues& world, std::uint64_t seed, std::int64_t specimen_id);

}  // namespace metabench::sim
