// The calibrated slot drive: the identity is the nominal drive, and a calibration equal to a virtual print's
// batch deviation (no hinge scatter) predicts that print's gauge force and marker positions.
#include <cmath>

#include <gtest/gtest.h>

#include "sim/cells/cell_type.h"
#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/mechanism_cell.h"
#include "sim/mechanism/slot.h"
#include "sim/mechanism/slot_calibration.h"
#include "sim/mechanism/virtual_mechanism.h"

using namespace metabench::sim;
using namespace metabench::sim::mechanism;

namespace {

constexpr const char* kFourBar = "config/mechanisms/four_bar.json";

SlotOptions slot() {
  SlotOptions o;
  o.samples = 201;
  o.cell_size_mm = 20;
  o.hinge_stiffness_nmm = 5;
  return o;
}

SlotPrediction table(const MechanismSpec& m, double stroke_mm) {
  return predictSlotCached(m, calibrationTableOptions(slot(), slotAxis(m, slot()), stroke_mm));
}

}  // namespace

TEST(SlotCalibration, IdentityIsTheNominalDrive) {
  const MechanismSpec m = loadMechanism(kFourBar);
  const SlotPrediction nominal = predictSlotCached(m, slot());
  const CalibratedSlot drive(table(m, nominal.stroke_mm), SlotCalibration{});
  for (std::size_t k = 1; k < nominal.forward.size(); k += 20) {
    const auto& s = nominal.forward[k];
    EXPECT_DOUBLE_EQ(drive.handleAt(s.s_mm), s.s_mm);
    EXPECT_NEAR(drive.gaugeForce(s.s_mm, +1), s.force_n, 2e-3 * std::abs(s.force_n) + 1e-6);
    const auto at = drive.trackedAt(s.s_mm);
    for (std::size_t v = 0; v < at.size(); ++v) EXPECT_NEAR((at[v] - s.tracked_mm[v]).norm(), 0, 2e-3);
  }
  EXPECT_EQ(drive.gaugeForce(0, +1), 0);
  EXPECT_EQ(drive.gaugeForce(-1, -1), 0);
}

TEST(SlotCalibration, TheBatchDeviationPredictsTheVirtualPrint) {
  const MechanismSpec m = loadMechanism(kFourBar);
  MechanismDeviation dev;
  dev.hinge_scatter_pct = 0;
  dev.hinge_stiffness_factor = 1.3;
  dev.scale_factor = 1.04;
  dev.hinge_compliance_mm_per_n = 0.3;
  dev.friction_n = 0.06;
  VirtualMechanism print(m, slot(), scatterMechanismDeviation(dev, m, 1, 1));
  const double stroke = print.truePath().stroke_mm;
  SlotCalibration c;
  c.hinge_stiffness_factor = 1.3;
  c.scale_factor = 1.04;
  c.compliance_mm_per_n = 0.3;
  c.friction_n = 0.06;
  const CalibratedSlot drive(table(m, stroke), c);
  for (double d = 0.25; d <= stroke; d += 0.5) {
    for (int dir : {+1, -1}) {
      const double f = print.force(d, dir);
      EXPECT_NEAR(drive.gaugeForce(d, dir), f, 2e-3 * std::abs(f) + 1e-4) << "d " << d << " dir " << dir;
      EXPECT_NEAR(drive.handleAt(d), print.handleMm(), 1e-3) << "d " << d;
      // s + c F(s) = d
      const double s = drive.handleAt(d);
      EXPECT_NEAR(s + c.compliance_mm_per_n * drive.mechanismForce(s), d, 1e-9);
      const auto seen = print.markers();
      const auto at = drive.trackedAt(d);
      ASSERT_EQ(seen.size(), at.size());
      for (std::size_t v = 0; v < at.size(); ++v) {
        EXPECT_NEAR(at[v].x(), seen[v].x_mm, 5e-3) << "d " << d << " vertex " << v;
        EXPECT_NEAR(at[v].y(), seen[v].y_mm, 5e-3) << "d " << d << " vertex " << v;
      }
    }
  }
}

TEST(SlotCalibration, ParametersAreChecked) {
  EXPECT_THROW(slotCalibrationOf({{"scale_factor", 1.5}}), ParamError);
  EXPECT_THROW(slotCalibrationOf({{"stiffness", 1.0}}), ParamError);
  EXPECT_EQ(slotCalibrationOf({}).hinge_stiffness_factor, 1);
  const MechanismType type;
  EXPECT_EQ(type.calibrationParams("").size(), 4u);
  EXPECT_THROW(type.calibrationParams("other"), ParamError);
}
