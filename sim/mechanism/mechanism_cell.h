// The printed mechanism as a cell type (sim/cells/cell_type.h): the file in CellSpec::design, driven through
// a pin in a slot by the stage.
#pragma once

#include "sim/cells/cell_type.h"
#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/slot.h"
#include "sim/mechanism/slot_calibration.h"

namespace metabench::sim {

// Parameters (all scalar): cell_size_mm (0.5..500, 20), hinge_stiffness_nmm (1e-4..1e4, 5: N·mm per rad²
// per unit of the file's stiffness), stroke_mm (0..10000, 0 = the path's extent along the stage axis),
// direction_deg (-360..360, 0; the stage axis in the file's frame, counter-clockwise from +x) and
// direction_from_path (0/1, 1: the axis is the direction of the path's start and direction_deg is ignored;
// giving direction_deg alone sets it to 0, giving both with direction_from_path=1 is an error),
// marker_id_base (0..999, 0; tracked vertex k carries marker base + k). List: markers (ids 0..999, one per
// tracked vertex in track order, whole and distinct; not with marker_id_base).
class MechanismType final : public CellType {
 public:
  std::string name() const override { return "mechanism"; }
  std::string summary() const override {
    return "printed rigid/shear-cell mechanism, its handle driven along the stage axis through a pin in a "
           "slot";
  }
  std::vector<std::string> models() const override { return {"slot-drive"}; }
  std::vector<ParamSpec> params(const std::string& model, const std::string& material) const override;
  std::vector<ListParamSpec> listParams() const override;
  bool needsDesign() const override { return true; }
  std::vector<std::string> methods() const override { return {"motion", "durability"}; }
  std::string cycle() const override {
    return "the handle driven from rest through its stroke and back to rest";
  }
  // Parses the design (MechanismError -> ParamError with the simulator's message), fills the defaults and
  // checks the stage axis (a direction the handle cannot move along, a path without direction or advance).
  CellSpec resolve(CellSpec given) const override;
  // push: the handle force over the stage deflection d (mm) from 0 to travel_mm (<= 0: the stroke), back:
  // the return. Nominal: the slot solve's force at s = d; with a calibration (CellSpec::calibration, see
  // slotCalibrationParams()): the CalibratedSlot's gauge force, friction against each direction.
  CellPrediction predict(const CellSpec& spec, double travel_mm) const override;
  double strokeMm(const CellSpec& spec) const override;
  // hinge_stiffness_factor, scale_factor, compliance_mm_per_n, friction_n (sim/mechanism/slot_calibration.h).
  std::vector<ParamSpec> calibrationParams(const std::string& model) const override;
  int modelVersion(const std::string& model) const override { return mechanism::kSlotDriveModelVersion; }
  // mech_hinge_scatter_pct (0..100, 10), mech_hinge_stiffness_factor (0.1..10, 1), mech_scale_factor
  // (0.5..2, 1.01), mech_hinge_compliance_mm_per_n (0..1, 0.02), mech_friction_n (0..10, 0.02); hinge fatigue
  // (sim/mechanism/mechanism_wear.h): mech_fatigue_life_cycles (0..1e12, 50000; 0 = none),
  // mech_fatigue_exponent (1..20, 3), mech_fatigue_stiffness_loss (0..0.95, 0.3),
  // mech_fatigue_compliance_mm_per_n (0..10, 0.2), mech_fatigue_scatter_pct (0..100, 20).
  std::vector<ParamSpec> worldParams() const override;
  // A VirtualMechanism, or a WearingMechanism where mech_fatigue_life_cycles > 0.
  std::shared_ptr<SpecimenModel> virtualSpecimen(const CellSpec& spec, const ParamValues& world,
                                                 std::uint64_t seed, std::int64_t specimen_id) const override;
};

// The mechanism of a specimen's design; ParamError with the simulator's message for a bad file.
mechanism::MechanismSpec mechanismOf(const CellSpec& spec);
// The marker id on each tracked vertex of a resolved spec (markers, else marker_id_base + k).
std::vector<int> markerIdsOf(const CellSpec& spec, const mechanism::MechanismSpec& mechanism);
// The slot drive options of a resolved spec (samples: the default of SlotOptions).
mechanism::SlotOptions slotOptionsOf(const CellSpec& spec);
// The nominal forward table a CalibratedSlot of a resolved spec needs over a stage stroke of `stroke_mm`
// (calibrationTableOptions; solved through predictSlotCached). Throws ParamError with the simulator's
// message.
mechanism::SlotPrediction calibrationTableOf(const CellSpec& spec, double stroke_mm);
// The calibrated drive of a resolved spec: its CellSpec::calibration (missing values: the identity) over
// calibrationTableOf(spec, stroke_mm). Throws ParamError.
mechanism::CalibratedSlot calibratedSlotOf(const CellSpec& spec, double stroke_mm);

}  // namespace metabench::sim
