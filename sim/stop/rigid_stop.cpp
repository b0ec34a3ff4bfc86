// The rigid stop cell type.
#include "sim/stop/rigid_stop.h"

#include <algorithm>

namespace metabench::sim {

std::vector<ParamSpec> RigidStopType::params(const std::string& model, const std::string&) const {
  if (!model.empty() && model != kRigidStopModel)
    throw ParamError("unknown rigid stop model '" + model + "' (known: " + kRigidStopModel + ")");
  // A 20 mm steel block of 10 mm × 10 mm section: E A / L = 210 GPa · 100 mm² / 20 mm ≈ 1e6 N/mm; fixtures
  // and contact bring it down, so 1e5 is the conservative default. Its compliance is subtracted from the
  // frame's.
  return {{"stiffness_n_per_mm", 1e5, 10, 1e9, "stiffness of the block and its fixture"}};
}

CellSpec RigidStopType::resolve(CellSpec given) const {
  if (given.model.empty()) given.model = kRigidStopModel;
  if (!given.lists.empty())
    throw ParamError("parameter '" + given.lists.begin()->first + "' takes one number, not a list");
  given.params = resolveParams(params(given.model, given.material), given.params);
  return given;
}

CellPrediction RigidStopType::predict(const CellSpec& spec, double travel_mm) const {
  const double k = resolveParams(params(spec.model, spec.material), spec.params).at("stiffness_n_per_mm");
  CellPrediction out;
  out.travel_mm = travel_mm > 0 ? travel_mm : strokeMm(spec);
  constexpr int kPoints = 50;
  for (int i = 0; i < kPoints; ++i) {
    const double d = out.travel_mm * i / (kPoints - 1);
    out.push.push_back({d, k * d});
  }
  out.back.assign(out.push.rbegin(), out.push.rend());
  return out;
}

double RigidStopType::strokeMm(const CellSpec& spec) const {
  // Enough for 100 N on the block itself.
  const double k = resolveParams(params(spec.model, spec.material), spec.params).at("stiffness_n_per_mm");
  return 100.0 / k;
}

std::vector<ParamSpec> RigidStopType::calibrationParams(const std::string&) const {
  return {{"frame_compliance_mm_per_n", 0, 0, 1,
           "load-frame compliance: stage travel per newton that is not the specimen's deflection"}};
}

std::shared_ptr<SpecimenModel> RigidStopType::virtualSpecimen(const CellSpec& spec, const ParamValues&,
                                                              std::uint64_t, std::int64_t) const {
  return std::make_shared<VirtualRigidStop>(
      resolveParams(params(spec.model, spec.material), spec.params).at("stiffness_n_per_mm"));
}

}  // namespace metabench::sim
