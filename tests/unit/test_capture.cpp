// Live tracking during runs: frames from the sim camera go through the tracker into the tracks table, on the
// run's clock, and follow the stage in millimetres.
#include <gtest/gtest.h>

#include <sqlite3.h>
#include <unistd.h>

#include <filesystem>
#include <map>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/executor.h"
#include "daemon/service.h"
#include "daemon/storage.h"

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
  auto dir = std::filesystem::temp_directory_path() / ("metabench-capture-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::string db_path = (dir / "c.db").string();
  std::filesystem::remove(db_path);
  auto root = config::Section::parse(kBench, "bench.toml");
  daemon::Bench bench(config::parseBenchConfig(root), kBench);
  ASSERT_TRUE(bench.tracking().enabled);
  daemon::Storage storage(db_path, {.synchronous_full = false});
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
    double sum = 0;
    int n = 0;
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
      if (t > run_end - 0.5)
        second[static_cast<int>(q.integer(1))].sum += q.real(2), second[q.integer(1)].n++;
    }
    daemon::Statement s1(
        db, "SELECT t_s FROM samples WHERE run_id=1 AND phase=5 ORDER BY seq LIMIT 1 OFFSET 250");
    s1.step();
    double mid_first = s1.real(0);
    daemon::Statement q1(db, "SELECT marker_id, x_mm FROM tracks WHERE run_id=1 AND t_s BETWEEN ? AND ?");
    q1.bind(1, mid_first).bind(2, mid_first + 0.5);
    while (q1.step()) first[static_cast<int>(q1.integer(0))].sum += q1.real(1), first[q1.integer(0)].n++;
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
  auto root = config::Section::parse(text, "bench.toml");
  daemon::Bench bench(config::parseBenchConfig(root), text);
  struct Counter : daemon::RecordSubscriber {
    std::atomic<int> samples{0}, tracks{0};
    void onSamples(const daemon::SampleRecord*, std::size_t n) override { samples += static_cast<int>(n); }
    void onEvent(const daemon::EventRecord&) override {}
    void onTracks(const daemon::TrackRecord*, std::size_t n) override { tracks += static_cast<int>(n); }
  } counter;
  daemon::RecordBus bus;
  bus.subscribe(&counter);
  daemon::Executor ex(bench, bus);
  daemon::Plan plan;
  plan.sample_rate_hz = 500;
  plan.limits = {10, 0, 50, 20};
  plan.steps = {hold(1.0)};
  std::atomic<bool> abort{false};
  auto r = ex.execute(1, plan, abort);
  ASSERT_EQ(r.outcome, daemon::Outcome::kCompleted) << r.error;
  // One second at 500 Hz: the sampler kept its rate while the capture thread rendered and tracked frames.
  EXPECT_GE(counter.samples.load(), 450);
  EXPECT_GE(counter.tracks.load(), 2 * 10);  // two markers, 20 fps, generous for a loaded machine
}
