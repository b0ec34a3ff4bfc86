// The virtual printed mechanism, the similarity alignment and the mechanism cell type.
#include <cmath>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include <Eigen/LU>

#include "sim/cells/cell_type.h"
#include "sim/mechanism/align.h"
#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/mechanism_cell.h"
#include "sim/mechanism/slot.h"
#include "sim/mechanism/virtual_mechanism.h"

using namespace metabench::sim;
using namespace metabench::sim::mechanism;

namespace {

constexpr const char* kFourBar = "config/mechanisms/four_bar.json";

SlotOptions slot(int samples = 61) {
  SlotOptions o;
  o.samples = samples;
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

std::string readFile(const char* path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(MechanismDeviation, DrawsAreDeterministicPerSeedAndSpecimen) {
  const MechanismSpec spec = loadMechanism("config/mechanisms/door_latch.json");
  MechanismDeviation batch;
  batch.hinge_scatter_pct = 10;
  const auto a = scatterMechanismDeviation(batch, spec, 42, 7);
  const auto b = scatterMechanismDeviation(batch, spec, 42, 7);
  const auto c = scatterMechanismDeviation(batch, spec, 42, 8);
  const auto e = scatterMechanismDeviation(batch, spec, 43, 7);
  ASSERT_EQ(a.hinge_factor.size(), spec.cells.size());
  EXPECT_EQ(a.hinge_factor, b.hinge_factor);
  EXPECT_NE(a.hinge_factor, c.hinge_factor);
  EXPECT_NE(a.hinge_factor, e.hinge_factor);
  double lnSum2 = 0;
  for (double f : a.hinge_factor) {
    EXPECT_GT(f, std::exp(-0.3) - 1e-12);  // truncated at 3 sigma
    EXPECT_LT(f, std::exp(0.3) + 1e-12);
    lnSum2 += std::log(f) * std::log(f);
  }
  EXPECT_GT(lnSum2, 0);
  batch.hinge_scatter_pct = 0;
  for (double f : scatterMechanismDeviation(batch, spec, 42, 7).hinge_factor) EXPECT_EQ(f, 1.0);
  batch.hinge_scatter_pct = -1;
  EXPECT_THROW(scatterMechanismDeviation(batch, spec, 42, 7), MechanismError);
}

TEST(VirtualMechanism, MarkersSitAtTheTrackedVerticesWithTheirIds) {
  const MechanismSpec spec = loadMechanism(kFourBar);
  VirtualMechanism v(spec, slot(), exact(), 20);
  const SlotPrediction p = predictSlot(spec, slot());
  ASSERT_EQ(v.markers().size(), spec.track.size());
  for (std::size_t m = 0; m < spec.track.size(); ++m) {
    const SpecimenMarker mk = v.markers()[m];
    EXPECT_EQ(mk.id, 20 + static_cast<int>(m));
    const Eigen::Vector2d rest = p.axis.toBench(Eigen::Vector2d(spec.track[m].i, spec.track[m].j), 20);
    EXPECT_NEAR(mk.x_mm, rest.x(), 1e-9);
    EXPECT_NEAR(mk.y_mm, rest.y(), 1e-9);
  }
  const double d = 0.6 * p.stroke_mm;
  v.force(d, 1);
  const SlotSample at = interpolateSlot(p.forward, d);
  for (std::size_t m = 0; m < spec.track.size(); ++m) {
    // Both are linear between their samples, which the virtual print places 5 % further apart.
    EXPECT_NEAR(v.markers()[m].x_mm, at.tracked_mm[m].x(), 1e-3);
    EXPECT_NEAR(v.markers()[m].y_mm, at.tracked_mm[m].y(), 1e-3);
  }
  EXPECT_NEAR(v.force(d, 0), at.force_n, 1e-4 * std::abs(at.force_n));
  // Explicit ids, one per tracked vertex; a wrong count is refused.
  VirtualMechanism ids(spec, slot(11), exact(), 0, {5, 9, 3, 1});
  EXPECT_EQ(ids.markers()[1].id, 9);
  EXPECT_THROW(VirtualMechanism(spec, slot(11), exact(), 0, {5, 9}), MechanismError);
}

TEST(VirtualMechanism, CoversRideOnTheirCellAndChangeNothingElse) {
  const MechanismSpec plain = loadMechanism(kFourBar);
  const MechanismSpec flap = loadMechanism("config/mechanisms/four_bar_flap.json");
  MechanismDeviation d = exact();
  d.scale_factor = 1.02;
  VirtualMechanism a(plain, slot(31), d, 10), b(flap, slot(31), d, 10);
  EXPECT_TRUE(a.occluders().empty());
  ASSERT_EQ(b.occluders().size(), 1u);
  ASSERT_EQ(b.markers().size(), plain.track.size());  // the cover's corners carry no markers
  const SlotAxis axis = b.truePath().axis;
  auto expectPolygonAt = [&](const std::vector<std::pair<double, double>>& got, const Similarity& ride) {
    ASSERT_EQ(got.size(), flap.covers[0].polygon.size());
    for (std::size_t k = 0; k < got.size(); ++k) {
      const Eigen::Vector2d want = ride.apply(axis.toBench(flap.covers[0].polygon[k], 20 * 1.02));
      EXPECT_NEAR(got[k].first, want.x(), 1e-6) << k;
      EXPECT_NEAR(got[k].second, want.y(), 1e-6) << k;
    }
  };
  // At rest: the polygon as drawn, in the printed size.
  expectPolygonAt(b.occluders()[0].polygon_mm, Similarity{});
  // Moved: carried like the member's corners (the top member translates on a circle: no turn, no stretch).
  const double stroke = b.truePath().stroke_mm;
  a.force(0.8 * stroke, 1);
  b.force(0.8 * stroke, 1);
  const SlotSample at = interpolateSlot(b.truePath().forward, b.handleMm());
  const Eigen::Vector2d c0 = axis.toBench(Eigen::Vector2d(3, 2), 20 * 1.02);
  std::vector<Eigen::Vector2d> rest{c0, axis.toBench(Eigen::Vector2d(4, 2), 20 * 1.02),
                                    axis.toBench(Eigen::Vector2d(4, 3), 20 * 1.02),
                                    axis.toBench(Eigen::Vector2d(3, 3), 20 * 1.02)};
  std::vector<Eigen::Vector2d> now;
  for (std::size_t k = plain.track.size(); k < at.tracked_mm.size(); ++k) now.push_back(at.tracked_mm[k]);
  // (4,3) is tracked already: the cover uses it where it is; the other three follow the file's track.
  ASSERT_EQ(now.size(), 3u);
  const Similarity ride = alignSimilarity(rest, {now[0], now[1], at.tracked_mm[1], now[2]});
  EXPECT_NEAR(ride.scale, 1.0, 1e-6);
  EXPECT_NEAR(ride.angleRad(), 0.0, 1e-6);
  EXPECT_GT(ride.translation.norm(), 0.5 * 0.8 * stroke);
  expectPolygonAt(b.occluders()[0].polygon_mm, ride);
  // Markers, forces and the truth are those of the mechanism without the cover.
  for (std::size_t m = 0; m < plain.track.size(); ++m) {
    EXPECT_NEAR(a.markers()[m].x_mm, b.markers()[m].x_mm, 1e-9);
    EXPECT_NEAR(a.markers()[m].y_mm, b.markers()[m].y_mm, 1e-9);
  }
  EXPECT_NEAR(a.peekForce(0.5 * stroke, 1), b.peekForce(0.5 * stroke, 1), 1e-9);
  EXPECT_NEAR(a.truth().at("path_rms_mm"), b.truth().at("path_rms_mm"), 1e-9);
}

TEST(SlotDrive, TheCacheGivesTheSolvedDrive) {
  const MechanismSpec spec = loadMechanism(kFourBar);
  const SlotPrediction p = predictSlot(spec, slot(21));
  for (int pass = 0; pass < 2; ++pass) {
    const SlotPrediction c = predictSlotCached(spec, slot(21));
    ASSERT_EQ(c.forward.size(), p.forward.size());
    for (std::size_t k = 0; k < p.forward.size(); ++k) {
      EXPECT_EQ(c.forward[k].force_n, p.forward[k].force_n);
      EXPECT_EQ(c.forward[k].tracked_mm, p.forward[k].tracked_mm);
    }
  }
  // Any change of the input is another drive.
  SlotOptions other = slot(21);
  other.hinge_stiffness_nmm = 10;
  EXPECT_NEAR(predictSlotCached(spec, other).forward.back().force_n, 2 * p.forward.back().force_n,
              1e-6 * std::abs(p.forward.back().force_n));
}

TEST(VirtualMechanism, ScaleFactorScalesTheMarkerPaths) {
  const MechanismSpec spec = loadMechanism(kFourBar);
  MechanismDeviation big = exact();
  big.scale_factor = 1.05;
  VirtualMechanism v(spec, slot(), big);
  const SlotPrediction nominal = predictSlot(spec, slot());
  // At rest every marker is 1.05 times as far from the handle.
  for (std::size_t m = 0; m < spec.track.size(); ++m) {
    const Eigen::Vector2d rest =
        nominal.axis.toBench(Eigen::Vector2d(spec.track[m].i, spec.track[m].j), nominal.cell_size_mm);
    EXPECT_NEAR(v.markers()[m].x_mm, 1.05 * rest.x(), 1e-9);
    EXPECT_NEAR(v.markers()[m].y_mm, 1.05 * rest.y(), 1e-9);
  }
  // Driven by d, the print is where the nominal mechanism is at d / 1.05, scaled by 1.05.
  const double d = 0.5 * nominal.stroke_mm;
  v.force(d, 1);
  const SlotSample n = interpolateSlot(nominal.forward, d / 1.05);
  for (std::size_t m = 0; m < spec.track.size(); ++m) {
    EXPECT_NEAR(v.markers()[m].x_mm, 1.05 * n.tracked_mm[m].x(), 2e-3);
    EXPECT_NEAR(v.markers()[m].y_mm, 1.05 * n.tracked_mm[m].y(), 2e-3);
  }
  EXPECT_DOUBLE_EQ(v.truth().at("path_scale"), 1.05);
}

TEST(VirtualMechanism, ComplianceMakesTheHandleLagAndFrictionOpposesTheMotion) {
  const MechanismSpec spec = loadMechanism(kFourBar);
  MechanismDeviation soft = exact();
  soft.hinge_compliance_mm_per_n = 0.5;
  soft.friction_n = 0.1;
  VirtualMechanism v(spec, slot(), soft);
  const double d = 0.8 * v.nominalPath().stroke_mm;
  const double push = v.force(d, 2.0);
  const double s = v.handleMm();
  EXPECT_LT(s, d);
  const double mech = push - 0.1;
  ASSERT_GT(mech, 0.05);
  EXPECT_NEAR(s, d - 0.5 * mech, 1e-9) << "the handle lags the stage by F c";
  // The force at the handle is the print's force there, without compliance.
  const SlotSample at = interpolateSlot(v.truePath().forward, s);
  EXPECT_NEAR(mech, at.force_n, 1e-9);
  EXPECT_NEAR(v.force(d, -2.0), mech - 0.1, 1e-9);
  EXPECT_NEAR(v.force(d, 0.0), mech, 1e-9);
  EXPECT_EQ(v.force(-1, 1), 0) << "before contact the pin is not engaged";
  EXPECT_EQ(v.handleMm(), 0);
}

TEST(VirtualMechanism, PeekForceChangesNoState) {
  const MechanismSpec spec = loadMechanism(kFourBar);
  VirtualMechanism v(spec, slot(), MechanismDeviation{});
  const double d = 0.3 * v.nominalPath().stroke_mm;
  const double f = v.force(d, 1);
  const auto before = v.markers();
  const double peeked = v.peekForce(2 * d, 1);
  EXPECT_NE(peeked, f);
  EXPECT_EQ(v.handleMm(), v.handleAt(d));
  EXPECT_EQ(v.markers()[0].x_mm, before[0].x_mm);
  EXPECT_EQ(v.force(2 * d, 1), peeked);
  v.reset();
  EXPECT_EQ(v.handleMm(), 0);
}

TEST(VirtualMechanism, TruthComparesTheTruePathsWithThePrediction) {
  // A 3-DoF mechanism: where the handle is held along d only, the hinges decide the rest of the path (a
  // 1-DoF mechanism's path is kinematic and no hinge scatter could move it).
  const MechanismSpec spec = loadMechanism("config/mechanisms/fig4_8_2x2.json");
  VirtualMechanism same(spec, slot(), exact());
  const auto t0 = same.truth();
  EXPECT_LT(t0.at("path_rms_mm"), 1e-6);
  EXPECT_LT(t0.at("path_max_mm"), 1e-6);
  for (const GridVertex& g : spec.track) {
    const std::string key = "marker_" + std::to_string(g.i) + "_" + std::to_string(g.j) + "_rms_mm";
    ASSERT_TRUE(t0.count(key)) << key;
    EXPECT_LT(t0.at(key), 1e-6);
  }
  EXPECT_DOUBLE_EQ(t0.at("hinge_factor_1_1"), 1.0);
  // The largest force of a slow push over the stroke: the prediction's samples and the stroke's end.
  const SlotPrediction& n = same.nominalPath();
  double fmax = interpolateSlot(n.forward, n.stroke_mm).force_n;
  for (const auto& s : n.forward)
    if (s.s_mm <= n.stroke_mm) fmax = std::max(fmax, s.force_n);
  EXPECT_NEAR(t0.at("handle_force_max_n"), fmax, 1e-9);

  MechanismDeviation scattered = exact();
  scattered.hinge_scatter_pct = 40;
  const MechanismDeviation drawn = scatterMechanismDeviation(scattered, spec, 1, 2);
  VirtualMechanism print(spec, slot(), drawn);
  const auto t1 = print.truth();
  EXPECT_GT(t1.at("path_rms_mm"), 1e-3);
  EXPECT_GE(t1.at("path_max_mm"), t1.at("path_rms_mm"));
  EXPECT_NE(t1.at("handle_force_max_n"), t0.at("handle_force_max_n"));
  EXPECT_DOUBLE_EQ(t1.at("hinge_factor_1_0"), drawn.hinge_factor[1]);
}

TEST(Align, RecoversAKnownSimilarity) {
  std::vector<Eigen::Vector2d> from{{0, 0}, {3, 0}, {3, 1}, {-1, 2}, {0.5, -2}};
  const double a = 0.4;
  Eigen::Matrix2d r;
  r << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  std::vector<Eigen::Vector2d> to;
  for (const auto& p : from) to.push_back(1.3 * (r * p) + Eigen::Vector2d(5, -2));
  const Similarity t = alignSimilarity(from, to);
  EXPECT_NEAR(t.scale, 1.3, 1e-12);
  EXPECT_NEAR(t.angleRad(), a, 1e-12);
  EXPECT_NEAR((t.translation - Eigen::Vector2d(5, -2)).norm(), 0, 1e-12);
  EXPECT_LT(rms(t, from, to), 1e-12);
  EXPECT_GT(rms(from, to), 1);
  // A mirrored set is not mirrored back: the rotation stays proper and the fit is worse.
  std::vector<Eigen::Vector2d> mirrored;
  for (const auto& p : to) mirrored.push_back(Eigen::Vector2d(-p.x(), p.y()));
  const Similarity m = alignSimilarity(from, mirrored);
  EXPECT_NEAR(m.rotation.determinant(), 1, 1e-12);
  EXPECT_NEAR((m.rotation.transpose() * m.rotation - Eigen::Matrix2d::Identity()).norm(), 0, 1e-12);
  EXPECT_GT(rms(m, from, mirrored), 0.1);
  from.pop_back();
  EXPECT_THROW(alignSimilarity(from, mirrored), std::invalid_argument);
}

TEST(Align, ComparesPathsJointly) {
  const std::vector<std::vector<Eigen::Vector2d>> predicted{{{0, 0}, {1, 0}, {2, 0}},
                                                            {{0, 1}, {1, 1.5}, {2, 2}}};
  auto measured = predicted;
  for (auto& path : measured)
    for (auto& p : path) p = 2.0 * p + Eigen::Vector2d(1, 1);
  measured[1][2] += Eigen::Vector2d(0, 0.3);
  const PathComparison c = comparePaths(predicted, measured);
  EXPECT_NEAR(c.alignment.scale, 2, 0.1);
  ASSERT_EQ(c.marker_rms_mm.size(), 2u);
  EXPECT_LT(c.marker_rms_mm[0], c.marker_rms_mm[1]);
  EXPECT_GT(c.path_max_mm, c.path_rms_mm);
  EXPECT_THROW(comparePaths(predicted, {measured[0]}), std::invalid_argument);
}

TEST(MechanismType, ResolvesPredictsAndBuildsTheVirtualPrint) {
  const metabench::sim::CellType& t = cellType("mechanism");
  EXPECT_TRUE(t.needsDesign());
  EXPECT_EQ(t.methods(), std::vector<std::string>({"motion", "durability"}));
  CellSpec given{"mechanism", "", "", {{"cell_size_mm", 10}}, {}, readFile(kFourBar), {}};
  const CellSpec s = t.resolve(given);
  EXPECT_EQ(s.params.at("hinge_stiffness_nmm"), 5);
  EXPECT_EQ(s.params.at("direction_from_path"), 1);
  const MechanismSpec m = loadMechanism(kFourBar);
  const double extent = (m.path.back() - m.path.front()).dot((m.path[1] - m.path[0]).normalized());
  EXPECT_NEAR(t.strokeMm(s), 10 * extent, 1e-9);
  const CellPrediction p = t.predict(s, 0);
  EXPECT_NEAR(p.travel_mm, t.strokeMm(s), 1e-9);
  ASSERT_EQ(p.push.size(), 200u);
  EXPECT_EQ(p.back.size(), 200u);
  EXPECT_GT(p.push.back().f_n, p.push[p.push.size() / 2].f_n);
  auto v = t.virtualSpecimen(s, {{"mech_scale_factor", 1.02}}, 42, 3);
  EXPECT_DOUBLE_EQ(v->truth().at("path_scale"), 1.02);
  EXPECT_DOUBLE_EQ(v->truth().at("friction_n"), 0.02);
  EXPECT_EQ(v->markers().size(), m.track.size());
}

TEST(MechanismType, MarkerIdsAreListedPerTrackedVertexOrCountedFromTheBase) {
  const metabench::sim::CellType& t = cellType("mechanism");
  const MechanismSpec m = loadMechanism(kFourBar);
  const CellSpec based =
      t.resolve({"mechanism", "", "", {{"marker_id_base", 30}}, {}, readFile(kFourBar), {}});
  EXPECT_EQ(markerIdsOf(based, m), (std::vector<int>{30, 31, 32, 33}));
  const CellSpec listed =
      t.resolve({"mechanism", "", "", {}, {{"markers", {7, 3, 12, 40}}}, readFile(kFourBar), {}});
  EXPECT_EQ(markerIdsOf(listed, m), (std::vector<int>{7, 3, 12, 40}));
  EXPECT_EQ(t.virtualSpecimen(listed, {}, 1, 1)->markers()[2].id, 12);
  auto refused = [&](ParamValues params, ParamLists lists, const char* why) {
    try {
      t.resolve({"mechanism", "", "", params, lists, readFile(kFourBar), {}});
      ADD_FAILURE() << "accepted, expected: " << why;
    } catch (const ParamError& e) {
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << e.what();
    }
  };
  refused({}, {{"markers", {1, 2, 3}}}, "lists 3 marker ids for the file's 4 tracked vertices");
  refused({}, {{"markers", {1, 2, 3, 2}}}, "marker id 2 is given twice");
  refused({}, {{"markers", {1, 2.5, 3, 4}}}, "must be a whole marker id");
  refused({}, {{"markers", {1, 2, 3, 1000}}}, "out of range");
  refused({{"marker_id_base", 5}}, {{"markers", {1, 2, 3, 4}}}, "give one of them");
  refused({{"markers", 4}}, {}, "lists 1 marker ids");
}

TEST(MechanismType, RefusesBadFilesWithTheSimulatorsMessage) {
  const metabench::sim::CellType& t = cellType("mechanism");
  const std::string bad = R"({"cells": ["RS", "S"], "anchors": [[0, 0]], "handle": [1, 1]})";
  std::string simulator;
  try {
    parseMechanism(bad, "mechanism file");
  } catch (const MechanismError& e) {
    simulator = e.what();
  }
  ASSERT_FALSE(simulator.empty());
  try {
    t.resolve({"mechanism", "", "", {}, {}, bad, {}});
    FAIL() << "expected ParamError";
  } catch (const ParamError& e) {
    EXPECT_EQ(std::string(e.what()), simulator);
  }
  EXPECT_THROW(t.resolve({"mechanism", "", "", {}, {}, "", {}}), ParamError);
  // A stage axis the handle cannot move along (the four-bar's handle moves along x at rest).
  try {
    t.resolve({"mechanism", "", "", {{"direction_deg", 90}, {"stroke_mm", 2}}, {}, readFile(kFourBar), {}});
    FAIL() << "expected ParamError";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot move along the stage axis"), std::string::npos) << e.what();
  }
  EXPECT_THROW(t.resolve({"mechanism",
                          "",
                          "",
                          {{"direction_deg", 180}, {"direction_from_path", 1}},
                          {},
                          readFile(kFourBar),
                          {}}),
               ParamError);
  const CellSpec along =
      t.resolve({"mechanism", "", "", {{"direction_deg", 180}}, {}, readFile(kFourBar), {}});
  EXPECT_EQ(along.params.at("direction_from_path"), 0);
}

}  // namespace
