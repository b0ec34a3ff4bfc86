// Hinge fatigue of the virtual mechanism: which hinges wear and by how much per half-cycle, each print's
// hinge lives, a wearing print's falling force and growing lag with a bounded number of re-solves, the wear
// of a resumed run's print, and the [world] keys of the cell type.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <memory>
#include <sstream>

#include "sim/cells/cell_type.h"
#include "sim/mechanism/align.h"
#include "sim/mechanism/mechanism_wear.h"

using namespace metabench::sim;
using namespace metabench::sim::mechanism;

namespace {

constexpr const char* kFourBar = "config/mechanisms/four_bar.json";

SlotOptions slot() {
  SlotOptions o;
  o.cell_size_mm = 20;
  o.hinge_stiffness_nmm = 5;
  return o;
}

MechanismDeviation exact() {
  MechanismDeviation d;
  d.hinge_scatter_pct = 0;
  d.scale_factor = 1;
  d.hinge_compliance_mm_per_n = 0;
  d.friction_n = 0;
  return d;
}

MechanismFatigue law(double life, double scatter_pct = 0) {
  MechanismFatigue f;
  f.life_cycles = life;
  f.scatter_pct = scatter_pct;
  return f;
}

// The four-bar's angle drive, as WearingMechanism makes it (every vertex tracked).
SlotPrediction allVertices(const MechanismSpec& spec) {
  MechanismSpec all = spec;
  all.track = all.vertices();
  SlotOptions o = slot();
  o.return_stroke = false;
  o.samples = 41;
  return predictSlot(all, o);
}

// One full stroke of the stage from rest to `stroke_mm` and back in `steps` samples each way.
double driveCycle(WearingMechanism& m, double stroke_mm, int steps = 200) {
  double peak = 0;
  for (int k = 0; k <= 2 * steps; ++k) {
    const double d = k <= steps ? stroke_mm * k / steps : stroke_mm * (2 * steps - k) / steps;
    peak = std::max(peak, m.force(d, k <= steps ? 5.0 : -5.0));
  }
  return peak;
}

// The path error a tracker would see over one stroke: the true markers at each stage deflection against the
// nominal prediction at that deflection, after one joint similarity (as the motion method compares them).
double pathRms(WearingMechanism& m, double stroke_mm) {
  const auto& nominal = m.print().nominalPath().forward;
  std::vector<std::vector<Eigen::Vector2d>> predicted(4), measured(4);
  for (int k = 0; k <= 40; ++k) {
    const double d = stroke_mm * k / 40;
    m.force(d, 5.0);
    const SlotSample at = interpolateSlot(nominal, d);
    const auto markers = m.markers();
    for (std::size_t i = 0; i < markers.size(); ++i) {
      predicted[i].push_back(at.tracked_mm[i]);
      measured[i].push_back({markers[i].x_mm, markers[i].y_mm});
    }
  }
  for (int k = 40; k >= 0; --k) m.force(stroke_mm * k / 40, -5.0);
  return comparePaths(predicted, measured).path_rms_mm;
}

}  // namespace

TEST(HingeWear, ShearCellsWearByTheirAngleRangeAndRigidCellsDoNot) {
  const MechanismSpec spec = loadMechanism(kFourBar);
  const SlotPrediction drive = allVertices(spec);
  const double s_full = drive.stroke_mm;
  HingeWear wear(spec, drive, s_full, spec.stiffness, law(10));
  // Rows are listed top to bottom in the file: the shear row is row 1, cells 4..7.
  for (std::size_t c = 0; c < wear.cells(); ++c) EXPECT_EQ(wear.wears(c), c >= 4 && c < 8) << c;
  // The four hinges of a four-bar turn alike: each is at the reference amplitude over the full stroke.
  EXPECT_NEAR(wear.angleRange(5, 0, s_full), wear.referenceRad(), 1e-12);
  EXPECT_GT(wear.referenceRad(), 0.3);
  // One full stroke out and back is one cycle at the reference amplitude: 1/10 of a life.
  wear.addHalfCycle(0, s_full);
  wear.addHalfCycle(s_full, 0);
  EXPECT_NEAR(wear.damage(5), 0.1, 1e-12);
  EXPECT_EQ(wear.damage(0), 0);  // a rigid cell
  EXPECT_NEAR(wear.factor(5), 1 - 0.3 * 0.1, 1e-12);
  EXPECT_NEAR(wear.share(), 0.97, 1e-12);
  // Half the stroke turns the hinges through about half the angle range; a half-cycle counts the cube of
  // that ratio.
  HingeWear half(spec, drive, s_full, spec.stiffness, law(10));
  half.addHalfCycle(0, s_full / 2);
  const double ratio = half.angleRange(5, 0, s_full / 2) / half.referenceRad();
  EXPECT_GT(ratio, 0.3);
  EXPECT_LT(ratio, 0.7);
  EXPECT_NEAR(half.damage(5), 0.5 * std::pow(ratio, 3) / 10, 1e-12);
  // A life of full cycles cracks every hinge of the row: each keeps its cracked share.
  wear.addCycles(9.5, s_full);
  for (std::size_t c = 4; c < 8; ++c) {
    EXPECT_TRUE(wear.cracked(c)) << c;
    EXPECT_EQ(wear.factor(c), HingeWear::kCrackedFactor);
  }
  EXPECT_EQ(wear.crackedCount(), 4);
  EXPECT_NEAR(wear.share(), HingeWear::kCrackedFactor, 1e-12);
  wear.reset();
  EXPECT_EQ(wear.share(), 1);
}

TEST(HingeWear, LivesAreDrawnPerSeedSpecimenAndCell) {
  const MechanismSpec spec = loadMechanism(kFourBar);
  const auto a = scatterHingeLives(law(1000, 20), spec, 42, 7);
  const auto b = scatterHingeLives(law(1000, 20), spec, 42, 7);
  const auto c = scatterHingeLives(law(1000, 20), spec, 42, 8);
  ASSERT_EQ(a.life.size(), spec.cells.size());
  EXPECT_EQ(a.life, b.life);
  EXPECT_NE(a.life, c.life);
  for (double life : a.life) {
    EXPECT_GE(life, 1000 * std::exp(-0.6) - 1e-9);  // truncated at 3 sigma
    EXPECT_LE(life, 1000 * std::exp(0.6) + 1e-9);
  }
  EXPECT_NE(a.life[4], a.life[5]);  // every hinge its own
  for (double life : scatterHingeLives(law(1000, 0), spec, 42, 7).life) EXPECT_EQ(life, 1000);
  EXPECT_THROW(scatterHingeLives(law(1000, 150), spec, 1, 1), MechanismError);
  MechanismFatigue bad = law(1000);
  bad.stiffness_loss = 0.99;
  EXPECT_THROW(scatterHingeLives(bad, spec, 1, 1), MechanismError);
}

TEST(WearingMechanism, CyclingLowersTheForceGrowsThePathErrorAndReSolvesBoundedly) {
  const MechanismSpec spec = loadMechanism(kFourBar);
  MechanismDeviation d = exact();
  d.hinge_compliance_mm_per_n = 0.02;
  MechanismFatigue f = law(12);
  f.compliance_mm_per_n = 1.0;
  WearingMechanism m(spec, slot(), d, f);
  const double stroke = m.print().truePath().stroke_mm;
  const double rms_new = pathRms(m, stroke);
  const double peak_new = driveCycle(m, stroke);
  EXPECT_EQ(m.resolves(), 0);
  // The untouched print is the virtual mechanism as printed, exactly.
  VirtualMechanism plain(spec, slot(), d);
  EXPECT_DOUBLE_EQ(m.peekForce(0.7 * stroke, 1), plain.peekForce(0.7 * stroke, 1));
  double peak = peak_new;
  for (int cycle = 1; cycle < 20; ++cycle) peak = driveCycle(m, stroke);
  auto truth = m.truth();
  EXPECT_EQ(truth["hinges_cracked"], 4);  // twelve cycles at the reference amplitude crack all four
  EXPECT_NEAR(truth["hinge_share"], HingeWear::kCrackedFactor, 1e-9);
  // The four cracked hinges keep 3 % of the stiffness: the force has all but gone.
  EXPECT_LT(peak, 0.1 * peak_new);
  EXPECT_GT(truth["wear_compliance_mm_per_n"], 10.0);
  EXPECT_EQ(truth["hinge_compliance_mm_per_n"], 0.02);  // the print's own, apart from the wear
  EXPECT_EQ(truth["wear_resolve_failures"], 0);
  // φ fell from 1 to 0.03: at most 20 re-solves, however long it is cycled.
  EXPECT_GT(m.resolves(), 2);
  EXPECT_LE(m.resolves(), 20);
  const int resolves = m.resolves();
  for (int cycle = 0; cycle < 10; ++cycle) driveCycle(m, stroke);
  EXPECT_EQ(m.resolves(), resolves);
  // The worn hinges hold their pivots loosely: the handle lags the stage, which a tracker sees as path error.
  const double rms_worn = pathRms(m, stroke);
  EXPECT_GT(rms_worn, 3 * rms_new) << rms_new << " -> " << rms_worn;
  EXPECT_LT(m.print().handleAt(stroke), stroke - 0.1);
}

TEST(WearingMechanism, AResumedPrintHasTheWearOfTheCyclesItWentThrough) {
  const MechanismSpec spec = loadMechanism(kFourBar);
  const MechanismFatigue f = scatterHingeLives(law(40, 20), spec, 3, 9);
  WearingMechanism driven(spec, slot(), exact(), f);
  WearingMechanism resumed(spec, slot(), exact(), f);
  const double stroke = driven.print().truePath().stroke_mm;
  for (int cycle = 0; cycle < 10; ++cycle) driveCycle(driven, stroke);
  // The tenth return counts once the next push has left rest.
  for (int k = 0; k <= 10; ++k) driven.force(0.03 * stroke * k / 10, 5.0);
  resumed.wearCycles(10, stroke);
  // The same within the lag the driven print's wear added (its handle fell a little short of the stroke).
  for (std::size_t c = 0; c < spec.cells.size(); ++c) {
    EXPECT_NEAR(resumed.wear().damage(c), driven.wear().damage(c), 0.01 * driven.wear().damage(c) + 1e-12)
        << c;
    EXPECT_GE(resumed.wear().damage(c), driven.wear().damage(c)) << c;
  }
  EXPECT_GT(resumed.wear().damage(4), 0.1);
  EXPECT_EQ(resumed.resolves(), 1);  // solved once, at mount
  EXPECT_LT(resumed.peekForce(stroke, 0),
            0.99 * WearingMechanism(spec, slot(), exact(), f).peekForce(stroke, 0));
  // Mounting again is a fresh print.
  resumed.reset();
  EXPECT_EQ(resumed.wear().damage(4), 0);
  EXPECT_DOUBLE_EQ(resumed.peekForce(0.5 * stroke, 0),
                   WearingMechanism(spec, slot(), exact(), f).peekForce(0.5 * stroke, 0));
}

TEST(MechanismType, FatigueKeysAndAPrintThatWearsOnlyWithALife) {
  const metabench::sim::CellType& t = cellType("mechanism");
  const auto keys = t.worldParams();
  auto spec = [&](const char* name) -> const ParamSpec* {
    for (const auto& k : keys)
      if (k.name == name) return &k;
    return nullptr;
  };
  ASSERT_NE(spec("mech_fatigue_life_cycles"), nullptr);
  EXPECT_EQ(spec("mech_fatigue_life_cycles")->fallback, 50000);
  EXPECT_EQ(spec("mech_fatigue_exponent")->fallback, 3);
  EXPECT_EQ(spec("mech_fatigue_stiffness_loss")->max, 0.95);
  EXPECT_EQ(spec("mech_fatigue_compliance_mm_per_n")->fallback, 0.2);
  EXPECT_EQ(spec("mech_fatigue_scatter_pct")->fallback, 20);
  const auto methods = t.methods();
  EXPECT_NE(std::find(methods.begin(), methods.end(), "durability"), methods.end());
  EXPECT_FALSE(t.cycle().empty());

  CellSpec s;
  s.type = "mechanism";
  std::ifstream in(kFourBar);
  std::stringstream text;
  text << in.rdbuf();
  s.design = text.str();
  s = t.resolve(s);
  auto wearing = t.virtualSpecimen(s, {}, 1, 2);
  ASSERT_NE(dynamic_cast<WearingMechanism*>(wearing.get()), nullptr);
  EXPECT_EQ(wearing->truth().at("hinge_share"), 1);
  EXPECT_GT(wearing->truth().at("hinge_life_1_1"), 0);
  auto plain = t.virtualSpecimen(s, {{"mech_fatigue_life_cycles", 0}}, 1, 2);
  EXPECT_EQ(dynamic_cast<WearingMechanism*>(plain.get()), nullptr);
  EXPECT_EQ(plain->truth().count("hinge_share"), 0);
  // The same print either way until it wears.
  EXPECT_DOUBLE_EQ(wearing->peekForce(5, 1), plain->peekForce(5, 1));
}
