// The virtual fold row: per-print hinge scatter, the hidden truth against the row's own compression through
// force(), the relaxation after a snap, memory on release, peek and reset, the markers on the cells, the
// World's specimen markers, and the [world] keys.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <memory>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include "config/section.h"
#include "daemon/bench.h"
#include "sim/clock.h"
#include "sim/fold/virtual_fold_row.h"
#include "sim/world.h"

using namespace metabench;

namespace {

const std::vector<double> kThesisHinges = {0.6, 0.8, 0.4, 1.0};

sim::ParamLists hinges(const std::vector<double>& h) {
  return {{sim::kHingeThicknessKey, h}};
}

// A print of `nominal` hinges with the default batch deviation, scattered for (seed, id).
sim::VirtualFoldRow print(const std::vector<double>& nominal, std::uint64_t seed = 42, std::int64_t id = 1,
                          sim::FoldRowDeviation batch = {}, int marker_base = 10) {
  return sim::VirtualFoldRow(sim::kDefaultFoldMaterial, {}, hinges(nominal),
                             sim::scatterFoldRowDeviation(batch, nominal, seed, id), marker_base);
}

std::vector<double> printedHinges(const sim::VirtualFoldRow& row) {
  const auto t = row.truth();
  std::vector<double> out;
  for (std::size_t i = 0; i < row.printedModel().cellCount(); ++i)
    out.push_back(t.at("hinge_" + std::to_string(i) + "_mm"));
  return out;
}

struct Drop {
  double peak_n;       // the last force before the drop
  double position_mm;  // the deflection of that reading
};

// Compresses from 0 to `to_mm` at `speed_mm_s`, a reading every `dt_s` with the time set, and returns the
// drops (a reading more than 5 % below the one before).
std::vector<Drop> compress(sim::VirtualFoldRow& row, double to_mm, double speed_mm_s, double dt_s = 1e-3,
                           double t0_s = 0) {
  std::vector<Drop> drops;
  double last_n = 0, last_mm = 0;
  for (long i = 1;; ++i) {
    const double t = t0_s + i * dt_s, d = speed_mm_s * i * dt_s;
    if (d > to_mm) break;
    row.setTime(t);
    const double f = row.force(d, speed_mm_s);
    if (f < 0.95 * last_n) drops.push_back({last_n, last_mm});
    last_n = f;
    last_mm = d;
  }
  return drops;
}

}  // namespace

TEST(VirtualFoldRow, EachPrintHasItsOwnHingesDrawnFromSeedAndSpecimen) {
  const std::vector<double> nominal(6, 0.6);
  sim::FoldRowDeviation batch;
  const auto a = sim::scatterFoldRowDeviation(batch, nominal, 42, 7);
  EXPECT_EQ(a.hinge_error_mm, sim::scatterFoldRowDeviation(batch, nominal, 42, 7).hinge_error_mm);
  EXPECT_NE(a.hinge_error_mm, sim::scatterFoldRowDeviation(batch, nominal, 42, 8).hinge_error_mm);
  EXPECT_NE(a.hinge_error_mm, sim::scatterFoldRowDeviation(batch, nominal, 43, 7).hinge_error_mm);
  ASSERT_EQ(a.hinge_error_mm.size(), nominal.size());
  // Every cell its own draw, and a cell's draw does not depend on how long the row is.
  for (std::size_t i = 1; i < nominal.size(); ++i) EXPECT_NE(a.hinge_error_mm[i], a.hinge_error_mm[0]);
  const auto shorter = sim::scatterFoldRowDeviation(batch, std::vector<double>(3, 0.6), 42, 7);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(shorter.hinge_error_mm[i], a.hinge_error_mm[i]);
  // The print's truth carries them.
  const auto row = print(nominal, 42, 7);
  for (std::size_t i = 0; i < nominal.size(); ++i)
    EXPECT_DOUBLE_EQ(printedHinges(row)[i], 0.6 + a.hinge_error_mm[i]);

  // Over many cells: mean 0, standard deviation hinge_scatter_mm, nothing beyond 3 of them.
  double s = 0, ss = 0;
  int n = 0;
  for (std::int64_t id = 1; id <= 500; ++id) {
    for (double e : sim::scatterFoldRowDeviation(batch, nominal, 42, id).hinge_error_mm) {
      EXPECT_LE(std::abs(e), 3 * batch.hinge_scatter_mm + 1e-12);
      s += e, ss += e * e, ++n;
    }
  }
  const double mean = s / n, sd = std::sqrt(ss / n - mean * mean);
  EXPECT_NEAR(mean, 0, 0.002);
  EXPECT_NEAR(sd, batch.hinge_scatter_mm, 0.05 * batch.hinge_scatter_mm);

  // No scatter: the hinges print as drawn. A large scatter on a thin hinge keeps it at half its thickness.
  batch.hinge_scatter_mm = 0;
  for (double e : sim::scatterFoldRowDeviation(batch, nominal, 42, 7).hinge_error_mm) EXPECT_EQ(e, 0);
  batch.hinge_scatter_mm = 0.5;
  double least = 1;
  for (std::int64_t id = 1; id <= 50; ++id) {
    for (double e : sim::scatterFoldRowDeviation(batch, {0.2, 0.2, 0.2}, 42, id).hinge_error_mm)
      least = std::min(least, 0.2 + e);
  }
  EXPECT_DOUBLE_EQ(least, 0.1);
  batch.hinge_scatter_mm = -0.01;
  EXPECT_THROW(sim::scatterFoldRowDeviation(batch, nominal, 42, 7), sim::ParamError);
}

TEST(VirtualFoldRow, RefusesBadDeviationsNamingTheField) {
  auto message = [](sim::FoldRowDeviation d, const std::vector<double>& h = kThesisHinges) -> std::string {
    try {
      sim::VirtualFoldRow row(sim::kDefaultFoldMaterial, {}, hinges(h), d);
    } catch (const sim::ParamError& e) {
      return e.what();
    }
    return "";
  };
  sim::FoldRowDeviation d;
  d.relaxation_fraction = 1;
  EXPECT_NE(message(d).find("relaxation_fraction"), std::string::npos);
  d = {};
  d.relaxation_s = 0;
  EXPECT_NE(message(d).find("relaxation_s"), std::string::npos);
  d = {};
  d.modulus_factor = -1;
  EXPECT_NE(message(d).find("modulus_factor"), std::string::npos);
  d = {};
  d.hinge_error_mm = {0.01, 0.02};
  EXPECT_NE(message(d).find("hinge_error_mm"), std::string::npos);
  // A hinge printed as thick as the members is refused by the model, as printed.
  d = {};
  d.hinge_error_mm = {0, 0, 0, 0.6};
  const std::string thick = message(d);
  EXPECT_NE(thick.find("as-printed"), std::string::npos) << thick;
  EXPECT_NE(thick.find("cell 3"), std::string::npos) << thick;
}

// The truth is the as-printed model's: its modulus, and folds in the order of the printed hinges, which with
// equal nominal hinges only the scatter decides.
TEST(VirtualFoldRow, TruthFoldsInTheOrderOfThePrintedHinges) {
  const std::vector<double> nominal(5, 0.6);
  std::vector<std::vector<double>> orders;
  for (std::int64_t id = 1; id <= 6; ++id) {
    const auto row = print(nominal, 42, id);
    const auto t = row.truth();
    EXPECT_DOUBLE_EQ(t.at("modulus_mpa"), sim::foldMaterial(sim::kDefaultFoldMaterial).youngs_modulus_mpa *
                                              row.deviation().modulus_factor);
    const auto h = printedHinges(row);
    std::vector<std::size_t> by_hinge(h.size());
    std::iota(by_hinge.begin(), by_hinge.end(), 0);
    std::stable_sort(by_hinge.begin(), by_hinge.end(), [&](auto a, auto b) { return h[a] < h[b]; });
    ASSERT_EQ(t.at("fold_count"), static_cast<double>(h.size()));
    std::vector<double> order;
    double last_force = 0;
    for (std::size_t k = 1; k <= h.size(); ++k) {
      const std::string key = "fold_" + std::to_string(k) + "_";
      EXPECT_EQ(t.at(key + "cell"), static_cast<double>(by_hinge[k - 1])) << "id " << id << " fold " << k;
      // Each fold force is the printed law at that cell's hinge, and they rise.
      EXPECT_DOUBLE_EQ(t.at(key + "force_n"), row.printedModel().foldForceN(by_hinge[k - 1]));
      EXPECT_GT(t.at(key + "force_n"), last_force);
      last_force = t.at(key + "force_n");
      order.push_back(t.at(key + "cell"));
    }
    orders.push_back(order);
    // Cells in series: the row is softer than its softest cell.
    double softest = 1e300;
    for (std::size_t i = 0; i < h.size(); ++i)
      softest = std::min(softest, row.printedModel().prefoldStiffnessNPerMm(i));
    EXPECT_LT(t.at("stiffness_n_per_mm"), softest);
  }
  EXPECT_NE(std::count(orders.begin(), orders.end(), orders.front()), static_cast<long>(orders.size()))
      << "the scatter never changed the order";
}

// A compression through force() at constant speed drops where the truth says it folds, at the truth's forces.
TEST(VirtualFoldRow, CompressionAtConstantSpeedDropsAtTheTruthsFolds) {
  for (double speed : {0.5, 2.0}) {
    auto row = print(kThesisHinges);
    const auto t = row.truth();
    const auto drops = compress(row, row.printedModel().rowMaxCompressionMm(), speed);
    ASSERT_EQ(drops.size(), static_cast<std::size_t>(t.at("fold_count"))) << speed << " mm/s";
    for (std::size_t k = 0; k < drops.size(); ++k) {
      const std::string key = "fold_" + std::to_string(k + 1) + "_";
      EXPECT_NEAR(drops[k].peak_n, t.at(key + "force_n"), 0.01 * t.at(key + "force_n")) << speed << " " << k;
      EXPECT_NEAR(drops[k].position_mm, t.at(key + "position_mm"), 2e-3 * speed + 1e-9) << speed << " " << k;
    }
    EXPECT_EQ(row.truth().at("folded_count"), t.at("fold_count"));
    // The slope before the first fold is the truth's stiffness.
    auto fresh = print(kThesisHinges);
    const double d = 0.2 * t.at("fold_1_position_mm");
    EXPECT_NEAR(fresh.force(d, 0) / d, t.at("stiffness_n_per_mm"), 1e-6 * t.at("stiffness_n_per_mm"));
  }
}

// Held after a snap, the force relaxes by relaxation_fraction of its post-snap value, with the time constant.
TEST(VirtualFoldRow, HeldAfterASnapTheForceRelaxesWithTheTimeConstant) {
  sim::FoldRowDeviation batch;
  batch.viscous_n_s_per_mm = 0;  // a held row: the viscous part is 0 anyway
  auto row = print(kThesisHinges, 42, 1, batch);
  const double phi = row.deviation().relaxation_fraction, tau = row.deviation().relaxation_s;
  const double fold_mm = row.truth().at("fold_1_position_mm");
  // Up to just before the first fold with time running, then one step over it.
  row.setTime(0);
  row.force(0.99 * fold_mm, 0);
  row.setTime(0.01);
  const double after = row.force(fold_mm + 1e-3, 0);
  ASSERT_EQ(row.truth().at("folded_count"), 1);
  const double elastic = row.elasticForceN();
  EXPECT_NEAR(after, elastic / (1 - phi), 1e-9 * after);
  double t = 0.01;
  std::vector<double> f;
  for (double dt : {tau, tau, 8 * tau}) {
    t += dt;
    row.setTime(t);
    f.push_back(row.force(fold_mm + 1e-3, 0));
  }
  const double relaxed = f.back();
  EXPECT_NEAR((after - relaxed) / after, phi, 1e-3 * phi);
  EXPECT_NEAR((f[0] - relaxed) / (after - relaxed), std::exp(-1.0), 2e-3);
  EXPECT_NEAR((f[1] - relaxed) / (after - relaxed), std::exp(-2.0), 2e-3);
  // Without time (setTime never called) nothing relaxes.
  auto timeless = print(kThesisHinges, 42, 1, batch);
  timeless.force(0.99 * fold_mm, 0);
  const double a = timeless.force(fold_mm + 1e-3, 0);
  EXPECT_EQ(timeless.force(fold_mm + 1e-3, 0), a);
}

// Unloading keeps the folds: the force never goes negative, is 0 at 0 deflection (and below the set), and
// on reloading the folded cells do not fold again.
TEST(VirtualFoldRow, ReleaseKeepsTheFoldsAndNeverPulls) {
  auto row = print(kThesisHinges);
  const auto t = row.truth();
  const double to_mm = 0.5 * (t.at("fold_2_position_mm") + t.at("fold_3_position_mm"));  // two folded
  compress(row, to_mm, 1.0);
  const auto folded = row.foldedCells();
  ASSERT_EQ(std::count(folded.begin(), folded.end(), true), 2);
  double least = 1e300, set_mm = -1;
  for (int i = 1000; i >= 0; --i) {
    const double d = to_mm * i / 1000;
    const double f = row.force(d, -1.0);
    least = std::min(least, f);
    if (f == 0 && set_mm < 0) set_mm = d;
  }
  EXPECT_GE(least, 0);
  EXPECT_EQ(row.force(0, 0), 0);
  EXPECT_EQ(row.foldedCells(), folded);
  // The set: the folded cells' rest compressions, within which the row no longer touches.
  double rest = 0;
  auto laws = row.printedModel().cellLaws();
  for (std::size_t i = 0; i < laws.size(); ++i) {
    laws[i].folded = folded[i];
    rest += laws[i].restMm();
  }
  EXPECT_GT(rest, 0);
  EXPECT_NEAR(set_mm, rest, to_mm / 1000 + 1e-9);
  // Reloading: one drop (the third fold), none at the two folded cells' fold forces.
  const auto again = compress(row, to_mm + 0.5 * (t.at("fold_4_position_mm") - to_mm), 1.0, 1e-3, to_mm + 1);
  ASSERT_EQ(again.size(), 1u);
  EXPECT_NEAR(again[0].peak_n, t.at("fold_3_force_n"), 0.01 * t.at("fold_3_force_n"));
}

TEST(VirtualFoldRow, PeekChangesNothingAndResetRemounts) {
  auto row = print(kThesisHinges);
  const double beyond = 1.5 * row.truth().at("fold_1_position_mm");
  row.setTime(0);
  row.force(0.5, 0);
  const auto before = row.truth();
  const auto markers_before = row.markers();
  row.setTime(0.1);
  const double peeked = row.peekForce(beyond, 0);  // would fold cell 2
  EXPECT_EQ(row.truth(), before);
  EXPECT_EQ(row.foldedCells(), std::vector<bool>(4, false));
  ASSERT_EQ(row.markers().size(), markers_before.size());
  for (std::size_t i = 0; i < markers_before.size(); ++i)
    EXPECT_EQ(row.markers()[i].x_mm, markers_before[i].x_mm);
  EXPECT_EQ(row.force(beyond, 0), peeked);  // the same call for real
  EXPECT_EQ(row.truth().at("folded_count"), 1);

  row.reset();
  EXPECT_EQ(row.foldedCells(), std::vector<bool>(4, false));
  EXPECT_EQ(row.relaxation(), 0);
  auto fresh = print(kThesisHinges);
  EXPECT_EQ(row.force(beyond, 0), fresh.force(beyond, 0));
  EXPECT_EQ(row.truth(), fresh.truth());
}

// A marker on each cell's top: ids from the base, x at the cell centres, y the cell height plus a bump that
// only a folded cell has and that rises with its fold.
TEST(VirtualFoldRow, MarkersRiseOnlyOnFoldedCells) {
  auto row = print(kThesisHinges, 42, 1, {}, 20);
  const double c = row.printedModel().params().at("cell_width_mm");
  const double height = row.printedModel().params().at("cell_height_mm");
  auto m = row.markers();
  ASSERT_EQ(m.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(m[i].id, 20 + static_cast<int>(i));
    EXPECT_DOUBLE_EQ(m[i].x_mm, (i + 0.5) * c);
    EXPECT_EQ(m[i].y_mm, height);
  }
  const auto t = row.truth();
  const std::size_t first = static_cast<std::size_t>(t.at("fold_1_cell"));
  compress(row, t.at("fold_1_position_mm") + 1.0, 1.0);
  m = row.markers();
  const auto bumps = row.bumpHeightsMm();
  for (std::size_t i = 0; i < 4; ++i) {
    if (i == first) {
      EXPECT_GT(bumps[i], 0.5);
      EXPECT_DOUBLE_EQ(m[i].y_mm, height + bumps[i]);
    } else {
      EXPECT_EQ(bumps[i], 0);
      EXPECT_EQ(m[i].y_mm, height);
    }
  }
  // Cell 0's centre is half its compressed length from the stage end (at the deflection), the last cell's
  // half its compressed length from the frame end.
  const double d = row.deflectionMm();
  EXPECT_NEAR(d, t.at("fold_1_position_mm") + 1.0, 1e-3);
  const auto laws = row.printedModel().cellLaws();
  const double f = row.elasticForceN();
  EXPECT_NEAR(m[3].x_mm, 3.5 * c + 0.5 * laws[3].compressionMm(f), 1e-9);
  EXPECT_NEAR(m[0].x_mm, d + 0.5 * (c - laws[0].compressionMm(f)), 1e-6);
  // The bump rises as the fold goes on.
  const double bump = bumps[first];
  compress(row, t.at("fold_1_position_mm") + 3.0, 1.0, 1e-3, 10);
  EXPECT_GT(row.bumpHeightsMm()[first], bump);
  EXPECT_LE(row.bumpHeightsMm()[first], row.printedModel().amplitudeMaxMm());
}

// Mounted in the world: the markers on the stage axis (contact added), the time from the world's readings.
TEST(VirtualFoldRow, WorldPlacesTheMarkersAtTheContactAndGivesTheTime) {
  sim::SimClock clock;
  sim::World world(clock, {.frame_compliance_mm_per_n = 0.002, .seed = 1});
  EXPECT_TRUE(world.specimenMarkers().empty());
  sim::FoldRowDeviation batch;
  batch.viscous_n_s_per_mm = 0;
  auto row = std::make_shared<sim::VirtualFoldRow>(print(kThesisHinges, 42, 1, batch));
  const double contact_mm = 5.0;
  world.setPosition(0);
  world.mount(row, contact_mm);
  const double fold_mm = row->truth().at("fold_1_position_mm");
  // Past the first fold (the frame takes up a little of the travel), then held.
  world.setPosition(contact_mm + fold_mm + 0.05);
  world.forceAt(1.0);
  ASSERT_EQ(row->truth().at("folded_count"), 1);
  const double after = world.forceAt(1.001);
  const auto own = row->markers();
  const auto placed = world.specimenMarkers();
  ASSERT_EQ(placed.size(), own.size());
  for (std::size_t i = 0; i < own.size(); ++i) {
    EXPECT_EQ(placed[i].id, own[i].id);
    EXPECT_DOUBLE_EQ(placed[i].x_mm, own[i].x_mm + contact_mm);
    EXPECT_EQ(placed[i].y_mm, own[i].y_mm);
  }
  // Held: the force relaxes through the world's time (readings 10 time constants later).
  const double later = world.forceAt(1.001 + 10 * row->deviation().relaxation_s);
  EXPECT_LT(later, (1 - 0.9 * row->deviation().relaxation_fraction) * after);
  EXPECT_GT(later, (1 - 1.1 * row->deviation().relaxation_fraction) * after);
}

namespace {

std::unique_ptr<daemon::Bench> makeBench(const std::string& world_lines) {
  const std::string text = R"(
[bench]
time = "simulated"
[devices.gauge]
driver = "sim-gauge"
capacity_n = 50
[devices.stage]
driver = "sim-stage"
min_mm = 0
max_mm = 50
[world]
seed = 42
)" + world_lines + "\n";
  return std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "test.toml")),
                                         text);
}

}  // namespace

TEST(VirtualFoldRow, ABatchHingeOffsetShiftsEveryCellsOwnDraw) {
  const std::vector<double> nominal = {0.6, 0.8, 0.4, 1.0};
  sim::FoldRowDeviation batch;
  const auto plain = sim::scatterFoldRowDeviation(batch, nominal, 42, 3);
  batch.hinge_offset_mm = 0.05;
  const auto shifted = sim::scatterFoldRowDeviation(batch, nominal, 42, 3);
  for (std::size_t i = 0; i < nominal.size(); ++i)
    EXPECT_NEAR(shifted.hinge_error_mm[i], plain.hinge_error_mm[i] + 0.05, 1e-12) << "cell " << i;
  // Without scatter every cell gets the offset alone; the truth names it.
  batch.hinge_scatter_mm = 0;
  const auto row = print(nominal, 42, 3, batch);
  for (std::size_t i = 0; i < nominal.size(); ++i)
    EXPECT_NEAR(printedHinges(row)[i], nominal[i] + 0.05, 1e-12);
  EXPECT_EQ(row.truth().at("hinge_offset_mm"), 0.05);
  // Out of range: refused by name.
  batch.hinge_offset_mm = 0.3;
  try {
    sim::scatterFoldRowDeviation(batch, nominal, 42, 3);
    ADD_FAILURE() << "accepted an offset of 0.3 mm";
  } catch (const sim::ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("hinge_offset_mm"), std::string::npos) << e.what();
  }
}

TEST(VirtualFoldRow, WorldKeysAreReadAndRangeChecked) {
  const auto defaults = makeBench("");
  const auto& w = defaults->worldSettings();
  const sim::FoldRowDeviation d;
  EXPECT_EQ(w.cell("fold_modulus_factor"), d.modulus_factor);
  EXPECT_EQ(w.cell("fold_hinge_scatter_mm"), d.hinge_scatter_mm);
  EXPECT_EQ(w.cell("fold_hinge_offset_mm"), d.hinge_offset_mm);
  EXPECT_EQ(w.cell("fold_relaxation_fraction"), d.relaxation_fraction);
  EXPECT_EQ(w.cell("fold_relaxation_s"), d.relaxation_s);
  EXPECT_EQ(w.cell("fold_marker_id_base"), 10);

  const auto set = makeBench(
      "fold_modulus_factor = 0.9\nfold_hinge_scatter_mm = 0.05\nfold_relaxation_fraction = 0.1\n"
      "fold_relaxation_s = 2\nfold_marker_id_base = 30\nfold_hinge_offset_mm = -0.04");
  const auto& s = set->worldSettings();
  EXPECT_EQ(s.cell("fold_modulus_factor"), 0.9);
  EXPECT_EQ(s.cell("fold_hinge_scatter_mm"), 0.05);
  EXPECT_EQ(s.cell("fold_relaxation_fraction"), 0.1);
  EXPECT_EQ(s.cell("fold_relaxation_s"), 2);
  EXPECT_EQ(s.cell("fold_marker_id_base"), 30);
  EXPECT_EQ(s.cell("fold_hinge_offset_mm"), -0.04);

  for (const char* bad :
       {"fold_modulus_factor = 0", "fold_modulus_factor = 9", "fold_hinge_scatter_mm = -0.01",
        "fold_hinge_scatter_mm = 1", "fold_relaxation_fraction = 0.95", "fold_relaxation_fraction = -0.1",
        "fold_relaxation_s = 0", "fold_marker_id_base = -1", "fold_marker_id_base = 2.5",
        "fold_marker_id_base = 5000", "fold_hinge_offset_mm = 0.3", "fold_hinge_offset_mm = -0.25"}) {
    try {
      makeBench(bad);
      ADD_FAILURE() << "accepted: " << bad;
    } catch (const config::ConfigError& e) {
      const std::string key(bad, std::string(bad).find(' '));
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  }
}

// The example bench sets every fold key, to the documented defaults.
TEST(VirtualFoldRow, TheExampleBenchSetsTheFoldKeys) {
  const std::string path = std::string(METABENCH_SOURCE_DIR) + "/config/bench.sim.toml";
  std::ifstream in(path);
  ASSERT_TRUE(in) << path;
  std::stringstream text;
  text << in.rdbuf();
  for (const char* key : {"fold_modulus_factor", "fold_hinge_offset_mm", "fold_hinge_scatter_mm",
                          "fold_relaxation_fraction", "fold_relaxation_s", "fold_marker_id_base"}) {
    EXPECT_NE(text.str().find(std::string("\n") + key + " = "), std::string::npos) << key;
  }
  auto root = config::Section::parse(text.str(), path);
  daemon::Bench bench(config::parseBenchConfig(root), text.str(), config::TimeBase::kSimulated);
  const auto& w = bench.worldSettings();
  const auto defaults = makeBench("");
  EXPECT_EQ(w.cell("fold_modulus_factor"), defaults->worldSettings().cell("fold_modulus_factor"));
  EXPECT_EQ(w.cell("fold_hinge_scatter_mm"), defaults->worldSettings().cell("fold_hinge_scatter_mm"));
  EXPECT_EQ(w.cell("fold_hinge_offset_mm"), defaults->worldSettings().cell("fold_hinge_offset_mm"));
  EXPECT_EQ(w.cell("fold_relaxation_fraction"), defaults->worldSettings().cell("fold_relaxation_fraction"));
  EXPECT_EQ(w.cell("fold_relaxation_s"), defaults->worldSettings().cell("fold_relaxation_s"));
  EXPECT_EQ(w.cell("fold_marker_id_base"), defaults->worldSettings().cell("fold_marker_id_base"));
}
