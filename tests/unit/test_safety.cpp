// The safety supervisor and the sampler: every limit has a test that trips it, the stop reaches the stage,
// the e-stop is latched, and nothing moves past a limit.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <thread>
#include <vector>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/executor.h"
#include "daemon/record_bus.h"
#include "drivers/sim/sim_gauge.h"
#include "drivers/sim/sim_stage.h"
#include "tests/fixtures/linear_specimen.h"

using namespace metabench;
using daemon::Phase;
using daemon::StepKind;

namespace {

using metabench::testing::LinearSpecimen;

const char* kBench = R"(
[bench]
time = "simulated"
sample_rate_hz = 1000
[safety]
watchdog_ms = 2000
max_force_n = 40
[devices.gauge]
driver = "sim-gauge"
capacity_n = 50
noise_n = 0
[devices.stage]
driver = "sim-stage"
min_mm = 0
max_mm = 50
max_speed_mm_s = 20
[world]
frame_compliance_mm_per_n = 0
contact_mm = 5
)";

struct Collector : daemon::RecordSubscriber {
  std::vector<daemon::SampleRecord> samples;  // read only after the run
  std::vector<daemon::EventRecord> events;
  std::atomic<std::size_t> count{0};  // for other threads during the run
  void onSamples(const daemon::SampleRecord* rows, std::size_t n) override {
    samples.insert(samples.end(), rows, rows + n);
    count += n;
  }
  void onEvent(const daemon::EventRecord& e) override { events.push_back(e); }
};

struct Fixture {
  std::unique_ptr<daemon::Bench> bench;
  daemon::RecordBus bus;
  Collector collector;
  std::atomic<bool> abort{false};

  explicit Fixture(double k = 2.0, const char* text = kBench) {
    bench = std::make_unique<daemon::Bench>(
        config::parseBenchConfig(config::Section::parse(text, "test.toml")), text);
    bench->world()->mount(std::make_shared<LinearSpecimen>(k), 5.0);
    bus.subscribe(&collector);
  }
  drivers::SimStage& stage() { return dynamic_cast<drivers::SimStage&>(bench->stage()); }
  drivers::SimGauge& gauge() { return dynamic_cast<drivers::SimGauge&>(bench->gauge()); }

  daemon::Plan pushPlan(double target_mm, double max_force_n) {
    daemon::Plan plan;
    plan.sample_rate_hz = 1000;
    plan.limits = {max_force_n, 0, 49, 10};
    plan.steps = {daemon::approachStep(20, 5, 0.05, "approach"),
                  daemon::moveStep(Phase::kPush, target_mm, true, 2, "push")};
    return plan;
  }
  daemon::ExecutionResult run(const daemon::Plan& plan) {
    daemon::Executor ex(*bench, bus);
    return ex.execute(1, plan, abort);
  }
};

}  // namespace

TEST(Executor, CompletesAPlanAndRecordsContactAndDeflection) {
  Fixture f(2.0);
  auto r = f.run(f.pushPlan(3.0, 30));
  ASSERT_EQ(r.outcome, daemon::Outcome::kCompleted) << r.error;
  EXPECT_TRUE(r.contact_found);
  // Contact is declared at 0.05 N: 0.025 mm into a 2 N/mm specimen, within one 5 um sampler tick.
  EXPECT_NEAR(r.contact_mm, 5.0 + 0.05 / 2.0 + 0.0025, 0.003);
  ASSERT_FALSE(f.collector.samples.empty());
  const auto& last = f.collector.samples.back();
  EXPECT_NEAR(last.position_mm, r.contact_mm + 3.0, 0.005);
  EXPECT_NEAR(last.force_n, 2.0 * (last.position_mm - 5.0), 0.01);
  // Sequence numbers have no gaps.
  for (std::size_t i = 0; i < f.collector.samples.size(); ++i)
    EXPECT_EQ(f.collector.samples[i].seq, (std::int64_t)i);
  EXPECT_EQ(f.stage().stopCount(), 1);  // the contact stop only
}

TEST(Safety, ForceLimitTripsStopsAndLatches) {
  Fixture f(2.0);
  auto r = f.run(f.pushPlan(10.0, 8.0));  // 2 N/mm * 10 mm = 20 N > 8 N
  ASSERT_EQ(r.outcome, daemon::Outcome::kFailed);
  ASSERT_TRUE(r.trip);
  EXPECT_EQ(r.trip->kind, "force-limit");
  EXPECT_GE(f.stage().stopCount(), 2);
  // The first sample over the limit is the last one recorded, and force never ran away beyond it.
  double max_force = 0;
  for (const auto& s : f.collector.samples) max_force = std::max(max_force, s.force_n);
  EXPECT_GT(max_force, 8.0);
  EXPECT_LT(max_force, 8.0 + 2.0 * 2.0 / 1000 * 2);  // at most a tick or two of travel past the limit
  EXPECT_TRUE(f.bench->safety().estopped());
  // Latched: the next run is refused before anything moves.
  int stops = f.stage().stopCount();
  auto again = f.run(f.pushPlan(1.0, 30));
  EXPECT_EQ(again.outcome, daemon::Outcome::kFailed);
  EXPECT_NE(again.error.find("latched"), std::string::npos);
  EXPECT_EQ(f.stage().stopCount(), stops);
  EXPECT_TRUE(f.bench->safety().resetEstop());
  EXPECT_EQ(f.run(f.pushPlan(1.0, 30)).outcome, daemon::Outcome::kCompleted);
}

TEST(Safety, TravelLimitTrips) {
  Fixture f(0.01);
  auto plan = f.pushPlan(3.0, 30);
  plan.limits.max_position_mm = 6.0;  // the push target (8 mm) is beyond the run window: refused at the move
  auto r = f.run(plan);
  EXPECT_EQ(r.outcome, daemon::Outcome::kFailed);
  EXPECT_NE(r.error.find("outside the run's travel window"), std::string::npos) << r.error;
  // And a position reading outside the window trips even if a move got there.
  daemon::RunLimits limits{30, 0, 6.0, 10};
  f.bench->safety().arm(limits);
  drivers::ForceSample s{0.0, {}, false};
  auto trip = f.bench->safety().check(s, 6.5, std::chrono::steady_clock::now());
  ASSERT_TRUE(trip);
  EXPECT_EQ(trip->kind, "travel-limit");
}

TEST(Safety, OverloadFlagTrips) {
  Fixture f;
  f.bench->safety().arm({30, 0, 49, 10});
  drivers::ForceSample s{1.0, {}, true};
  auto trip = f.bench->safety().check(s, 1.0, std::chrono::steady_clock::now());
  ASSERT_TRUE(trip);
  EXPECT_EQ(trip->kind, "overload");
}

TEST(Safety, StopLatencyIsMeasuredAndSmall) {
  Fixture f;
  using Clock = std::chrono::steady_clock;
  // The figure is measured from the reading's time: a reading taken 3 ms ago reports at least 3 ms, and no
  // more than the time that really passed.
  f.bench->safety().arm({5, 0, 49, 10});
  const auto old_read = Clock::now() - std::chrono::milliseconds(3);
  auto trip = f.bench->safety().check({6.0, {}, false}, 1.0, old_read);
  const double passed_s = std::chrono::duration<double>(Clock::now() - old_read).count();
  ASSERT_TRUE(trip);
  EXPECT_GE(trip->latency_s, 3e-3);
  EXPECT_LE(trip->latency_s, passed_s);
  ASSERT_TRUE(f.bench->safety().resetEstop());

  // The stop is sent inside check(), before it returns: 200 trips, each one stop, each latency at most the
  // time check() took; the median well under the 1 ms a stop deferred to the next 1 kHz sample would cost
  // (250 us leaves room for a loaded machine; the acquisition benchmark measures about 2 us).
  std::vector<double> latencies_s;
  for (int i = 0; i < 200; ++i) {
    f.bench->safety().arm({5, 0, 49, 10});
    const int stops = f.stage().stopCount();
    const auto read = Clock::now();
    auto t = f.bench->safety().check({6.0, {}, false}, 1.0, read);
    const double call_s = std::chrono::duration<double>(Clock::now() - read).count();
    ASSERT_TRUE(t);
    ASSERT_EQ(f.stage().stopCount(), stops + 1) << "trip " << i << ": the stop was not issued in check()";
    EXPECT_GT(t->latency_s, 0.0);
    EXPECT_LE(t->latency_s, call_s);
    latencies_s.push_back(t->latency_s);
    f.bench->safety().disarm();
    ASSERT_TRUE(f.bench->safety().resetEstop());
  }
  std::nth_element(latencies_s.begin(), latencies_s.begin() + 100, latencies_s.end());
  RecordProperty("median_stop_latency_us", std::to_string(latencies_s[100] * 1e6));
  EXPECT_LT(latencies_s[100], 250e-6) << "median stop latency " << latencies_s[100] * 1e6 << " us";

  // On the run's clock: the stage stop is commanded at the very time of the sample that tripped, not one
  // sampler tick (1 ms) later.
  const double t0 = f.bench->clock().now_s();
  auto r = f.run(f.pushPlan(10.0, 8.0));
  ASSERT_EQ(r.outcome, daemon::Outcome::kFailed);
  ASSERT_TRUE(r.trip);
  ASSERT_EQ(r.trip->kind, "force-limit");
  ASSERT_FALSE(f.collector.samples.empty());
  const auto& tripping = f.collector.samples.back();
  EXPECT_GT(tripping.force_n, 8.0);
  EXPECT_NEAR(f.stage().lastStopTime() - t0, tripping.t_s, 1e-4);
}

TEST(Safety, LimitsBeyondTheBenchAreRefusedBeforeStart) {
  Fixture f;
  EXPECT_NE(f.bench->safety().validate({1e6, 0, 10, 5}).find("exceeds the bench force limit 40 N"),
            std::string::npos);
  EXPECT_NE(f.bench->safety().validate({10, 0, 60, 5}).find("exceeds stage"), std::string::npos);
  EXPECT_NE(f.bench->safety().validate({10, 0, 10, 50}).find("speed"), std::string::npos);
  EXPECT_EQ(f.bench->safety().validate({10, 0, 10, 5}), "");
  auto plan = f.pushPlan(3, 1e6);
  auto r = f.run(plan);
  EXPECT_NE(r.error.find("refused"), std::string::npos);
  EXPECT_EQ(f.stage().stopCount(), 0);  // nothing moved, nothing needed stopping
  EXPECT_TRUE(f.collector.samples.empty());
}

TEST(Safety, EstopFromAnotherThreadAbortsARun) {
  Fixture f(0.01);
  auto plan = f.pushPlan(30.0, 30);
  plan.steps[1].speed_mm_s = 0.5;
  std::thread t([&] {
    while (f.collector.count.load() < 200) std::this_thread::yield();
    f.bench->safety().estop("operator pressed stop");
  });
  auto r = f.run(plan);
  t.join();
  EXPECT_EQ(r.outcome, daemon::Outcome::kAborted);
  EXPECT_NE(r.error.find("operator pressed stop"), std::string::npos);
  EXPECT_TRUE(f.bench->safety().estopped());
  EXPECT_FALSE(f.bench->safety().move(1, 1).ok());
}

TEST(Safety, WatchdogTripsWhenTheSamplerIsSilent) {
  std::string text = kBench;
  text.replace(text.find("watchdog_ms = 2000"), 18, "watchdog_ms = 100");
  Fixture f(2.0, text.c_str());
  using Clock = std::chrono::steady_clock;
  f.bench->safety().arm({30, 0, 49, 10});
  // Fed every 10 ms for 400 ms (four times the limit): it stays quiet.
  for (auto until = Clock::now() + std::chrono::milliseconds(400); Clock::now() < until;) {
    f.bench->safety().feedWatchdog();
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_FALSE(f.bench->safety().estopped()) << f.bench->safety().estopReason();
  // Then nobody feeds it: it latches, not before 100 ms of silence (checked for up to 1 s).
  f.bench->safety().feedWatchdog();
  const auto silent_from = Clock::now();
  for (int i = 0; i < 200 && !f.bench->safety().estopped(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const double silent_s = std::chrono::duration<double>(Clock::now() - silent_from).count();
  ASSERT_TRUE(f.bench->safety().estopped());
  EXPECT_GE(silent_s, 0.099);
  EXPECT_EQ(f.bench->safety().lastTrip()->kind, "watchdog");
  EXPECT_GE(f.stage().stopCount(), 1);
}

TEST(Executor, GaugeFaultFailsSafe) {
  Fixture f(0.01);
  auto plan = f.pushPlan(20.0, 30);
  std::thread t([&] {
    while (f.collector.count.load() < 100) std::this_thread::yield();
    f.gauge().injectFault(drivers::Errc::kTimeout, "no reply in 50 ms");
  });
  auto r = f.run(plan);
  t.join();
  EXPECT_EQ(r.outcome, daemon::Outcome::kFailed);
  EXPECT_NE(r.error.find("timeout"), std::string::npos);
  EXPECT_EQ(f.gauge().state(), drivers::DeviceState::kFaulted);
  EXPECT_GE(f.stage().stopCount(), 1);
  // Reconnect: close + open brings it back.
  f.gauge().clearFault();
  f.gauge().close();
  f.gauge().open();
  EXPECT_TRUE(f.gauge().read().ok());
}

TEST(Executor, AbortStopsTheStage) {
  Fixture f(0.01);
  auto plan = f.pushPlan(30.0, 30);
  std::thread t([&] {
    while (f.collector.count.load() < 50) std::this_thread::yield();
    f.abort = true;
  });
  auto r = f.run(plan);
  t.join();
  EXPECT_EQ(r.outcome, daemon::Outcome::kAborted);
  EXPECT_GE(f.stage().stopCount(), 1);
  EXPECT_FALSE(f.bench->safety().estopped());  // an abort is not an emergency stop
}
