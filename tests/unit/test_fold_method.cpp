// Fold rows through the service on the simulated bench (simulated time): every fold found in the virtual
// row's order with forces within 3 % of its hidden truth, cells attributed by the camera where one tracks
// the cell markers, bad specimens and plans refused before anything moves, and recordings made elsewhere
// analysed exactly as live runs.
#include <gtest/gtest.h>

#include <sqlite3.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <sstream>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/methods/fold_method.h"
#include "daemon/service.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using daemon::ApiError;

namespace {

std::string config(const std::string& extra_world = "", const std::string& camera = "") {
  return "[bench]\ntime = \"simulated\"\nsample_rate_hz = 500\nframe_compliance_mm_per_n = 0.002\n"
         "[safety]\nwatchdog_ms = 5000\nmax_force_n = 45\n[devices.gauge]\ndriver = \"sim-gauge\"\n"
         "capacity_n = 50\nnoise_n = 0.01\nmax_rate_hz = 20000\n[devices.stage]\ndriver = \"sim-stage\"\n"
         "max_mm = 50\nmax_speed_mm_s = 20\naccel_mm_s2 = 200\nstop_decel_mm_s2 = 2000\n" +
         camera + "[world]\ncontact_mm = 5\n" + extra_world;
}

// A sim camera looking at the row from the side (cell tops rise in plane y), tracking on.
const char* kCamera =
    "[devices.camera]\ndriver = \"sim-camera\"\nwidth = 640\nheight = 360\nfps = 15\nmarker_ids = [40]\n"
    "marker_x_mm = [-30]\nmarker_y_mm = [0]\nmarker_size_mm = 6\nnoise_sigma = 1\nview_x_mm = 20\n"
    "[tracking]\ndictionary = \"4x4_50\"\nmarker_size_mm = 6\n";

std::string tempDb(const std::string& name) {
  static const metabench::testing::TestDir dir("fold");
  std::string path = (dir / (name + ".db")).string();
  for (const char* ext : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(path + ext);
  return path;
}

std::unique_ptr<daemon::Service> service(const std::string& db, const std::string& text = config()) {
  auto bench =
      std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "bench")), text);
  return std::make_unique<daemon::Service>(std::move(bench), db);
}

std::int64_t foldRow(daemon::Service& s, const std::vector<double>& hinges, const std::string& label) {
  return s.addSpecimen({{"type", "fold_row"},
                        {"label", label},
                        {"material", "ninjaflex"},
                        {"params", {{"hinge_thickness_mm", hinges}}}})["id"];
}

double result(const nlohmann::json& run, const std::string& name, const char* source) {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

std::int64_t count(daemon::Service& s, const std::string& sql) {
  return s.storage().read([&](sqlite3* db) {
    daemon::Statement q(db, sql.c_str());
    return q.step() ? q.integer(0) : std::int64_t{-1};
  });
}

// Every measured fold against the hidden truth: the count, the cells in order, forces within 3 %.
void expectMatchesTruth(const nlohmann::json& run) {
  const double n = result(run, "fold_count", "sim_truth");
  ASSERT_EQ(result(run, "fold_count", "measured"), n) << run["results"].dump(1);
  for (int k = 1; k <= static_cast<int>(n); ++k) {
    const std::string key = "fold_" + std::to_string(k) + "_";
    EXPECT_EQ(result(run, key + "cell", "measured"), result(run, key + "cell", "sim_truth")) << key;
    const double truth = result(run, key + "force_n", "sim_truth");
    EXPECT_NEAR(result(run, key + "force_n", "measured"), truth, 0.03 * truth) << key;
    EXPECT_NEAR(result(run, key + "position_mm", "measured"), result(run, key + "position_mm", "sim_truth"),
                0.25)
        << key;
  }
  const double k_truth = result(run, "stiffness_n_per_mm", "sim_truth");
  EXPECT_NEAR(result(run, "stiffness_n_per_mm", "measured"), k_truth, 0.05 * k_truth);
}

TEST(FoldMethod, ThesisRowFoldsInOrderWithinThreePercentOfTheTruth) {
  auto s = service(tempDb("thesis"));
  auto id = foldRow(*s, {0.6, 0.8, 0.4, 1.0}, "ROW-T");
  auto run = s->submitRun({{"method", "fold"}, {"specimen", id}});
  run = s->waitRun(run["id"], 60);
  ASSERT_EQ(run["state"], "completed") << run.dump(1);
  expectMatchesTruth(run);
  EXPECT_EQ(result(run, "fold_count", "measured"), 4);
  EXPECT_EQ(result(run, "order_matches", "measured"), 1);
  // The predicted order of the nominal row is the thesis's: thinnest hinge first.
  for (int k = 1; k <= 4; ++k) {
    const int expected[] = {2, 0, 1, 3};
    EXPECT_EQ(result(run, "fold_" + std::to_string(k) + "_cell", "predicted"), expected[k - 1]);
  }
  // One event of kind fold per fold, and the compression ended by the method, not at the full stroke.
  int folds = 0;
  bool ended_early = false;
  for (const auto& e : run["events"]) {
    folds += e["kind"] == "fold";
    ended_early =
        ended_early || (e["kind"] == "stop-condition" &&
                        e["detail"].get<std::string>().find("ended by the method") != std::string::npos);
  }
  EXPECT_EQ(folds, 4);
  EXPECT_TRUE(ended_early);
  // The plan compresses no further than the model's maximum compression, inside the stage travel.
  EXPECT_LE(run["params"]["compression_mm"].get<double>(), 50.0);
  // The report data is a fold run's, with the prediction stored at submission.
  auto data = s->reportData(run["id"]);
  EXPECT_EQ(data["kind"], "fold");
  EXPECT_EQ(data["prediction"]["events"].size(), 4u);
}

TEST(FoldMethod, CloseHingesAreTwoFoldsAndTheCameraTellsWhichCellFolded) {
  // Two cells of the same nominal hinge: the print's scatter decides which folds first. The camera
  // sees it; the predicted order (left first on a tie) need not.
  auto s = service(tempDb("camera"), config("fold_hinge_scatter_mm = 0.03\n", kCamera));
  bool some_swapped = false;
  for (int i = 0; i < 3; ++i) {
    auto id = foldRow(*s, {0.6, 0.6}, "ROW-C" + std::to_string(i));
    auto run = s->submitRun({{"method", "fold"}, {"specimen", id}, {"params", {{"speed_mm_s", 2}}}});
    run = s->waitRun(run["id"], 120);
    ASSERT_EQ(run["state"], "completed") << run.dump(1);
    expectMatchesTruth(run);
    EXPECT_GT(count(*s, "SELECT count(*) FROM tracks WHERE run_id=" + run["id"].dump()), 50);
    some_swapped =
        some_swapped || result(run, "fold_1_cell", "sim_truth") != result(run, "fold_1_cell", "predicted");
  }
  // Among the three prints at least one folds its right twin first (else the camera would have shown
  // nothing the predicted order could not).
  EXPECT_TRUE(some_swapped);
}

TEST(FoldMethod, BadRowsAndPlansAreRefusedBeforeAnythingMoves) {
  auto s = service(tempDb("refused"));
  for (const nlohmann::json& params :
       {nlohmann::json{{"hinge_thickness_mm", {0.6, -0.4}}}, nlohmann::json{{"hinge_thickness_mm", {0.6, 0}}},
        nlohmann::json{{"hinge_thickness_mm", nlohmann::json::array()}}, nlohmann::json::object(),
        nlohmann::json{{"hinge_thickness_mm", {0.6, "x"}}},
        nlohmann::json{{"hinge_thickness_mm", {0.6, 1.6}}}}) {
    try {
      s->addSpecimen({{"type", "fold_row"}, {"params", params}});
      ADD_FAILURE() << "accepted " << params.dump();
    } catch (const ApiError& e) {
      EXPECT_GE(e.status(), 400) << params.dump();
      EXPECT_NE(std::string(e.what()).find("hinge_thickness_mm"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(count(*s, "SELECT count(*) FROM specimens"), 0);
  // Seven cells compress 7 x 8.5 mm: more than the 50 mm stage can give.
  auto long_row = foldRow(*s, {0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0}, "ROW-LONG");
  try {
    s->submitRun({{"method", "fold"}, {"specimen", long_row}});
    ADD_FAILURE() << "a row longer than the travel was queued";
  } catch (const ApiError& e) {
    EXPECT_NE(std::string(e.what()).find("travel"), std::string::npos) << e.what();
  }
  // A spring method on a fold row, and the fold method on a spring.
  auto row = foldRow(*s, {0.6, 0.8}, "ROW-2");
  EXPECT_THROW(s->submitRun({{"method", "spring"}, {"specimen", row}}), ApiError);
  auto spring = s->addSpecimen({{"type", "bistable_spring"}})["id"];
  EXPECT_THROW(s->submitRun({{"method", "fold"}, {"specimen", spring}}), ApiError);
  EXPECT_THROW(s->submitRun({{"method", "fold"}, {"specimen", row}, {"params", {{"compression_mm", 1}}}}),
               ApiError);  // ends before the last predicted fold
  EXPECT_EQ(count(*s, "SELECT count(*) FROM runs"), 0);
}

// The samples of a run as a CSV export of another instrument would write them.
std::string exportCsv(daemon::Service& s, std::int64_t run_id, const char* sep = ",") {
  auto samples = s.runSamples(run_id, -1, 10000000)["samples"];
  std::ostringstream out;
  out << "# exported by a force gauge\nTime (s)" << sep << "Travel (mm)" << sep << "Load (N)\r\n";
  out.precision(10);
  for (const auto& r : samples) {
    // columns: seq, t_s, position_mm, force_n, deflection_mm, phase, ...
    out << r[1].get<double>() << sep << r[2].get<double>() << sep << r[3].get<double>() << "\r\n";
  }
  return out.str();
}

TEST(FoldMethod, ImportedRecordingIsAnalysedLikeTheLiveRun) {
  auto s = service(tempDb("import"));
  auto id = foldRow(*s, {0.6, 0.8, 0.4, 1.0}, "ROW-I");
  auto live = s->waitRun(s->submitRun({{"method", "fold"}, {"specimen", id}})["id"], 60);
  ASSERT_EQ(live["state"], "completed");
  daemon::RecordingImport r;
  r.specimen = id;
  r.method = "fold";
  r.file = "gauge.csv";
  r.text = exportCsv(*s, live["id"]);
  auto imported = s->importRecording(r);
  EXPECT_EQ(imported["source"], "imported");
  EXPECT_EQ(imported["state"], "completed");
  EXPECT_EQ(imported["source_file"]["columns"]["force_n"], "Load (N)");
  EXPECT_EQ(result(imported, "fold_count", "measured"), 4);
  for (int k = 1; k <= 4; ++k) {
    const std::string key = "fold_" + std::to_string(k) + "_";
    EXPECT_EQ(result(imported, key + "cell", "measured"), result(live, key + "cell", "measured"));
    EXPECT_NEAR(result(imported, key + "force_n", "measured"), result(live, key + "force_n", "measured"),
                0.02);
    // Compression from the recording's own contact: the stage position, without the frame correction.
    EXPECT_NEAR(result(imported, key + "position_mm", "measured"),
                result(live, key + "position_mm", "measured"), 0.05);
    EXPECT_EQ(result(imported, key + "force_n", "predicted"), result(live, key + "force_n", "predicted"));
  }
  int folds = 0;
  for (const auto& e : imported["events"]) folds += e["kind"] == "fold";
  EXPECT_EQ(folds, 4);
}

TEST(FoldMethod, AttributionFollowsTheMarkerThatRose) {
  daemon::FoldCriteria c;
  c.cells = 3;
  c.marker_id_base = 10;
  c.predicted_order = {0, 1, 2};
  std::vector<analysis::DetectedFold> folds = {{1.0, 3, 1, 1, 2}, {2.0, 3.1, 2, 1, 2}, {3.0, 5, 3, 2, 3}};
  std::vector<daemon::TrackRecord> tracks;
  // Cell 2's marker rises after the first fold, cell 0's after the second; cell 1 only after the third.
  for (int f = 0; f < 40; ++f) {
    const double t = 0.1 * f;
    auto rise = [&](double start) { return t > start ? 2.0 * std::min(1.0, (t - start) / 0.3) : 0.0; };
    tracks.push_back({0, f, t, 10, 0, 0, true, 0, rise(2.0)});
    tracks.push_back({0, f, t, 11, 0, 0, true, 0, rise(3.0)});
    tracks.push_back({0, f, t, 12, 0, 0, true, 0, rise(1.0)});
  }
  auto a = daemon::attributeFolds(folds, tracks, c);
  ASSERT_EQ(a.size(), 3u);
  EXPECT_EQ(a[0].cell, 2);
  EXPECT_EQ(a[1].cell, 0);
  EXPECT_EQ(a[2].cell, 1);
  EXPECT_TRUE(a[0].by_camera && a[1].by_camera && a[2].by_camera);
  // Without tracks: the predicted order.
  auto b = daemon::attributeFolds(folds, {}, c);
  EXPECT_EQ(b[0].cell, 0);
  EXPECT_EQ(b[2].cell, 2);
  EXPECT_FALSE(b[0].by_camera);
}

}  // namespace
