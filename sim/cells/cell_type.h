// Cell types: what a kind of printed cell declares so that the daemon and the CLI can register, predict and
// simulate it without knowing it — its parameters (name, unit in the name, range, default), the list
// parameters it has one value of per element, its predictor, its virtual specimen for the simulated bench,
// the test methods that apply and, where it has one, its cycle.
//
// Adding a cell type is one folder (the model, its virtual specimen and a CellType) and one line in
// sim/cells/registry.cpp.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "sim/params.h"
#include "sim/specimen_model.h"

namespace metabench::sim {

// A specimen as the simulator sees it. `params` and `lists` are what was given; CellType::resolve() fills in
// the defaults and checks them.
struct CellSpec {
  std::string type;      // "bistable_spring", "fold_row"
  std::string model;     // the type's simulator model ("bit-cell"); empty: the type's default
  std::string material;  // free text for springs; the material table's name for fold rows
  ParamValues params;
  ParamLists lists;
  // A design document the type needs beyond numbers (a mechanism's JSON file, stored with the specimen);
  // empty for types without one.
  std::string design;
  // The calibration the predictor applies: values of the type's calibrationParams() (missing ones take their
  // identity defaults). Empty: the nominal model.
  ParamValues calibration;
};

// A list parameter: one value per element (a fold row's hinge thickness per cell), all in [min, max].
struct ListParamSpec {
  std::string name;  // with its unit, like ParamSpec
  double min;
  double max;
  std::string help;
};

// A point of a predicted curve: deflection or compression from contact (mm), force the stage pushes with (N).
struct PredictedPoint {
  double d_mm;
  double f_n;
};

// An event the predictor places on the curve (a fold: which cell, at which force and compression).
struct PredictedEvent {
  std::string kind;  // "fold"
  int element;       // the cell, 0-based from the left
  double force_n;
  double d_mm;
};

// The nominal specimen pushed from contact to `travel_mm` and back, in the order travelled.
struct CellPrediction {
  std::vector<PredictedPoint> push;
  std::vector<PredictedPoint> back;  // empty for cells that do not return (a folded row stays folded)
  std::vector<PredictedEvent> events;
  double travel_mm = 0;
};

class CellType {
 public:
  virtual ~CellType() = default;
  virtual std::string name() const = 0;
  virtual std::string summary() const = 0;
  // The simulator models of this type; the first is the default.
  virtual std::vector<std::string> models() const = 0;
  // The materials it knows by name (empty: material is free text, recorded only).
  virtual std::vector<std::string> materials() const { return {}; }
  // Scalar parameters for `model` ("" = default) and `material` (defaults may depend on it). Throws
  // ParamError for an unknown model or material.
  virtual std::vector<ParamSpec> params(const std::string& model, const std::string& material) const = 0;
  virtual std::vector<ListParamSpec> listParams() const { return {}; }
  // Whether a specimen of this type carries a design document (CellSpec::design), and what it is.
  virtual bool needsDesign() const { return false; }
  // The test methods that apply to it, the first the usual one.
  virtual std::vector<std::string> methods() const = 0;
  // What one cycle of a cycling test does with it; empty when the cell cannot be cycled (it does not return
  // to its start by itself).
  virtual std::string cycle() const { return {}; }

  // `given` with the model and material defaulted, the defaults filled in and everything checked: ranges,
  // list lengths, and the combinations only the model can judge. Throws ParamError naming the key.
  virtual CellSpec resolve(CellSpec given) const = 0;
  // The predictor: the nominal specimen's curve from contact to travel_mm (<= 0: the type's full stroke) and,
  // where it returns, back. `spec` resolved. Throws ParamError.
  virtual CellPrediction predict(const CellSpec& spec, double travel_mm) const = 0;
  // The longest stroke from contact the type's test needs (the predictor's full stroke).
  virtual double strokeMm(const CellSpec& spec) const = 0;

  // What a calibration of `model` ("" = default) fits: effective corrections of the as-printed part (a
  // modulus factor, a loss factor, ...), each defaulting to the value that leaves the nominal prediction
  // unchanged. predict() applies CellSpec::calibration through them. Empty: the type cannot be calibrated.
  virtual std::vector<ParamSpec> calibrationParams(const std::string& model) const { return {}; }
  // The version of the predictor behind calibrationParams(); a calibration records it, and one fitted for
  // another version is not applied (its numbers mean something else).
  virtual int modelVersion(const std::string& model) const { return 1; }

  // The [world] keys that shape this type's virtual prints (batch deviations), with their defaults.
  virtual std::vector<ParamSpec> worldParams() const = 0;
  // The virtual print of `spec` (resolved) on the simulated bench: `world` holds worldParams() values
  // (missing ones take their defaults), `seed` and `specimen_id` draw this print's own scatter
  // deterministically. Throws ParamError.
  virtual std::shared_ptr<SpecimenModel> virtualSpecimen(const CellSpec& spec, const ParamValues& world,
                                                         std::uint64_t seed,
                                                         std::int64_t specimen_id) const = 0;
};

// Every cell type, in registry order.
const std::vector<const CellType*>& cellTypes();
// nullptr for an unknown name.
const CellType* findCellType(const std::string& name);
// The type, or ParamError "unknown cell type 'X' (known: ...)".
const CellType& cellType(const std::string& name);
// Names, comma-separated, for messages.
std::string cellTypeNames();

// `key` of `world`, else its default in `specs` (a type's worldParams()); ParamError for a key not in specs.
double worldValue(const std::vector<ParamSpec>& specs, const ParamValues& world, const std::string& key);

// `calibration` overlaid on the defaults of `type`'s calibrationParams(model); ParamError naming an unknown
// or out-of-range key.
ParamValues resolveCalibration(const CellType& type, const std::string& model,
                               const ParamValues& calibration);

// Checks `lists` against `specs`: every key known, at least one value each, each value finite and in range.
// Throws ParamError naming the key and the element ("hinge_thickness_mm[2] = -0.1 ...").
void checkLists(const std::vector<ListParamSpec>& specs, const ParamLists& lists);

}  // namespace metabench::sim
