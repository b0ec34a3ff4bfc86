// Safety is independent of what a method records: the supervisor checks readings at the bench rate, the dry
// run refuses speeds whose stop distance could overshoot a limit, stale readings trip, and the newest reading
// is what status shows.
#include <gtest/gtest.h>

#include <cmath>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/executor.h"
#include "daemon/record_bus.h"
#include "drivers/sim/sim_gauge.h"
#include "drivers/sim/sim_stage.h"
#include "tests/fixtures/linear_specimen.h"

using namespace metabench;
using daemon::Phase;

namespace {

std::string benchText(double bench_rate_hz) {
  return R"(
[bench]
time = "simulated"
sample_rate_hz = )" +
         std::to_string(bench_rate_hz) + R"(
[safety]
watchdog_ms = 5000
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
}

struct Collector : daemon::RecordSubscriber {
  std::vector<daemon::SampleRecord> samples;
  std::vector<daemon::EventRecord> events;
  void onSamples(const daemon::SampleRecord* rows, std::size_t n) override {
    samples.insert(samples.end(), rows, rows + n);
  }
  void onEvent(const daemon::EventRecord& e) override { events.push_back(e); }
};

struct Rig {
  std::string text;
  std::unique_ptr<daemon::Bench> bench;
  daemon::RecordBus bus;
  Collector collector;
  std::atomic<bool> abort{false};

  Rig(double k_n_per_mm, double bench_rate_hz) : text(benchText(bench_rate_hz)) {
    bench = std::make_unique<daemon::Bench>(
        config::parseBenchConfig(config::Section::parse(text, "test.toml")), text);
    bench->world()->mount(std::make_shared<metabench::testing::LinearSpecimen>(k_n_per_mm), 5.0);
    bus.subscribe(&collector);
  }
  daemon::ExecutionResult run(const daemon::Plan& plan) {
    daemon::Executor ex(*bench, bus);
    return ex.execute(1, plan, abort);
  }
};

daemon::Plan approachAndPush(double record_rate_hz, double speed_mm_s, double push_mm, double max_force_n) {
  daemon::Plan plan;
  plan.sample_rate_hz = record_rate_hz;
  plan.limits = {max_force_n, 0, 49, 10};
  plan.steps = {daemon::approachStep(20, speed_mm_s, 0.05, "approach"),
                daemon::moveStep(Phase::kPush, push_mm, true, speed_mm_s, "push")};
  return plan;
}

}  // namespace

TEST(SafetyRate, ARecordingRateOfOneHertzStillFindsContactAtTheBenchRate) {
  // 1 Hz recording at 2 mm/s: a sampler at the recording rate would move 2 mm (4 N on 2 N/mm) between
  // readings and declare contact far too late.
  Rig rig(2.0, 1000);
  auto r = rig.run(approachAndPush(1.0, 2.0, 3.0, 30));
  ASSERT_EQ(r.outcome, daemon::Outcome::kCompleted) << r.error;
  ASSERT_TRUE(r.contact_found);
  double contact_force = 2.0 * (r.contact_mm - 5.0);
  EXPECT_LT(contact_force, 0.05 + 2.0 * 2.0 / 1000 * 2) << "contact declared at " << contact_force << " N";
  // The method still gets what it asked for: about one recorded sample per second (approach ~0.5 s, push
  // 1.5 s, stops), not one per check.
  EXPECT_GE(rig.collector.samples.size(), 1u);
  EXPECT_LE(rig.collector.samples.size(), 8u);
}

TEST(SafetyRate, ForceLimitHoldsWhateverTheRecordingRate) {
  for (double record_hz : {1e-3, 1.0, 50.0, 1000.0}) {
    Rig rig(2.0, 1000);
    auto r = rig.run(approachAndPush(record_hz, 2.0, 10.0, 8.0));  // 20 N wanted, 8 N limit
    ASSERT_EQ(r.outcome, daemon::Outcome::kFailed) << record_hz;
    ASSERT_TRUE(r.trip) << record_hz;
    EXPECT_EQ(r.trip->kind, "force-limit");
    // The reading that tripped is the last one recorded, and it is within two checks' travel of the limit.
    ASSERT_FALSE(rig.collector.samples.empty());
    double tripped = rig.collector.samples.back().force_n;
    EXPECT_GT(tripped, 8.0);
    EXPECT_LT(tripped, 8.0 + 2.0 * 2.0 / 1000 * 2) << "record rate " << record_hz << " Hz";
    // And once stopped, the force did not run on far: the world's force now.
    double now = 2.0 * (rig.bench->stage().status().value().position_mm - 5.0);
    EXPECT_LT(now, 8.0 + 2.0 * rig.bench->safety().stopDistance(2.0, 1000).total() + 0.01);
  }
}

TEST(SafetyRate, DryRunRefusesSpeedsThatCouldOvershootBetweenChecks) {
  // Bench checked at only 10 Hz: at 5 mm/s the stage travels 0.5 mm between checks; on a 20 N/mm specimen
  // that is 10 N past a 30 N limit, beyond the 10 % margin.
  Rig slow(20.0, 10);
  auto plan = approachAndPush(10, 5.0, 1.0, 30);
  plan.max_stiffness_n_per_mm = 20.0;
  std::string why = daemon::checkPlan(plan, *slow.bench);
  EXPECT_NE(why.find("overshoot"), std::string::npos) << why;
  EXPECT_NE(why.find("sample_rate_hz"), std::string::npos) << why;
  // The executor applies the same rule: nothing moves.
  auto r = slow.run(plan);
  EXPECT_EQ(r.outcome, daemon::Outcome::kFailed);
  EXPECT_NE(r.error.find("refused"), std::string::npos) << r.error;
  EXPECT_TRUE(slow.collector.samples.empty());
  // At 1 kHz the same plan passes: 5 um between checks, braking 6 um, latency 10 um -> 0.4 N.
  Rig fast(20.0, 1000);
  EXPECT_EQ(daemon::checkPlan(plan, *fast.bench), "");
  // Slower is fine at 10 Hz too: 0.05 mm/s -> 0.005 mm between checks -> 0.1 N.
  auto gentle = approachAndPush(10, 0.05, 0.1, 30);
  gentle.max_stiffness_n_per_mm = 20.0;
  EXPECT_EQ(daemon::checkPlan(gentle, *slow.bench), "");
}

TEST(SafetyRate, StopDistanceUsesTheStagesOwnStoppingFigures) {
  Rig rig(1.0, 1000);
  // sim-stage defaults: stop deceleration 2000 mm/s^2, latency 2 ms.
  auto d = rig.bench->safety().stopDistance(10.0, 1000);
  EXPECT_DOUBLE_EQ(d.between_checks_mm, 0.01);
  EXPECT_DOUBLE_EQ(d.latency_mm, 10.0 * 0.002);
  EXPECT_DOUBLE_EQ(d.braking_mm, 100.0 / (2 * 2000));
}

TEST(SafetyRate, AStaleReadingTrips) {
  Rig rig(1.0, 1000);
  daemon::RunLimits limits{30, 0, 49, 10};
  rig.bench->safety().arm(limits);
  drivers::ForceSample s{1.0, {}, false};
  EXPECT_FALSE(rig.bench->safety().check(s, 1.0, std::chrono::steady_clock::now(), 0.01));
  auto trip = rig.bench->safety().check(s, 1.0, std::chrono::steady_clock::now(), 0.5);  // 500 ms old
  ASSERT_TRUE(trip);
  EXPECT_EQ(trip->kind, "stale-reading");
  EXPECT_TRUE(rig.bench->safety().estopped());
}

TEST(SafetyRate, RecoveryLimitsAllowAnOverloadedStartButNoRise) {
  Rig rig(1.0, 1000);
  daemon::RunLimits limits{40, 0, 49, 1};
  limits.recovery_ceiling_n = 56;
  rig.bench->safety().arm(limits);
  drivers::ForceSample loaded{55.0, {}, true};  // over the run limit, overload flag set
  EXPECT_FALSE(rig.bench->safety().check(loaded, 10.0, std::chrono::steady_clock::now()));
  drivers::ForceSample rising{56.5, {}, true};
  auto trip = rig.bench->safety().check(rising, 10.0, std::chrono::steady_clock::now());
  ASSERT_TRUE(trip);
  EXPECT_EQ(trip->kind, "force-limit");
}

TEST(SafetyRate, TheNewestReadingIsObservedForStatus) {
  Rig rig(2.0, 1000);
  auto r = rig.run(approachAndPush(100, 2.0, 1.0, 30));
  ASSERT_EQ(r.outcome, daemon::Outcome::kCompleted) << r.error;
  auto live = rig.bench->safety().live();
  ASSERT_TRUE(live.valid);
  // The last observation is within a chunk (10 ms at 2 mm/s: 0.02 mm) of the final position.
  EXPECT_NEAR(live.position_mm, r.contact_mm + 1.0, 0.025);
  EXPECT_NEAR(live.force_n, 2.0 * (live.position_mm - 5.0), 0.05);
}
