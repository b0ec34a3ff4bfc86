// Live tracking during runs: frames from the sim camera go through the tracker into the tracks table, on the
// run's clock, and follow the stage in millimetres.
#include <gtest/gtest.h>

#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <set>
#include <vector>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/executor.h"
#include "daemon/service.h"
#include "daemon/storage.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;

namespace {

const char* kBench = R"(
[bench]
time = "simulated"
sample_rate_hz = 500
[safety]
watchdog_ms = 5000
[devices.gauge]
driver = "sim-gauge"
[devices.stage]
driver = "sim-stage"
max_mm = 50
[devices.camera]
driver = "sim-camera"
fps = 20
marker_ids = [3, 7]
marker_x_mm = [-20, 20]
marker_y_mm = [0, 5]
marker_size_mm = 12
noise_sigma = 2
[tracking]
dictionary = "4x4_50"
marker_size_mm = 12
[world]
contact_mm = 40
)";

daemon::Step hold(double seconds) {
  daemon::Step s;
  s.kind = daemon::StepKind::kHold;
  s.phase = daemon::Phase::kHold;
  s.hold_s = seconds;
  s.label = "hold";
  return s;
}

}  // namespace

TEST(Capture, TracksFollowTheStageOnTheRunClock) {
  const metabench::testing::TestDir dir("capture");
  std::string db_path = (dir / "c.db").string();
  auto root = config::Section::parse(kBench, "bench.toml");
  daemon::Bench bench(config::parseBenchConfig(root), kBench);
  ASSERT_TRUE(bench.tracking().enabled);
  daemon::Storage storage(db_path, {.synchronous_full = false, .inject_fault = nullptr});
  daemon::RecordBus bus;
  daemon::StorageSubscriber sub(storage);
  bus.subscribe(&sub);
  daemon::Executor ex(bench, bus);
  daemon::Plan plan;
  plan.sample_rate_hz = 500;
  plan.limits = {10, 0, 50, 20};
  plan.steps = {daemon::moveStep(daemon::Phase::kSetup, 5, false, 10, "to 5 mm"), hold(1.0),
                daemon::moveStep(daemon::Phase::kSetup, 10, false, 10, "to 10 mm"), hold(1.0)};
  std::atomic<bool> abort{false};
  auto r = ex.execute(1, plan, abort);
  ASSERT_EQ(r.outcome, daemon::Outcome::kCompleted) << r.error;
  storage.flush();

  // Mean marker position in mm during each hold, per marker.
  struct Stat {
    double sum = 0, sum2 = 0;
    int n = 0;
    void add(double v) { sum += v, sum2 += v * v, ++n; }
    double sd() const { return n > 1 ? std::sqrt(std::max(0.0, (sum2 - sum * sum / n) / (n - 1))) : 0.0; }
  };
  std::map<int, Stat> first, second;
  double max_t = 0;
  int rows = 0;
  storage.read([&](sqlite3* db) {
    daemon::Statement holds(db, "SELECT min(t_s), max(t_s) FROM samples WHERE run_id=1 AND phase=5");
    holds.step();
    double run_end = holds.real(1);
    daemon::Statement q(db, "SELECT t_s, marker_id, x_mm, y_mm FROM tracks WHERE run_id=1 ORDER BY frame");
    while (q.step()) {
      ++rows;
      double t = q.real(0);
      max_t = std::max(max_t, t);
      EXPECT_FALSE(q.isNull(2));
      // The holds are 1 s each; the stage is at rest in the second half of each.
      if (t > run_end - 0.5) second[static_cast<int>(q.integer(1))].add(q.real(2));
    }
    daemon::Statement s1(
        db, "SELECT t_s FROM samples WHERE run_id=1 AND phase=5 ORDER BY seq LIMIT 1 OFFSET 250");
    s1.step();
    double mid_first = s1.real(0);
    daemon::Statement q1(db, "SELECT marker_id, x_mm FROM tracks WHERE run_id=1 AND t_s BETWEEN ? AND ?");
    q1.bind(1, mid_first).bind(2, mid_first + 0.5);
    while (q1.step()) first[static_cast<int>(q1.integer(0))].add(q1.real(1));
    EXPECT_LE(max_t, run_end + 0.1);  // tracks sit on the samples' clock
    return 0;
  });
  // 20 fps over ~2.5 s of run, two markers.
  EXPECT_GT(rows, 80);
  for (int id : {3, 7}) {
    ASSERT_GT(first[id].n, 5) << id;
    ASSERT_GT(second[id].n, 5) << id;
    double step_mm = second[id].sum / second[id].n - first[id].sum / first[id].n;
    EXPECT_NEAR(step_mm, 5.0, 0.1) << "marker " << id;
    // At rest a marker stands still in mm too: the scale from the marker size is one scale for the run (the
    // median side of the first observations), not each observation's own noisy side.
    EXPECT_LT(second[id].sd(), 0.01) << "marker " << id;  // 0.025 mm with each observation's own scale
  }
  std::filesystem::remove_all(dir);
}

TEST(Capture, TrackingWithoutACameraIsAConfigError) {
  std::string text = kBench;
  text.erase(text.find("[devices.camera]"), text.find("[tracking]") - text.find("[devices.camera]"));
  auto root = config::Section::parse(text, "bench.toml");
  try {
    daemon::Bench bench(config::parseBenchConfig(root), text);
    FAIL();
  } catch (const config::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("live tracking needs a camera"), std::string::npos) << e.what();
  }
}

TEST(Capture, RealTimeCaptureRunsBesideTheSampler) {
  std::string text = kBench;
  text.replace(text.find("time = \"simulated\""), 18, "time = \"real\"");
  // 10 fps and a 640 x 360 crop of the same view (same pixels per mm): a 100 ms budget per frame to render
  // and track, kept on a loaded 2-core machine.
  text.replace(text.find("fps = 20"), 8, "fps = 10\nwidth = 640\nheight = 360");
  auto root = config::Section::parse(text, "bench.toml");
  daemon::Bench bench(config::parseBenchConfig(root), text);
  struct Collector : daemon::RecordSubscriber {
    std::atomic<int> samples{0};
    std::mutex mutex;
    std::vector<daemon::TrackRecord> tracks, truth;
    std::vector<daemon::EventRecord> events;
    void onSamples(const daemon::SampleRecord*, std::size_t n) override { samples += static_cast<int>(n); }
    void onEvent(const daemon::EventRecord& e) override {
      std::lock_guard lock(mutex);
      events.push_back(e);
    }
    void onTracks(const daemon::TrackRecord* rows, std::size_t n) override {
      std::lock_guard lock(mutex);
      // The sim camera's true centres come with each frame's observations; they are counted apart.
      for (std::size_t i = 0; i < n; ++i) (rows[i].truth ? truth : tracks).push_back(rows[i]);
    }
  } collector;
  daemon::RecordBus bus;
  bus.subscribe(&collector);
  daemon::Executor ex(bench, bus);
  daemon::Plan plan;
  plan.sample_rate_hz = 500;
  plan.limits = {10, 0, 50, 20};
  plan.steps = {hold(1.0)};
  std::atomic<bool> abort{false};
  auto r = ex.execute(1, plan, abort);
  ASSERT_EQ(r.outcome, daemon::Outcome::kCompleted) << r.error;
  // One second at 500 Hz: the sampler kept its rate while the capture thread rendered and tracked frames.
  // (At least 99 % of the 500; a slow start is caught up, so there may be a few more.)
  EXPECT_GE(collector.samples.load(), 495);

  // One second at 10 fps: every one of the 10 frames (an 11th may fall on the end of the hold), numbered
  // 0, 1, 2, ... on the run clock, and both markers found in every frame.
  std::map<std::int64_t, std::set<int>> ids_by_frame;
  std::map<std::int64_t, double> t_by_frame;
  for (const auto& t : collector.tracks) {
    ids_by_frame[t.frame].insert(t.marker_id);
    t_by_frame[t.frame] = t.t_s;
  }
  const auto frames = static_cast<std::int64_t>(ids_by_frame.size());
  RecordProperty("frames", std::to_string(frames));
  RecordProperty("samples", std::to_string(collector.samples.load()));
  EXPECT_GE(frames, 10);
  EXPECT_LE(frames, 11);
  ASSERT_FALSE(ids_by_frame.empty());
  EXPECT_EQ(ids_by_frame.begin()->first, 0);
  EXPECT_EQ(ids_by_frame.rbegin()->first, frames - 1);  // no frame without observations
  for (const auto& [frame, ids] : ids_by_frame) EXPECT_EQ(ids, (std::set<int>{3, 7})) << "frame " << frame;
  EXPECT_EQ(collector.tracks.size(), 2 * ids_by_frame.size());
  // Every frame's truth: both markers, at most a pixel from where the tracker saw them.
  EXPECT_EQ(collector.truth.size(), collector.tracks.size());
  for (const auto& t : collector.truth) {
    for (const auto& m : collector.tracks) {
      if (m.frame == t.frame && m.marker_id == t.marker_id) {
        EXPECT_NEAR(m.x_px, t.x_px, 1.0) << t.frame;
      }
    }
  }
  // In order on the run clock, at the camera's rate over the run (a late grab only shifts one frame).
  for (auto it = std::next(t_by_frame.begin()); it != t_by_frame.end(); ++it)
    EXPECT_GT(it->second, std::prev(it)->second) << "frame " << it->first;
  ASSERT_GE(frames, 2);
  const double mean_period_s = (t_by_frame.rbegin()->second - t_by_frame.begin()->second) / (frames - 1);
  EXPECT_NEAR(mean_period_s, 0.1, 0.01);
  EXPECT_GE(t_by_frame.begin()->second, 0.0);
  EXPECT_LE(t_by_frame.rbegin()->second, 1.1);
  // The run's summary event counts the same.
  bool summary = false;
  for (const auto& e : collector.events) {
    if (e.kind != "tracking") continue;
    EXPECT_EQ(e.detail, std::to_string(frames) + " frames, " + std::to_string(collector.tracks.size()) +
                            " marker observations");
    summary = true;
  }
  EXPECT_TRUE(summary);
}
