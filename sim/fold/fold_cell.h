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
  std::vector<ParamSpec> worldParams() const override;
  std::shared_ptr<SpecimenModel> virtualSpecimen(const CellSpec& spec, const ParamValues& world,
                                                 std::uint64_t seed, std::int64_t specimen_id) const override;
};

// The nominal row model of a resolved fold-row spec. Throws ParamError.
FoldRowModel foldRowModelOf(const CellSpec& spec);

}  // namespace metabench::sim
