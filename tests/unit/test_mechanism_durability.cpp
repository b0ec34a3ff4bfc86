// Durability cycling of mechanisms. Without a bench: the observer's per-cycle summary (path error of the
// cycle's own observations after its own alignment, peak handle force, energies, markers seen, untracked
// cycles), its stop rules and its checkpoint. On the simulated bench in simulated time: a four-bar with a
// short hinge life cycled until its path error has grown past the stop threshold, the plan and its refusals,
// and a resumed run that meets the worn print.
#include <gtest/gtest.h>

#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <opencv2/calib3d.hpp>

#include "analysis/tracking/calibration.h"
#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/methods/mechanism_cycles.h"
#include "daemon/service.h"
#include "drivers/camera/sim_camera.h"
#include "sim/mechanism/align.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using namespace metabench::daemon;

namespace {

// Two markers on straight, parallel paths over a 10 mm stroke: marker 0 at (s, 0), marker 1 at (s, 8).
MotionPrediction prediction() {
  MotionPrediction p;
  p.marker_ids = {10, 11};
  p.vertex_keys = {"0_1", "1_1"};
  p.paths.resize(2);
  for (int k = 0; k <= 20; ++k) {
    const double s = 0.5 * k;
    p.s_mm.push_back(s);
    p.paths[0].push_back({s, 0.0});
    p.paths[1].push_back({s, 8.0});
  }
  return p;
}

// One cycle: the push from 0 to 10 mm over 1 s and the return over the next second (100 samples each), with
// the force `k` s on the push and 0.8 k s on the return; `frames` frames per stroke of both markers, marker 1
// `bend` · (s/10)^2 mm off its path across it (a worn mechanism's growing deviation); no frames at all
// without `markers`. feedCycle() returns the cycle's end.
struct CycleFeed {
  double k = 0.1;
  double bend = 0;
  int frames = 10;
  bool markers = true;
};

CycleEnd feedCycle(MechanismCycleObserver& obs, std::int32_t cycle, double& t, std::int64_t& frame,
                   const CycleFeed& f = {}) {
  const double t0 = t;
  for (int i = 0; i < 200; ++i) {
    const bool push = i < 100;
    const double s = push ? 10.0 * i / 99 : 10.0 * (199 - i) / 99;
    SampleRecord r;
    r.cycle = cycle;
    r.phase = push ? Phase::kPush : Phase::kReturn;
    r.deflection_mm = s;
    r.force_n = (push ? 1.0 : 0.8) * f.k * s;
    r.t_s = t0 + 0.01 * i;
    obs.onSample(r);
  }
  t = t0 + 0.01 * 199;
  if (f.markers) {
    for (int j = 0; j < 2 * f.frames; ++j) {
      // Frames inside the sampled span; the travel at that time is linear between samples.
      const double tf = t0 + 0.01 + (1.97 * j) / (2 * f.frames - 1);
      const double u = (tf - t0) / 0.01;
      const int i = static_cast<int>(u);
      const auto at = [](int n) { return n < 100 ? 10.0 * n / 99 : 10.0 * (199 - n) / 99; };
      const double s = at(i) + (u - i) * (at(i + 1) - at(i));
      TrackRecord rows[2];
      for (int m = 0; m < 2; ++m) {
        rows[m].frame = frame;
        rows[m].t_s = tf;
        rows[m].marker_id = 10 + m;
        rows[m].has_mm = true;
        rows[m].x_mm = s;
        rows[m].y_mm = m == 0 ? 0.0 : 8.0 + f.bend * (s / 10) * (s / 10);
      }
      obs.onTracks(rows, 2);
      ++frame;
    }
  }
  return obs.onCycleEnd(cycle, t);
}

// The path error of cycle data as the observer should find it: the same pairs through comparePaths.
double expectedRms(const CycleFeed& f) {
  std::vector<std::vector<Eigen::Vector2d>> predicted(2), measured(2);
  for (int j = 0; j < 2 * f.frames; ++j) {
    const double u = (0.01 + (1.97 * j) / (2 * f.frames - 1)) / 0.01;
    const int i = static_cast<int>(u);
    const auto at = [](int n) { return n < 100 ? 10.0 * n / 99 : 10.0 * (199 - n) / 99; };
    const double s = at(i) + (u - i) * (at(i + 1) - at(i));
    for (int m = 0; m < 2; ++m) {
      predicted[m].push_back({s, m == 0 ? 0.0 : 8.0});
      measured[m].push_back({s, m == 0 ? 0.0 : 8.0 + f.bend * (s / 10) * (s / 10)});
    }
  }
  return sim::mechanism::comparePaths(predicted, measured).path_rms_mm;
}

MechanismCycleCriteria criteria() {
  MechanismCycleCriteria c;
  c.stop_path_rms_mm = 0.2;
  c.stop_drop_pct = 30;
  c.stop_consecutive = 2;
  c.ref_cycles = 3;
  c.track.cycles_only = true;
  c.track.every = 1;
  return c;
}

}  // namespace

TEST(MechanismCycleObserver, SummarisesACycleFromItsOwnObservations) {
  MechanismCycleObserver obs(prediction(), criteria());
  double t = 0;
  std::int64_t frame = 0;
  CycleFeed bent;
  bent.bend = 1.0;
  const CycleEnd end = feedCycle(obs, 0, t, frame, bent);
  const CycleRecord& r = end.row;
  EXPECT_TRUE(end.stop.empty());
  EXPECT_EQ(r.markers_tracked, 2);
  EXPECT_GT(r.path_rms_mm, 0.05);
  EXPECT_NEAR(r.path_rms_mm, expectedRms(bent), 1e-9);
  EXPECT_GE(r.path_max_mm, r.path_rms_mm);
  EXPECT_NEAR(r.handle_force_max_n, 1.0, 1e-12);  // k s at the end of the push
  // Work on the push: k s^2 / 2 = 5 N mm; back on the return 0.8 of it.
  EXPECT_NEAR(r.energy_in_mj, 5.0, 1e-9);
  EXPECT_NEAR(r.energy_out_mj, 4.0, 1e-9);
  EXPECT_NEAR(r.hysteresis_mj, 1.0, 1e-9);
  // A mechanism does not snap: the spring's columns stay empty.
  EXPECT_FALSE(r.snapped.has_value());
  EXPECT_TRUE(std::isnan(r.charge_force_n));
  EXPECT_TRUE(std::isnan(r.trigger_force_n));
  EXPECT_TRUE(std::isnan(r.stroke_mm));
  // Straight paths seen where predicted: no error after the alignment.
  const CycleEnd exact = feedCycle(obs, 1, t, frame);
  EXPECT_LT(exact.row.path_rms_mm, 1e-9);
  auto results = obs.results();
  auto value = [&](const char* name) -> double {
    for (const auto& row : results)
      if (row.name == name) return row.value.value_or(NAN);
    return NAN;
  };
  EXPECT_NEAR(value("path_rms_mm"), expectedRms(bent), 1e-9);  // cycle 0's
  EXPECT_EQ(value("cycles_completed"), 1);
  EXPECT_NEAR(value("last_path_rms_mm"), 0, 1e-9);
  EXPECT_EQ(value("markers_tracked"), 2);
}

TEST(MechanismCycleObserver, UntrackedCyclesHaveNoPathErrorAndFramesAfterACycleBelongToTheNext) {
  MechanismCycleCriteria c = criteria();
  c.track.every = 2;  // cycles 0, 2, 4, ...
  MechanismCycleObserver obs(prediction(), c);
  double t = 0;
  std::int64_t frame = 0;
  feedCycle(obs, 0, t, frame);
  CycleFeed none;
  none.markers = false;
  const CycleEnd untracked = feedCycle(obs, 1, t, frame, none);
  EXPECT_TRUE(untracked.stop.empty());  // no markers is fine where the camera did not look
  EXPECT_TRUE(std::isnan(untracked.row.path_rms_mm));
  EXPECT_EQ(untracked.row.markers_tracked, -1);
  EXPECT_NEAR(untracked.row.handle_force_max_n, 1.0, 1e-12);
  // A frame stamped after cycle 2's end waits for cycle 3; cycle 2 is judged by its own.
  CycleFeed bent;
  bent.bend = 1.0;
  feedCycle(obs, 2, t, frame, bent);
  TrackRecord late[2];
  for (int m = 0; m < 2; ++m) {
    late[m].t_s = t + 0.5;
    late[m].marker_id = 10 + m;
    late[m].has_mm = true;
    late[m].x_mm = 5;
    late[m].y_mm = m * 8 + 3;  // far off: it would show in a cycle's error
  }
  obs.onTracks(late, 2);
  // The truth rows of the simulated bench and other markers are not observations of the specimen.
  TrackRecord others[2];
  others[0].truth = true;
  others[0].marker_id = 10;
  others[0].has_mm = true;
  others[1].marker_id = 45;
  others[1].has_mm = true;
  obs.onTracks(others, 2);
  const CycleEnd untracked3 = feedCycle(obs, 3, t, frame, none);
  EXPECT_TRUE(std::isnan(untracked3.row.path_rms_mm));
  const CycleEnd tracked4 = feedCycle(obs, 4, t, frame);
  EXPECT_LT(tracked4.row.path_rms_mm, 1e-9);  // the late frame went with cycle 3, untracked
  EXPECT_EQ(tracked4.row.markers_tracked, 2);
}

TEST(MechanismCycleObserver, StopRules) {
  double t = 0;
  std::int64_t frame = 0;
  CycleFeed bent;
  bent.bend = 3.0;
  ASSERT_GT(expectedRms(bent), 0.2);
  {
    // Path error above the threshold for two tracked cycles in a row; an untracked cycle in between neither
    // counts nor breaks the run. Cycle 0 does not count.
    MechanismCycleCriteria c = criteria();
    c.track.every = 2;
    MechanismCycleObserver obs(prediction(), c);
    EXPECT_TRUE(feedCycle(obs, 0, t, frame, bent).stop.empty());
    CycleFeed none;
    none.markers = false;
    EXPECT_TRUE(feedCycle(obs, 1, t, frame, none).stop.empty());
    EXPECT_TRUE(feedCycle(obs, 2, t, frame, bent).stop.empty());
    EXPECT_TRUE(feedCycle(obs, 3, t, frame, none).stop.empty());
    const CycleEnd end = feedCycle(obs, 4, t, frame, bent);
    EXPECT_EQ(end.stop, "path_error");
    EXPECT_NE(end.detail.find("2 tracked cycles in a row"), std::string::npos) << end.detail;
  }
  {
    // A low one between resets the run of them.
    MechanismCycleObserver obs(prediction(), criteria());
    feedCycle(obs, 0, t, frame);
    EXPECT_TRUE(feedCycle(obs, 1, t, frame, bent).stop.empty());
    EXPECT_TRUE(feedCycle(obs, 2, t, frame).stop.empty());
    EXPECT_TRUE(feedCycle(obs, 3, t, frame, bent).stop.empty());
    EXPECT_EQ(feedCycle(obs, 4, t, frame, bent).stop, "path_error");
  }
  {
    // Off with stop_path_rms_mm = 0.
    MechanismCycleCriteria c = criteria();
    c.stop_path_rms_mm = 0;
    MechanismCycleObserver obs(prediction(), c);
    for (int cycle = 0; cycle < 5; ++cycle) EXPECT_TRUE(feedCycle(obs, cycle, t, frame, bent).stop.empty());
  }
  {
    // A tracked cycle without a marker stops at once.
    MechanismCycleObserver obs(prediction(), criteria());
    feedCycle(obs, 0, t, frame);
    CycleFeed none;
    none.markers = false;
    const CycleEnd end = feedCycle(obs, 1, t, frame, none);
    EXPECT_EQ(end.stop, "no_markers");
    EXPECT_EQ(end.row.markers_tracked, 0);
  }
  {
    // The peak handle force drops below 70 % of the mean of cycles 1..3 for two cycles in a row.
    MechanismCycleObserver obs(prediction(), criteria());
    feedCycle(obs, 0, t, frame);
    for (int cycle = 1; cycle <= 3; ++cycle) EXPECT_TRUE(feedCycle(obs, cycle, t, frame).stop.empty());
    EXPECT_NEAR(obs.reference(), 1.0, 1e-12);
    CycleFeed weak;
    weak.k = 0.06;
    EXPECT_TRUE(feedCycle(obs, 4, t, frame, weak).stop.empty());
    const CycleEnd end = feedCycle(obs, 5, t, frame, weak);
    EXPECT_EQ(end.stop, "force_drop");
    EXPECT_NEAR(end.row.handle_force_max_n, 0.6, 1e-12);
  }
  {
    MechanismCycleCriteria c = criteria();
    c.max_duration_s = 5;
    MechanismCycleObserver obs(prediction(), c);
    double t0 = 0;
    EXPECT_TRUE(feedCycle(obs, 0, t0, frame).stop.empty());
    EXPECT_TRUE(feedCycle(obs, 1, t0, frame).stop.empty());
    EXPECT_EQ(feedCycle(obs, 2, t0, frame).stop, "duration");  // t = 5.97 s
  }
}

TEST(MechanismCycleObserver, ARestoredObserverDecidesLikeOneThatNeverStopped) {
  CycleFeed bent;
  bent.bend = 3.0;
  auto feed = [&](MechanismCycleObserver& obs, int cycle, double& t, std::int64_t& frame) {
    CycleFeed f;
    if (cycle >= 6) f = bent;  // worn from cycle 6 on
    f.k = cycle >= 6 ? 0.09 : 0.1;
    return feedCycle(obs, cycle, t, frame, f);
  };
  MechanismCycleObserver straight(prediction(), criteria());
  double t = 0;
  std::int64_t frame = 0;
  nlohmann::json at6;
  int stopped = -1;
  for (int cycle = 0; cycle < 20 && stopped < 0; ++cycle) {
    if (!feed(straight, cycle, t, frame).stop.empty()) stopped = cycle;
    if (cycle == 6) at6 = straight.state();  // after the first of two high path errors
  }
  ASSERT_EQ(stopped, 7);
  // Through JSON text, as the checkpoint is stored.
  MechanismCycleObserver resumed(prediction(), criteria());
  resumed.restore(nlohmann::json::parse(at6.dump()));
  double t2 = 0;
  std::int64_t frame2 = 0;
  const CycleEnd end = feed(resumed, 7, t2, frame2);
  EXPECT_EQ(end.stop, "path_error");
  auto a = straight.results(), b = resumed.results();
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].name, b[i].name);
    ASSERT_EQ(a[i].value.has_value(), b[i].value.has_value()) << a[i].name;
    if (a[i].value) {
      EXPECT_NEAR(*a[i].value, *b[i].value, 1e-12) << a[i].name;
    }
  }
  EXPECT_THROW(resumed.restore(nlohmann::json::array()), std::runtime_error);
}

// On the simulated bench.

namespace {

const std::filesystem::path& tempDir() {
  static const metabench::testing::TestDir dir("mechdur");
  return dir.path();
}

// The bench of test_motion_method (four-bar in view, a carried marker), with hinges that wear out quickly.
const std::string kBase =
    "[bench]\ntime = \"simulated\"\nsample_rate_hz = 200\nframe_compliance_mm_per_n = 0.002\n"
    "[safety]\nwatchdog_ms = 5000\nmax_force_n = 45\n[devices.gauge]\ndriver = \"sim-gauge\"\n"
    "capacity_n = 50\nnoise_n = 0.003\nmax_rate_hz = 20000\n[devices.stage]\ndriver = \"sim-stage\"\n"
    "max_mm = 50\nmax_speed_mm_s = 20\naccel_mm_s2 = 200\nstop_decel_mm_s2 = 2000\n"
    "[devices.camera]\ndriver = \"sim-camera\"\nfps = 30\nmarker_ids = [45]\nmarker_x_mm = [-100]\n"
    "marker_y_mm = [-60]\nmarker_size_mm = 6\nnoise_sigma = 2\ntilt_deg = 12\nspecimen_y_mm = 0\n"
    "view_x_mm = 0\nview_y_mm = 30\n[world]\ncontact_mm = 20\nmech_fatigue_life_cycles = 16\n"
    "mech_fatigue_scatter_pct = 20\nmech_fatigue_compliance_mm_per_n = 1\n";

std::string writeCalibration(const std::filesystem::path& dir) {
  auto bench = std::make_unique<daemon::Bench>(
      config::parseBenchConfig(config::Section::parse(kBase, "bench")), kBase);
  auto* cam = dynamic_cast<drivers::SimCamera*>(bench->camera());
  std::vector<cv::Point2d> px, mm;
  for (double x = -80; x <= 120; x += 40) {
    for (double y = -40; y <= 100; y += 35) {
      mm.push_back({x, y});
      px.push_back(cam->project({x, y}));
    }
  }
  analysis::tracking::CameraCalibration cal;
  cal.image_size = cam->resolution();
  cal.distortion = {0, 0, 0, 0, 0};
  cv::Mat h = cv::findHomography(px, mm, 0);
  cv::Matx33d hx;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) hx(r, c) = h.at<double>(r, c);
  cal.plane_px_to_mm = hx;
  const std::string path = (dir / "plane.yml").string();
  analysis::tracking::saveCalibration(cal, path);
  return path;
}

std::string benchText(const std::string& extra = "") {
  static const std::string cal = writeCalibration(tempDir());
  return kBase + extra + "[tracking]\ndictionary = \"4x4_50\"\ncalibration = \"" + cal + "\"\n";
}

std::unique_ptr<daemon::Service> service(const std::string& name, const std::string& text = benchText()) {
  const std::string db = (tempDir() / (name + ".db")).string();
  for (const char* ext : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(db + ext);
  auto bench =
      std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "bench")), text);
  return std::make_unique<daemon::Service>(std::move(bench), db);
}

std::string fourBar() {
  std::ifstream in(std::string(METABENCH_SOURCE_DIR) + "/config/mechanisms/four_bar.json");
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::int64_t addFourBar(daemon::Service& s) {
  return s.addSpecimen({{"type", "mechanism"},
                        {"label", "FOUR-BAR"},
                        {"design", fourBar()},
                        {"params", {{"cell_size_mm", 20}, {"marker_id_base", 10}}}})["id"];
}

std::vector<double> column(const nlohmann::json& page, const std::string& name) {
  const auto& columns = page["columns"];
  const auto it = std::find(columns.begin(), columns.end(), name);
  EXPECT_NE(it, columns.end()) << name;
  const auto k = static_cast<std::size_t>(it - columns.begin());
  std::vector<double> out;
  for (const auto& row : page["rows"]) out.push_back(row[k].is_number() ? row[k].get<double>() : NAN);
  return out;
}

double result(const nlohmann::json& run, const std::string& name, const char* source = "measured") {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

}  // namespace

TEST(MechanismDurability, AFourBarWithShortLivedHingesStopsWhenItsPathErrorGrows) {
  auto s = service("wear");
  const std::int64_t specimen = addFourBar(*s);
  auto run = s->submitRun({{"method", "durability"},
                           {"specimen", specimen},
                           {"params",
                            {{"cycles", 300},
                             {"stop_path_rms_mm", 0.1},
                             {"stop_consecutive", 2},
                             {"track_every", 2},
                             {"frames_per_cycle", 12}}}});
  const std::int64_t id = run["id"];
  run = s->waitRun(id, 280);
  ASSERT_EQ(run["state"], "completed") << run.dump(1);
  EXPECT_EQ(run["stop_reason"], "path_error");
  const std::int64_t last = run["cycles"]["last_completed"];
  EXPECT_GE(last, 4);
  EXPECT_LT(last, 300);
  EXPECT_EQ(result(run, "cycles_completed"), last);

  const auto page = s->runCycles(id, -1, 100000);
  ASSERT_EQ(page["rows"].size(), static_cast<std::size_t>(last + 1));
  const auto rms = column(page, "path_rms_mm"), peak = column(page, "handle_force_max_n"),
             markers = column(page, "markers_tracked"), charge = column(page, "charge_force_n"),
             snapped = column(page, "snapped"), hysteresis = column(page, "hysteresis_mj"),
             path_max = column(page, "path_max_mm");
  std::vector<double> tracked;
  for (std::int64_t c = 0; c <= last; ++c) {
    const auto k = static_cast<std::size_t>(c);
    // Every other cycle is tracked (track_every = 2); the others have no path error and no marker count.
    if (c % 2 == 0) {
      EXPECT_EQ(markers[k], 4) << c;
      EXPECT_TRUE(std::isfinite(rms[k])) << c;
      EXPECT_GE(path_max[k], rms[k]) << c;
      tracked.push_back(rms[k]);
    } else {
      EXPECT_TRUE(std::isnan(rms[k])) << c;
      EXPECT_TRUE(std::isnan(markers[k])) << c;
    }
    // A mechanism has no charge force or snap; its peak force and energies are there on every cycle.
    EXPECT_TRUE(std::isnan(charge[k])) << c;
    EXPECT_TRUE(std::isnan(snapped[k])) << c;
    EXPECT_GT(peak[k], 0.5) << c;
    EXPECT_GT(hysteresis[k], 0) << c;
  }
  // The growth: cycle 0 is as the new print's truth has it, the path error climbs as the hinges wear and
  // the last two tracked cycles are past the threshold.
  EXPECT_NEAR(rms[0], result(run, "path_rms_mm", "sim_truth"), 0.03);
  EXPECT_LT(rms[0], 0.08);
  ASSERT_GE(tracked.size(), 3u);
  EXPECT_GT(tracked[tracked.size() - 1], 0.1);
  EXPECT_GT(tracked[tracked.size() - 2], 0.1);
  EXPECT_GT(tracked.back(), 1.8 * tracked.front());
  for (std::size_t i = 1; i < tracked.size(); ++i) EXPECT_GT(tracked[i], tracked[i - 1] - 0.01) << i;
  // The worn hinges carry less: the peak handle force has fallen.
  EXPECT_LT(peak.back(), 0.92 * peak.front());
  EXPECT_NEAR(result(run, "handle_force_max_n"), peak.front(), 1e-9);
  EXPECT_NEAR(result(run, "handle_force_max_n"), result(run, "handle_force_max_n", "predicted"),
              0.1 * result(run, "handle_force_max_n", "predicted"));
  EXPECT_NEAR(result(run, "last_path_rms_mm"), tracked.back(), 1e-9);
  EXPECT_GT(result(run, "handle_force_drop_pct"), 5);
  // The print on the bench has worn and was re-solved for it.
  const auto truth = s->bench().world()->specimenTruth();
  EXPECT_LT(truth.at("hinge_share"), 0.9);
  EXPECT_GE(truth.at("wear_resolves"), 2);

  // The camera looked only during the tracked cycles, at about 12 frames each.
  std::vector<double> ends;
  for (const auto& row : page["rows"]) ends.push_back(row[1].get<double>());
  auto frames = s->storage().read([&](sqlite3* db) {
    std::vector<double> t;
    daemon::Statement q(db,
                        ("SELECT DISTINCT t_s FROM tracks_truth WHERE run_id=" + std::to_string(id)).c_str());
    while (q.step()) t.push_back(q.real(0));
    return t;
  });
  const auto tracked_cycles = static_cast<double>(tracked.size());
  EXPECT_GE(frames.size(), 10 * tracked_cycles);
  EXPECT_LE(frames.size(), 15 * tracked_cycles);
  for (double t : frames) {
    const auto it = std::lower_bound(ends.begin(), ends.end(), t);
    ASSERT_NE(it, ends.end()) << t;
    EXPECT_EQ((it - ends.begin()) % 2, 0) << "a frame at " << t << " s in an untracked cycle";
  }
  // The plan carries the schedule; the report data the mechanism's figures.
  auto plan = s->storage().read([&](sqlite3* db) {
    daemon::Statement q(db, ("SELECT plan FROM runs WHERE id=" + std::to_string(id)).c_str());
    q.step();
    return nlohmann::json::parse(q.text(0));
  });
  EXPECT_EQ(plan["track"]["every"], 2);
  EXPECT_NEAR(plan["track"]["frame_rate_hz"].get<double>(), 12 / (2 * 9.6467 / 5), 0.01);
  EXPECT_EQ(plan["dry_run"]["tracked_cycles"], 151);
  auto data = s->reportData(id);
  EXPECT_EQ(data["kind"], "durability");
  EXPECT_EQ(data["specimen_kind"], "mechanism");
  EXPECT_EQ(data["stop_path_rms_mm"], 0.1);
  EXPECT_NEAR(data["reference_handle_force_n"].get<double>(), result(run, "reference_handle_force_n"), 1e-12);
  EXPECT_EQ(column(data["cycles"], "path_rms_mm").size(), static_cast<std::size_t>(last + 1));
}

TEST(MechanismDurability, ParametersOfTheOtherKindAndBenchesWithoutACameraAreRefused) {
  auto s = service("refused");
  const std::int64_t mech = addFourBar(*s);
  const std::int64_t spring = s->addSpecimen({{"type", "bistable_spring"}})["id"];
  auto refused = [&](std::int64_t specimen, nlohmann::json params, const std::string& why) {
    try {
      s->submitRun({{"method", "durability"}, {"specimen", specimen}, {"params", std::move(params)}});
      ADD_FAILURE() << "queued: " << why;
    } catch (const ApiError& e) {
      EXPECT_EQ(e.status(), 422);
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << e.what();
    }
  };
  refused(mech, {{"cycles", 10}, {"travel_mm", 3}},
          "'travel_mm' of the durability method applies to bistable springs");
  refused(spring, {{"cycles", 10}, {"stop_path_rms_mm", 0.1}}, "applies to mechanisms");
  refused(mech, {{"stop_path_rms_mm", 0.1}}, "'cycles' is required");
  refused(mech, {{"cycles", 10}, {"rest_mm", 45}}, "leaves the stage travel");
  // A word for the schedule.
  auto run = s->submitRun({{"method", "durability"},
                           {"specimen", mech},
                           {"params", {{"cycles", 2}, {"track_every", "log"}, {"frames_per_cycle", 6}}}});
  run = s->waitRun(run["id"], 120);
  EXPECT_EQ(run["state"], "completed");
  EXPECT_EQ(run["stop_reason"], "cycles_done");
  EXPECT_EQ(run["params"]["track_every"], 0);
  // The method says it tests mechanisms.
  bool listed = false;
  for (const auto& m : s->methodsInfo()) {
    if (m["name"] != "durability") continue;
    for (const auto& t : m["cell_types"]) listed = listed || t == "mechanism";
  }
  EXPECT_TRUE(listed);
  // Without a camera it cannot track.
  auto plain = service("nocamera", kBase);
  const std::int64_t id = addFourBar(*plain);
  try {
    plain->submitRun({{"method", "durability"}, {"specimen", id}, {"params", {{"cycles", 5}}}});
    ADD_FAILURE() << "queued without a camera";
  } catch (const ApiError& e) {
    EXPECT_NE(std::string(e.what()).find("camera"), std::string::npos) << e.what();
  }
}

TEST(MechanismDurability, AResumedRunMeetsTheWornPrint) {
  const std::string text = benchText();
  daemon::Bench bench(config::parseBenchConfig(config::Section::parse(text, "bench")), text);
  sim::CellSpec cell;
  cell.type = "mechanism";
  cell.design = fourBar();
  cell.params = {{"cell_size_mm", 20}, {"marker_id_base", 10}};
  cell = sim::cellType("mechanism").resolve(cell);
  daemon::SpecimenInfo specimen;
  specimen.id = 3;
  specimen.label = "FOUR-BAR";
  specimen.cell_type = cell.type;
  specimen.model = cell.model;
  specimen.params = cell.params;
  specimen.design = cell.design;
  const daemon::Method* method = daemon::findMethod("durability");
  const daemon::Prepared prepared = method->prepare(specimen, {{"cycles", 100}}, bench);
  method->mount(specimen, prepared, bench, nullptr);
  auto fresh = bench.world()->specimenTruth();
  EXPECT_EQ(fresh.at("hinge_damage_1_1"), 0);
  daemon::ResumePoint resume;
  resume.next_cycle = 6;
  method->mount(specimen, prepared, bench, &resume);
  auto worn = bench.world()->specimenTruth();
  // Six full strokes at the reference amplitude (short by the pin's small lag): 6 / life each.
  for (const char* cell_key : {"1_1", "2_1"}) {
    const double life = worn.at(std::string("hinge_life_") + cell_key);
    EXPECT_NEAR(worn.at(std::string("hinge_damage_") + cell_key), 6 / life, 0.05 * 6 / life) << cell_key;
  }
  EXPECT_EQ(worn.at("wear_resolves"), 1);
  EXPECT_LT(worn.at("hinge_share"), 0.95);
  // Mounted again for a fresh run, it is a new print.
  method->mount(specimen, prepared, bench, nullptr);
  EXPECT_EQ(bench.world()->specimenTruth().at("hinge_damage_1_1"), 0);
}

TEST(MechanismDurability, AnInterruptedRunResumesWithContiguousCyclesAndFrames) {
  std::atomic<bool> failing{false};
  daemon::StorageOptions options;
  options.retry_pauses_s = {0.01, 0.01};
  options.retry_interval_s = 0.05;
  options.inject_fault = [&] { return failing.load(); };
  const std::string db = (tempDir() / "resume.db").string();
  for (const char* ext : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(db + ext);
  const std::string text = benchText();
  auto s = std::make_unique<daemon::Service>(
      std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "bench")), text),
      db, options);
  const std::int64_t specimen = addFourBar(*s);
  const std::int64_t id =
      s->submitRun({{"method", "durability"},
                    {"specimen", specimen},
                    {"params", {{"cycles", 1000}, {"track_every", 1}, {"frames_per_cycle", 6}}}})["id"];
  auto waitFor = [&](std::int64_t cycles) {
    for (int i = 0; i < 3000; ++i) {
      auto live = s->live(id, 1LL << 62, 20);
      if (live.contains("cycle") && live["cycle"]["done"].get<std::int64_t>() >= cycles) return;
      // Not started yet (mounting the print solves its drives) or between its executions.
      if (!live["active"].get<bool>() || live["state"] != "running")
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    FAIL() << "run " << id << " did not reach cycle " << cycles;
  };
  waitFor(3);
  failing = true;
  for (int i = 0; i < 500 && !s->storage().faulted(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_TRUE(s->storage().faulted());
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  failing = false;
  auto run = s->waitRun(id, 60);
  ASSERT_EQ(run["state"], "interrupted") << run.dump();
  const std::int64_t stopped = run["cycles"]["last_completed"];
  s->resumeRun(id);
  waitFor(stopped + 3);
  s->abortRun(id);
  run = s->waitRun(id, 60);
  EXPECT_EQ(run["state"], "aborted") << run.dump(1);
  auto scalar = [&](const std::string& sql) {
    return s->storage().read([&](sqlite3* db) {
      daemon::Statement q(db, sql.c_str());
      return q.step() ? q.integer(0) : std::int64_t{-1};
    });
  };
  const std::string where = " WHERE run_id=" + std::to_string(id);
  EXPECT_EQ(scalar("SELECT count(*) FROM cycles" + where),
            scalar("SELECT max(cycle) FROM cycles" + where) + 1);
  EXPECT_GE(scalar("SELECT max(cycle) FROM cycles" + where), stopped + 3);
  // Every tracked cycle after the resume has its path error, and no frame number was used twice: the frames
  // stored are all the frames both executions grabbed.
  EXPECT_EQ(scalar("SELECT count(*) FROM cycles" + where + " AND cycle>" + std::to_string(stopped) +
                   " AND path_rms_mm IS NULL"),
            0);
  std::int64_t grabbed = 0;
  for (const auto& e : run["events"]) {
    if (e["kind"] != "tracking") continue;
    grabbed += std::atoll(e["detail"].get<std::string>().c_str());
  }
  EXPECT_GT(grabbed, 0);
  EXPECT_EQ(scalar("SELECT count(DISTINCT frame) FROM tracks_truth" + where), grabbed);
}
