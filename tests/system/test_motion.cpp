// A mechanism motion run through the daemon process and the CLI: a four-bar registered from its file, run on
// the simulated bench with a sim camera, its report data (the force thinned for the picture, the tracked
// paths in the prediction's frame) and its report picture written as PNG and SVG with the stored numbers, its
// markers in the file's track order.
#include <gtest/gtest.h>

#include <httplib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <vector>

#include <nlohmann/json.hpp>

#include "analysis/report/plot.h"
#include "tests/system/daemon_process.h"

using namespace metabench::testing;
using json = nlohmann::json;

namespace {

// The simulated bench with a camera over the mechanism; no plane calibration: the tracker takes the scale
// from the marker side (the camera looks square onto the plane).
std::string motionConfig() {
  return simConfig(
      "simulated",
      "[devices.camera]\ndriver = \"sim-camera\"\nfps = 30\nmarker_size_mm = 6\nnoise_sigma = 2\n"
      "tilt_deg = 0\nspecimen_y_mm = 0\nview_x_mm = 45\nview_y_mm = 30\n"
      "[tracking]\ndictionary = \"4x4_50\"\nmarker_size_mm = 6\n");
}

double stored(const json& run, const std::string& name, const char* source = "measured") {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

// Rows of `sql` (every column a number), read-only.
std::vector<std::vector<double>> rows(const std::string& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr);
  std::vector<std::vector<double>> out;
  while (st && sqlite3_step(st) == SQLITE_ROW) {
    std::vector<double> row;
    for (int c = 0; c < sqlite3_column_count(st); ++c) row.push_back(sqlite3_column_double(st, c));
    out.push_back(std::move(row));
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  return out;
}

}  // namespace

TEST(MotionCli, FourBarRunReportDataAndPicture) {
  auto dir = tempDir("motion-cli");
  std::string db = (dir / "bench.db").string();
  writeFile(dir / "bench.toml", motionConfig());
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running()) << d.stderrText();

  auto add =
      d.cli("specimen add --type mechanism --label FB-1 --mechanism " + std::string(METABENCH_SOURCE_DIR) +
            "/config/mechanisms/four_bar.json --set cell_size_mm=20 --set markers=21,7,33,24 --json");
  ASSERT_EQ(add.exit_code, 0) << add.out;
  const int specimen = json::parse(add.out)["id"].get<int>();
  auto run_out = d.cli("run motion --specimen " + std::to_string(specimen) + " --wait");
  ASSERT_EQ(run_out.exit_code, 0) << run_out.out;
  const int run = json::parse(d.cli("runs --limit 1 --json").out)["runs"][0]["id"].get<int>();
  const auto r = json::parse(d.cli("show " + std::to_string(run) + " --json").out);
  ASSERT_EQ(r["state"], "completed") << r.dump(1);
  ASSERT_EQ(stored(r, "markers_tracked"), 4);

  // The report data over the API: at 1000 samples/s each stroke has some 5000 samples, thinned to at most
  // 2000 for the picture; the tracked paths of every marker, and the alignment the stored scale came from.
  httplib::Client client(d.url());
  client.set_bearer_token_auth(readToken(db + ".token"));
  auto res = client.Get("/api/v1/runs/" + std::to_string(run) + "/report-data");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const auto data = json::parse(res->body);
  EXPECT_EQ(data["kind"], "motion");
  const auto& force = data["force"];
  EXPECT_GT(force["samples"].get<int>(), 8000);
  EXPECT_LE(force["push"].size(), 2000u);
  EXPECT_GT(force["push"].size(), 1000u);
  EXPECT_LE(force["return"].size(), 2000u);
  // The last sample of the push is kept: the end of the stroke.
  EXPECT_NEAR(force["push"].back()[0].get<double>(), r["params"]["stroke_mm"].get<double>(), 0.05);
  ASSERT_TRUE(data["alignment"].is_object());
  EXPECT_NEAR(data["alignment"]["scale"].get<double>(), stored(r, "path_scale"), 1e-9);
  ASSERT_EQ(data["tracked"]["markers"].size(), 4u);
  for (const auto& m : data["tracked"]["markers"]) EXPECT_GT(m["points"].size(), 200u) << m["vertex"];

  // The picture, both formats, with the stored numbers in its table.
  const auto png = dir / "motion.png", svg = dir / "motion.svg";
  auto rep = d.cli("report " + std::to_string(run) + " -o " + png.string());
  ASSERT_EQ(rep.exit_code, 0) << rep.out;
  std::ifstream in(png, std::ios::binary);
  char sig[8] = {};
  in.read(sig, 8);
  EXPECT_EQ(std::string(sig + 1, 3), "PNG");
  rep = d.cli("report " + std::to_string(run) + " -o " + svg.string());
  ASSERT_EQ(rep.exit_code, 0) << rep.out;
  const std::string text = readFile(svg);
  EXPECT_NE(text.find(">FB-1   mechanism motion   run " + std::to_string(run) + "<"), std::string::npos);
  // Each marker labelled with its own id, and the table's rows in the file's track order (not by id).
  std::size_t last = 0;
  for (const char* m :
       {"vertex 0_3 (id 21)", "vertex 4_3 (id 7)", "vertex 0_2 (id 33)", "vertex 4_1 (id 24)"}) {
    const auto row = text.rfind(std::string(">") + m + "<");
    ASSERT_NE(row, std::string::npos) << m;
    EXPECT_NE(text.find(std::string(">") + m + "<"), row) << m << ": a label and a table row";
    EXPECT_GT(row, last) << m;
    last = row;
  }
  EXPECT_EQ(text.find("not tracked"), std::string::npos);
  for (const char* q : {"path_rms_mm", "path_max_mm", "marker_0_3_rms_mm", "marker_4_1_rms_mm"})
    EXPECT_NE(text.find(">" + metabench::analysis::plot::sig3(stored(r, q)) + "<"), std::string::npos)
        << q << " " << metabench::analysis::plot::sig3(stored(r, q));
  char scale[16];
  std::snprintf(scale, sizeof scale, "%.4f", stored(r, "path_scale"));
  EXPECT_NE(text.find(std::string(">") + scale + "<"), std::string::npos) << scale;
  // Every cell of the rest outline.
  std::size_t cells = 0;
  for (auto p = text.find("<polygon "); p != std::string::npos; p = text.find("<polygon ", p + 1)) ++cells;
  EXPECT_EQ(cells, 12u);
}

// Motion runs one after another in one daemon: every run records its strokes at the method's rate, and the
// camera's frames stay on the sampler's clock. The sim camera's carried markers (ids 0 and 1, on the
// carriage) show where the camera saw the stage, and each frame shows the specimen as of the gauge's last
// reading, which must be at most one recorded sample older than the frame. (Issue 12: from about a daemon's
// fourth run on, frames were tens of ms off the gauge and strokes had a few samples instead of 200.)
TEST(MotionCli, RunsInARowKeepCameraGaugeAndStageInStep) {
  // A print's drive is solved when it is mounted, which holds the sampler on a busy machine (README
  // "Mechanisms"): a watchdog for that, as the other mechanism suites have.
  auto b = startSimBench("motion-in-a-row", {{"watchdog_ms = 250", "watchdog_ms = 5000"}},
                         "[devices.camera]\ndriver = \"sim-camera\"\nfps = 15\nmarker_size_mm = 6\n"
                         "noise_sigma = 2\ntilt_deg = 0\nspecimen_y_mm = 0\nview_x_mm = 45\nview_y_mm = 30\n"
                         "[tracking]\ndictionary = \"4x4_50\"\nmarker_size_mm = 6\n");
  DaemonProcess& d = *b.daemon;
  ASSERT_TRUE(d.running()) << d.stderrText();
  auto add =
      d.cli("specimen add --type mechanism --label FB-R --mechanism " + std::string(METABENCH_SOURCE_DIR) +
            "/config/mechanisms/four_bar.json --set cell_size_mm=20 --set markers=21,7,33,24 --json");
  ASSERT_EQ(add.exit_code, 0) << add.out;
  const int specimen = json::parse(add.out)["id"].get<int>();
  constexpr double kSpeed = 10, kRate = 200, kCarriedOffset = -20;  // marker 0 rides at x = carriage - 20
  for (int i = 0; i < 8; ++i) {
    auto run = d.cli("run motion --specimen " + std::to_string(specimen) +
                     " --set speed_mm_s=" + std::to_string(kSpeed) +
                     " --set sample_rate_hz=" + std::to_string(kRate) + " --wait --json");
    ASSERT_EQ(run.exit_code, 0) << run.out;
    const int id = json::parse(run.out)["id"].get<int>();
    const auto r = json::parse(d.cli("show " + std::to_string(id) + " --json").out);
    ASSERT_EQ(r["state"], "completed") << r.dump(1);
    const double stroke = r["params"]["stroke_mm"].get<double>();
    const std::string run_id = std::to_string(id);
    const auto samples =
        rows(b.db, "SELECT t_s, position_mm, phase FROM samples WHERE run_id=" + run_id + " ORDER BY seq");
    ASSERT_FALSE(samples.empty());
    // Each stroke at the method's rate: stroke / speed seconds of samples (the accelerations add some).
    const double expected = stroke / kSpeed * kRate;
    for (int phase : {2, 3}) {
      const auto n =
          std::count_if(samples.begin(), samples.end(), [&](const auto& s) { return s[2] == phase; });
      EXPECT_GE(n, 0.95 * expected) << "run " << id << " (" << i + 1 << " in this daemon), phase " << phase;
    }
    // On the sampler's clock: one sample per record period, never two at one time, no gaps.
    double worst_gap_s = 0, least_gap_s = 1e9;
    for (std::size_t k = 1; k < samples.size(); ++k) {
      worst_gap_s = std::max(worst_gap_s, samples[k][0] - samples[k - 1][0]);
      least_gap_s = std::min(least_gap_s, samples[k][0] - samples[k - 1][0]);
    }
    EXPECT_LT(worst_gap_s, 1.5 / kRate) << "run " << id;
    EXPECT_GT(least_gap_s, 0.5 / kRate) << "run " << id;
    // Every frame against the samples: the carried marker's true position is the carriage at the frame's
    // time (the recorded stage position interpolated there), and the gauge's last reading, whose specimen
    // the frame shows, is at most one record period before it.
    const auto frames = rows(b.db, "SELECT t_s, x_mm FROM tracks_truth WHERE run_id=" + run_id +
                                       " AND marker_id=0 ORDER BY frame");
    ASSERT_GT(frames.size(), 20u) << "run " << id;
    double worst_stage_mm = 0, worst_gauge_s = 0;
    for (const auto& f : frames) {
      auto after = std::lower_bound(samples.begin(), samples.end(), f[0],
                                    [](const auto& s, double t) { return s[0] < t; });
      if (after == samples.begin() || after == samples.end()) continue;
      const auto& s1 = *after;
      const auto& s0 = *(after - 1);
      const double w = s1[0] > s0[0] ? (f[0] - s0[0]) / (s1[0] - s0[0]) : 1.0;
      const double stage_mm = s0[1] + w * (s1[1] - s0[1]);
      worst_stage_mm = std::max(worst_stage_mm, std::abs(f[1] - kCarriedOffset - stage_mm));
      const double since_s = s1[0] <= f[0] + 1e-9 ? 0.0 : f[0] - s0[0];
      worst_gauge_s = std::max(worst_gauge_s, since_s);
    }
    std::cout << "run " << id << ": push " << expected << " expected, gaps " << least_gap_s * 1e3 << "-"
              << worst_gap_s * 1e3 << " ms, " << frames.size() << " frames, camera-stage " << worst_stage_mm
              << " mm, frame after gauge " << worst_gauge_s * 1e3 << " ms\n";
    EXPECT_LT(worst_stage_mm, 0.01) << "run " << id;
    EXPECT_LE(worst_gauge_s, 1.0 / kRate + 1e-6) << "run " << id;
  }
}
