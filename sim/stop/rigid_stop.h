// The rigid stop: a block (steel, or a printed part far stiffer than the load frame) that the stage pushes
// against to measure the load frame's own compliance (the `frame` method, `metabench calibrate-frame`).
#pragma once

#include "sim/cells/cell_type.h"

namespace metabench::sim {

inline constexpr const char* kRigidStopModel = "load-frame";

// F = k d: a linear spring of the block's stiffness, the same on the push and the return. The calibration
// this type carries is the load frame's compliance (`frame_compliance_mm_per_n`): the bench applies it to the
// deflection of every later run (it is not a property of the block).
class RigidStopType final : public CellType {
 public:
  std::string name() const override { return "rigid_stop"; }
  std::string summary() const override {
    return "rigid stop: a block far stiffer than the load frame, pushed to measure the frame's compliance";
  }
  std::vector<std::string> models() const override { return {kRigidStopModel}; }
  std::vector<ParamSpec> params(const std::string& model, const std::string& material) const override;
  std::vector<std::string> methods() const override { return {"frame"}; }
  CellSpec resolve(CellSpec given) const override;
  CellPrediction predict(const CellSpec& spec, double travel_mm) const override;
  double strokeMm(const CellSpec& spec) const override;
  std::vector<ParamSpec> calibrationParams(const std::string& model) const override;
  std::vector<ParamSpec> worldParams() const override { return {}; }
  std::shared_ptr<SpecimenModel> virtualSpecimen(const CellSpec& spec, const ParamValues& world,
                                                 std::uint64_t seed, std::int64_t specimen_id) const override;
};

// A linear block: force = stiffness · deflection (never below 0: the stage only pushes on it).
class VirtualRigidStop final : public SpecimenModel {
 public:
  explicit VirtualRigidStop(double stiffness_n_per_mm) : k_(stiffness_n_per_mm) {}
  double force(double deflection_mm, double) override { return k_ * std::max(deflection_mm, 0.0); }
  double peekForce(double deflection_mm, double) const override { return k_ * std::max(deflection_mm, 0.0); }
  void reset() override {}
  std::map<std::string, double> truth() const override { return {{"stiffness_n_per_mm", k_}}; }

 private:
  double k_;
};

}  // namespace metabench::sim
