// Mechanism motion runs through the service on the simulated bench (simulated time): a four-bar driven
// through its stroke and back, its markers tracked by the sim camera through a plane calibration; the tracked
// centres agree with the true ones to 0.05 mm RMS and the path comparison finds the virtual print's own
// deviation from the prediction; the report data carry the tracked paths into the prediction's frame, where
// they lie on the predicted ones (and a run whose markers were never seen still has its prediction and
// force); bad specimens and plans are refused before anything moves.
#include <gtest/gtest.h>

#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <Eigen/Core>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/service.h"
#include "drivers/camera/sim_camera.h"
#include "tests/fixtures/sim_plane_calibration.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using daemon::ApiError;

namespace {

const std::filesystem::path& tempDir() {
  static const metabench::testing::TestDir dir("motion");
  return dir.path();
}

const std::string kBase =
    "[bench]\ntime = \"simulated\"\nsample_rate_hz = 200\nframe_compliance_mm_per_n = 0.002\n"
    "[safety]\nwatchdog_ms = 5000\nmax_force_n = 45\n[devices.gauge]\ndriver = \"sim-gauge\"\n"
    "capacity_n = 50\nnoise_n = 0.003\nmax_rate_hz = 20000\n[devices.stage]\ndriver = \"sim-stage\"\n"
    "max_mm = 50\nmax_speed_mm_s = 20\naccel_mm_s2 = 200\nstop_decel_mm_s2 = 2000\n"
    "[devices.camera]\ndriver = \"sim-camera\"\nfps = 30\nmarker_ids = [45]\nmarker_x_mm = [-100]\n"
    "marker_y_mm = [-60]\nmarker_size_mm = 6\nnoise_sigma = 2\ntilt_deg = 12\nspecimen_y_mm = 0\n"
    "view_x_mm = 0\nview_y_mm = 30\n[world]\ncontact_mm = 20\n";

// The lab's plane calibration: a ChArUco board laid where the mechanism moves, imaged by the bench camera.
std::string writeCalibration(const std::filesystem::path& dir) {
  auto bench = std::make_unique<daemon::Bench>(
      config::parseBenchConfig(config::Section::parse(kBase, "bench")), kBase);
  auto* cam = dynamic_cast<drivers::SimCamera*>(bench->camera());
  return metabench::testing::writeBoardCalibration(*cam, *bench->world(), (dir / "plane.yml").string(), 0,
                                                   10);
}

std::unique_ptr<daemon::Service> service(const std::string& name, const std::string& tracking) {
  auto dir = tempDir();
  const std::string db = (dir / (name + ".db")).string();
  for (const char* ext : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(db + ext);
  const std::string text = kBase + tracking;
  auto bench =
      std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "bench")), text);
  return std::make_unique<daemon::Service>(std::move(bench), db);
}

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

double result(const nlohmann::json& run, const std::string& name, const char* source) {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

const std::string kFourBar = std::string(METABENCH_SOURCE_DIR) + "/config/mechanisms/four_bar.json";

}  // namespace

TEST(MotionMethod, FourBarIsTrackedToTheTruthAndComparedWithThePrediction) {
  const std::string cal = writeCalibration(tempDir());
  auto s = service("fourbar", "[tracking]\ndictionary = \"4x4_50\"\ncalibration = \"" + cal + "\"\n");
  auto spec = s->addSpecimen({{"type", "mechanism"},
                              {"label", "FOUR-BAR"},
                              {"design", readFile(kFourBar)},
                              {"params", {{"cell_size_mm", 20}, {"marker_id_base", 10}}}});
  EXPECT_TRUE(spec["design"].is_object());
  auto run = s->submitRun({{"method", "motion"}, {"specimen", spec["id"]}, {"params", {{"speed_mm_s", 2}}}});
  run = s->waitRun(run["id"], 120);
  ASSERT_EQ(run["state"], "completed") << run.dump(1);
  EXPECT_EQ(result(run, "markers_tracked", "measured"), 4);
  // The camera sees every marker within 0.05 mm RMS of where it truly is.
  EXPECT_LT(result(run, "tracking_rms_mm", "measured"), 0.05);
  // The print is 1 % larger than drawn (the [world] default): the alignment's scale finds it.
  EXPECT_NEAR(result(run, "path_scale", "measured"), result(run, "path_scale", "sim_truth"), 0.004);
  // How far the print's motion is from the prediction, measured as the hidden truth has it.
  const double truth_rms = result(run, "path_rms_mm", "sim_truth");
  EXPECT_NEAR(result(run, "path_rms_mm", "measured"), truth_rms, 0.05 + 0.5 * truth_rms);
  EXPECT_NEAR(result(run, "handle_force_max_n", "measured"), result(run, "handle_force_max_n", "sim_truth"),
              0.1 * result(run, "handle_force_max_n", "sim_truth") + 0.02);
  for (const char* v : {"0_3", "4_3", "0_2", "4_1"})
    EXPECT_TRUE(std::isfinite(result(run, std::string("marker_") + v + "_rms_mm", "measured"))) << v;
  // The truth of every frame is kept beside the measured observations.
  auto frames = s->storage().read([&](sqlite3* db) {
    daemon::Statement q(db, ("SELECT count(*) FROM tracks_truth WHERE run_id=" + run["id"].dump()).c_str());
    q.step();
    return q.integer(0);
  });
  EXPECT_GT(frames, 100);
  // The export: measured and true rows, each marker with its vertex (track order: base 10 on vertex 0_3).
  auto tracks = s->runTracks(run["id"]);
  EXPECT_EQ(tracks["columns"][3], "vertex");
  int measured = 0, truth = 0;
  for (const auto& r : tracks["rows"]) {
    if (r[2] == 10) {
      EXPECT_EQ(r[3], "0_3");
    }
    if (r[2] == 45) {
      EXPECT_TRUE(r[3].is_null());  // the carried marker is not the mechanism's
    }
    measured += r[6] == "measured";
    truth += r[6] == "sim_truth";
  }
  EXPECT_GT(measured, 400);
  EXPECT_GT(truth, 400);
  EXPECT_EQ(s->runTracksCsv(run["id"]).substr(0, 44), "frame,t_s,marker_id,vertex,x_mm,y_mm,source\n");
}

TEST(MotionMethod, ACoveredMarkerIsAnEventNeverAWrongPosition) {
  const std::string cal = writeCalibration(tempDir());
  auto s = service("flap", "[tracking]\ndictionary = \"4x4_50\"\ncalibration = \"" + cal + "\"\n");
  const std::string flap = std::string(METABENCH_SOURCE_DIR) + "/config/mechanisms/four_bar_flap.json";
  auto spec = s->addSpecimen({{"type", "mechanism"},
                              {"label", "FLAP"},
                              {"design", readFile(flap)},
                              {"params", {{"cell_size_mm", 20}, {"markers", {21, 7, 33, 24}}}}});
  auto run = s->submitRun({{"method", "motion"}, {"specimen", spec["id"]}, {"params", {{"speed_mm_s", 2}}}});
  run = s->waitRun(run["id"], 120);
  ASSERT_EQ(run["state"], "completed") << run.dump(1);
  // The plate on the moving member slides over vertex 4_1 (marker 24) late in the stroke and off it again
  // on the way back: lost, with how much of it showed, then found.
  int lost = 0, found = 0;
  for (const auto& e : run["events"]) {
    const std::string detail = e.value("detail", "");
    if (e["kind"] == "marker-lost") {
      EXPECT_NE(detail.find("marker 24 (vertex 4_1)"), std::string::npos) << detail;
      EXPECT_NE(detail.find("% visible"), std::string::npos) << detail;
      ++lost;
    }
    if (e["kind"] == "marker-found") ++found;
  }
  EXPECT_GE(lost, 1);
  EXPECT_EQ(found, lost);
  // No wrong positions while it was going: the tracked centres stay on the true ones.
  EXPECT_LT(result(run, "tracking_rms_mm", "measured"), 0.05);
  EXPECT_EQ(result(run, "markers_tracked", "measured"), 4);
  EXPECT_TRUE(std::isfinite(result(run, "marker_4_1_rms_mm", "measured")));
  // The listed ids, each on its vertex; the covered marker has fewer observations than an open one.
  auto tracks = s->runTracks(run["id"]);
  std::map<int, int> seen;
  for (const auto& r : tracks["rows"]) {
    if (r[6] != "measured" || r[3].is_null()) continue;
    ++seen[r[2].get<int>()];
    if (r[2] == 7) {
      EXPECT_EQ(r[3], "4_3");
    }
    if (r[2] == 24) {
      EXPECT_EQ(r[3], "4_1");
    }
  }
  ASSERT_EQ(seen.size(), 4u);
  EXPECT_LT(seen[24], 0.95 * seen[21]);
  EXPECT_GT(seen[24], 0.3 * seen[21]);
}

TEST(MotionMethod, BadMechanismsAndPlansAreRefusedBeforeAnythingMoves) {
  auto s = service("refused", "[tracking]\ndictionary = \"4x4_50\"\nmarker_size_mm = 6\n");
  // The simulator's own message for a broken file.
  try {
    s->addSpecimen({{"type", "mechanism"}, {"design", "{\"cells\": [\"RR\", \"R\"]}"}});
    ADD_FAILURE() << "a ragged mechanism was registered";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.status(), 422);
  }
  EXPECT_THROW(s->addSpecimen({{"type", "mechanism"}}), ApiError);  // no file
  auto id = s->addSpecimen({{"type", "mechanism"}, {"design", readFile(kFourBar)}})["id"];
  // A stroke beyond the stage travel.
  EXPECT_THROW(s->submitRun({{"method", "motion"}, {"specimen", id}, {"params", {{"stroke_mm", 60}}}}),
               ApiError);
  // A fold method on a mechanism.
  EXPECT_THROW(s->submitRun({{"method", "fold"}, {"specimen", id}}), ApiError);
  // A handle direction the stage cannot drive: along the four-bar's top member at rest it moves; across, not.
  EXPECT_THROW(
      s->addSpecimen(
          {{"type", "mechanism"}, {"design", readFile(kFourBar)}, {"params", {{"direction_deg", 90}}}}),
      ApiError);
  // A marker id the camera's scene already shows (the carried marker 45).
  auto clash = s->addSpecimen({{"type", "mechanism"},
                               {"design", readFile(kFourBar)},
                               {"params", {{"markers", {1, 2, 45, 4}}}}})["id"];
  try {
    s->submitRun({{"method", "motion"}, {"specimen", clash}});
    ADD_FAILURE() << "queued with a clashing marker id";
  } catch (const ApiError& e) {
    EXPECT_NE(std::string(e.what()).find("marker 45 of the specimen is also a marker"), std::string::npos)
        << e.what();
  }
  // Marker ids that do not fit the file's tracked vertices.
  EXPECT_THROW(
      s->addSpecimen(
          {{"type", "mechanism"}, {"design", readFile(kFourBar)}, {"params", {{"markers", {1, 2, 3}}}}}),
      ApiError);
  // No camera: the method cannot track.
  auto plain = service("nocamera", "");
  auto id2 = plain->addSpecimen({{"type", "mechanism"}, {"design", readFile(kFourBar)}})["id"];
  try {
    plain->submitRun({{"method", "motion"}, {"specimen", id2}});
    ADD_FAILURE() << "queued without a camera";
  } catch (const ApiError& e) {
    EXPECT_NE(std::string(e.what()).find("camera"), std::string::npos) << e.what();
  }
}

namespace {

// A path's position at handle travel s, linear between its samples ([[s, x, y], ...], s increasing).
Eigen::Vector2d pathAt(const nlohmann::json& path, double s) {
  std::size_t k = 1;
  while (k + 1 < path.size() && path[k][0].get<double>() < s) ++k;
  const double s0 = path[k - 1][0], s1 = path[k][0];
  const double w = s1 > s0 ? (s - s0) / (s1 - s0) : 0;
  const Eigen::Vector2d a(path[k - 1][1].get<double>(), path[k - 1][2].get<double>()),
      b(path[k][1].get<double>(), path[k][2].get<double>());
  return a + w * (b - a);
}

}  // namespace

TEST(MotionMethod, ReportDataCarriesTheTrackedPathsIntoThePredictionsFrame) {
  const std::string cal = writeCalibration(tempDir());
  auto s = service("report", "[tracking]\ndictionary = \"4x4_50\"\ncalibration = \"" + cal + "\"\n");
  auto spec = s->addSpecimen({{"type", "mechanism"},
                              {"label", "FOUR-BAR"},
                              {"design", readFile(kFourBar)},
                              {"params", {{"cell_size_mm", 20}, {"marker_id_base", 10}}}});
  auto run = s->submitRun({{"method", "motion"}, {"specimen", spec["id"]}, {"params", {{"speed_mm_s", 2}}}});
  run = s->waitRun(run["id"], 120);
  ASSERT_EQ(run["state"], "completed") << run.dump(1);
  const auto data = s->reportData(run["id"]);
  EXPECT_EQ(data["kind"], "motion");
  EXPECT_EQ(data["specimen"]["label"], "FOUR-BAR");
  // The rest outline of the file's cells: two rigid rows round a shear row.
  const auto& outline = data["prediction"]["outline"];
  ASSERT_EQ(outline.size(), 12u);
  int shear = 0;
  for (const auto& c : outline) {
    shear += c["type"] == "S";
    EXPECT_EQ(c["corners"].size(), 4u);
  }
  EXPECT_EQ(shear, 4);

  // The alignment is the observer's comparison made again from storage: the same scale and errors.
  const auto& a = data["alignment"];
  ASSERT_TRUE(a.is_object()) << data["tracked"].dump();
  EXPECT_NEAR(a["scale"].get<double>(), result(run, "path_scale", "measured"), 1e-9);
  EXPECT_NEAR(a["path_rms_mm"].get<double>(), result(run, "path_rms_mm", "measured"), 1e-9);
  EXPECT_NEAR(a["path_max_mm"].get<double>(), result(run, "path_max_mm", "measured"), 1e-9);
  // The tracked positions are on the camera's plane, where the handle rests 20 mm from the prediction's
  // origin: without the inverse alignment they would be far from the predicted paths.
  const Eigen::Vector2d shift(a["translation_mm"][0].get<double>(), a["translation_mm"][1].get<double>());
  EXPECT_GT(shift.norm(), 15.0);
  EXPECT_LT(std::abs(a["rotation_deg"].get<double>()), 5.0);

  const auto& markers = data["tracked"]["markers"];
  ASSERT_EQ(markers.size(), 4u);
  const double scale = a["scale"].get<double>();
  for (const auto& m : markers) {
    const std::string vertex = m["vertex"];
    const auto& predicted = data["prediction"]["paths"][vertex]["path"];
    const auto& points = m["points"];
    // Every paired observation of a short run, none thinned.
    ASSERT_GT(points.size(), 200u) << vertex;
    EXPECT_EQ(points.size(), m["paired"].get<std::size_t>()) << vertex;
    EXPECT_GE(m["observations"].get<std::size_t>(), points.size()) << vertex;
    double sum = 0, worst = 0;
    for (const auto& q : points) {
      const Eigen::Vector2d at(q[1].get<double>(), q[2].get<double>());
      const double d = (at - pathAt(predicted, q[0].get<double>())).norm();
      sum += d * d;
      worst = std::max(worst, d);
    }
    const double rms = std::sqrt(sum / static_cast<double>(points.size()));
    // In the prediction's frame every tracked position lies on its predicted path: within 0.1 mm RMS (the
    // virtual print's own deviation, some 0.03 mm, and the tracking's), no point further than the stored
    // largest error shrunk by the print's scale ...
    EXPECT_LT(rms, 0.1) << vertex;
    EXPECT_LE(worst, result(run, "path_max_mm", "measured") / scale + 1e-9) << vertex;
    EXPECT_LT(worst, 0.25) << vertex;
    // ... and the RMS there is the stored one shrunk by the scale.
    EXPECT_NEAR(rms * scale, result(run, "marker_" + vertex + "_rms_mm", "measured"), 1e-6) << vertex;
    EXPECT_NEAR(m["rms_mm"].get<double>(), result(run, "marker_" + vertex + "_rms_mm", "measured"), 1e-9);
  }

  // The measured handle force over travel: push and return, their largest force the stored one.
  const auto& force = data["force"];
  ASSERT_GT(force["push"].size(), 100u);
  ASSERT_GT(force["return"].size(), 100u);
  double peak = 0, travel = 0;
  for (const char* phase : {"push", "return"}) {
    for (const auto& q : force[phase]) {
      peak = std::max(peak, std::abs(q[1].get<double>()));
      travel = std::max(travel, q[0].get<double>());
    }
  }
  EXPECT_NEAR(peak, result(run, "handle_force_max_n", "measured"), 1e-9);
  EXPECT_NEAR(travel, run["params"]["stroke_mm"].get<double>(), 0.2);
}

TEST(MotionMethod, ReportDataOfARunWhoseMarkersWereNeverSeen) {
  const std::string cal = writeCalibration(tempDir());
  auto s = service("unseen", "[tracking]\ndictionary = \"4x4_50\"\ncalibration = \"" + cal + "\"\n");
  // Marker ids beyond the 4x4_50 dictionary: the sim camera cannot draw them, so nothing is tracked.
  auto spec = s->addSpecimen({{"type", "mechanism"},
                              {"label", "UNSEEN"},
                              {"design", readFile(kFourBar)},
                              {"params", {{"cell_size_mm", 20}, {"marker_id_base", 60}}}});
  auto run = s->submitRun({{"method", "motion"}, {"specimen", spec["id"]}, {"params", {{"speed_mm_s", 4}}}});
  run = s->waitRun(run["id"], 120);
  ASSERT_EQ(run["state"], "completed") << run.dump(1);
  EXPECT_EQ(result(run, "markers_tracked", "measured"), 0);
  const auto data = s->reportData(run["id"]);
  EXPECT_EQ(data["kind"], "motion");
  EXPECT_TRUE(data["alignment"].is_null());
  EXPECT_EQ(data["tracked"]["observations"], 0);
  ASSERT_EQ(data["tracked"]["markers"].size(), 4u);
  for (const auto& m : data["tracked"]["markers"]) {
    EXPECT_EQ(m["observations"], 0) << m.dump();
    EXPECT_TRUE(m["points"].empty());
    EXPECT_TRUE(m["rms_mm"].is_null());
    EXPECT_GE(m["marker_id"].get<int>(), 60);
  }
  // The prediction and the force are there all the same.
  EXPECT_EQ(data["prediction"]["outline"].size(), 12u);
  EXPECT_GT(data["force"]["push"].size(), 50u);
}
