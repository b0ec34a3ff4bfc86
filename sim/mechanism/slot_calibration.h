// The slot-drive predictor with a calibration: effective corrections of an as-printed mechanism (hinge
// stiffness, printed scale, series compliance at the pin, pin friction) applied to the nominal drive, without
// solving again (README.md, "Calibration").
#pragma once

#include <vector>

#include <Eigen/Core>

#include "sim/mechanism/slot.h"
#include "sim/params.h"

namespace metabench::sim::mechanism {

// The version of the slot-drive predictor behind the calibration parameters (CellType::modelVersion).
inline constexpr int kSlotDriveModelVersion = 1;

// The calibration parameters, each defaulting to the value that leaves the nominal prediction unchanged:
// hinge_stiffness_factor (printed / nominal k of every hinge, 0.2..5, 1), scale_factor (printed / nominal
// cell size, 0.9..1.1, 1), compliance_mm_per_n (pin -> handle, 0..2, 0), friction_n (pin friction along the
// stage axis, 0..5, 0).
std::vector<ParamSpec> slotCalibrationParams();

struct SlotCalibration {
  double hinge_stiffness_factor = 1;
  double scale_factor = 1;
  double compliance_mm_per_n = 0;
  double friction_n = 0;
};

// `values` (names of slotCalibrationParams(); missing ones take their defaults). Throws ParamError for an
// unknown name or a value out of range.
SlotCalibration slotCalibrationOf(const ParamValues& values);

// How far beyond the stroke the nominal table of a CalibratedSlot must reach: the handle of a print smaller
// than drawn (scale_factor down to 0.9) goes further in cell lengths for the same stage travel.
inline constexpr double kCalibrationTableMargin = 1.15;

// `slot` for the nominal table a CalibratedSlot needs over a stage stroke of `stroke_mm`: forward only, the
// axis of `axis`, the stroke times kCalibrationTableMargin.
SlotOptions calibrationTableOptions(const SlotOptions& slot, const SlotAxis& axis, double stroke_mm);

// The calibrated drive over the nominal one. With scale factor g the printed cells are g times the drawn
// ones: at handle travel s the mechanism is where the drawn one is at s / g, its vertices g times as far
// from the handle's rest, and its force F(s) = k_factor · F_nom(s / g) / g (the energy scales with the hinge
// stiffness, the force is its derivative over a travel g times as long). The handle lags the stage through
// the compliance c: s + c · F(s) = d (the virtual mechanism's relation); the gauge reads F(s) + friction ·
// direction. At d <= 0 the pin is not engaged (force 0, s = 0). Beyond the table's converged samples F and
// the positions are held at the last one.
class CalibratedSlot {
 public:
  // `nominal`: a forward drive of the nominal mechanism from 0 (calibrationTableOptions). Throws
  // MechanismError when it has no converged sample.
  CalibratedSlot(const SlotPrediction& nominal, const SlotCalibration& calibration);

  // The handle travel s (mm) at stage deflection d.
  double handleAt(double d_mm) const;
  // The mechanism's force at handle travel s (N, positive against increasing s), without friction.
  double mechanismForce(double s_mm) const;
  // What the gauge reads at stage deflection d moving in `direction` (+1 push, -1 return, 0 standing).
  double gaugeForce(double d_mm, int direction) const;
  // The tracked vertices at stage deflection d (bench frame, mm; the nominal table's track order).
  std::vector<Eigen::Vector2d> trackedAt(double d_mm) const;
  const SlotCalibration& calibration() const { return c_; }

 private:
  double nominalForce(double u_mm) const;  // F_nom at nominal travel u, from the table
  std::size_t segment(double u_mm) const;

  SlotCalibration c_;
  std::vector<double> u_, f_;                          // converged samples: nominal travel, force
  std::vector<std::vector<Eigen::Vector2d>> tracked_;  // [sample][vertex]
};

}  // namespace metabench::sim::mechanism
