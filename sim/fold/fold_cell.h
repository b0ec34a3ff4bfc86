// The fold row as a cell type (sim/cells/cell_type.h).
#pragma once

#include "sim/cells/cell_type.h"
#include "sim/fold/fold_model.h"

namespace metabench::sim {

class FoldRowType final : public CellType {
 public:
  std::string name() const override { return "fold_row"; }
  std::string summary() const override {
    return "row of fold cells in series: compressed, each cell folds into a bump, thinnest hinge first";
  }
  std::vector<std::string> models() const override { return {"fold-row"}; }
  std::vector<std::string> materials() const override;
  std::vector<ParamSpec> params(const std::string& model, const std::string& material) const override;
  std::vector<ListParamSpec> listParams() const override;
  std::vector<std::string> methods() const override { return {"fold"}; }
  CellSpec resolve(CellSpec given) const override;
  CellPrediction predict(const CellSpec& spec, double travel_mm) const override;
  double strokeMm(const CellSpec& spec) const override;
  // modulus_factor, hinge_offset_mm, prefold_factor (README.md, "Calibration"): one set for the only model.
  std::vector<ParamSpec> calibrationParams(const std::string& model) const override;
  std::vector<ParamSpec> worldParams() const override;
  std::shared_ptr<SpecimenModel> virtualSpecimen(const CellSpec& spec, const ParamValues& world,
                                                 std::uint64_t seed, std::int64_t specimen_id) const override;
};

// The row model the predictor uses for a resolved fold-row spec: the nominal row with spec.calibration
// applied (foldRowCalibrated); an empty calibration gives the nominal row exactly. Throws ParamError.
FoldRowModel foldRowModelOf(const CellSpec& spec);
// `nominal` with a fold-row calibration (values of calibrationParams(); missing ones take their identity
// defaults): the modulus times modulus_factor, every hinge plus hinge_offset_mm, prefold_compression_mm
// times prefold_factor. Throws ParamError for an unknown or out-of-range key, or an offset that leaves a
// hinge not positive or not thinner than the members (naming the cell).
FoldRowModel foldRowCalibrated(const FoldRowModel& nominal, const ParamValues& calibration);

}  // namespace metabench::sim
