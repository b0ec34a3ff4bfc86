// Durability cycling without a bench: the raw-sample policy, the online per-cycle summary and the stop rule,
// and the observer's checkpoint (a restored observer decides exactly as one that never stopped).
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <vector>

#include "daemon/methods/durability_method.h"
#include "daemon/plan.h"

using namespace metabench::daemon;

namespace {

// A bistable-looking cycle: push 0 -> 4 mm with a positive lobe (peak `charge` at 1 mm), a pull lobe (valley
// -pull at 2.5 mm) and back up; the return mirrors it with a pull lobe on the way back. `snaps` = false
// leaves the pull lobes out (a monostable spring).
struct CycleShape {
  double charge = 10;
  double pull = 3;
  bool snaps = true;
};

double curve(double d, const CycleShape& s) {
  double positive = s.charge * std::exp(-std::pow((d - 1.0) / 0.5, 2));
  double negative = s.snaps ? s.pull * std::exp(-std::pow((d - 2.5) / 0.4, 2)) : 0.0;
  double wall = d > 3.5 ? s.charge * (d - 3.5) : 0.0;  // up to half the charge force at 4 mm
  return positive - negative + wall;
}

// Feeds one cycle of 200 samples (100 push, 100 return) to `obs`; returns its end.
CycleEnd feedCycle(DurabilityObserver& obs, std::int32_t cycle, const CycleShape& shape, double& t_s,
                   double return_factor = 0.8) {
  for (int i = 0; i < 100; ++i) {
    SampleRecord s;
    s.cycle = cycle;
    s.phase = Phase::kPush;
    s.deflection_mm = 4.0 * i / 99;
    s.force_n = curve(s.deflection_mm, shape);
    s.t_s = (t_s += 0.01);
    obs.onSample(s);
  }
  for (int i = 99; i >= 0; --i) {
    SampleRecord s;
    s.cycle = cycle;
    s.phase = Phase::kReturn;
    s.deflection_mm = 4.0 * i / 99;
    s.force_n = return_factor * curve(s.deflection_mm, shape);
    s.t_s = (t_s += 0.01);
    obs.onSample(s);
  }
  return obs.onCycleEnd(cycle, t_s);
}

DurabilityCriteria criteria() {
  DurabilityCriteria c;
  c.stop_drop_pct = 20;
  c.stop_consecutive = 3;
  c.ref_cycles = 10;
  c.stop_on_no_snap = true;
  c.break_force_n = 2;
  c.snap_band_n = 0.5;
  c.predicted_turn_mm = 4.0;
  return c;
}

}  // namespace

TEST(RawPolicy, LogarithmicKeepsTheDocumentedCycles) {
  RawPolicy log;
  std::vector<int> kept;
  for (int c = 0; c <= 3000; ++c)
    if (log.keeps(c)) kept.push_back(c);
  std::vector<int> want{0,  1,  2,  3,   4,   5,   6,   7,   8,   9,   10,  20,  30,   40,   50,  60,
                        70, 80, 90, 100, 200, 300, 400, 500, 600, 700, 800, 900, 1000, 2000, 3000};
  EXPECT_EQ(kept, want);
  EXPECT_TRUE(log.keeps(-1));  // outside the cycles: always stored
  EXPECT_TRUE(log.keeps(7000000));
  EXPECT_FALSE(log.keeps(7100000));
  RawPolicy every{25, 0};
  EXPECT_TRUE(every.keeps(0));
  EXPECT_TRUE(every.keeps(50));
  EXPECT_FALSE(every.keeps(51));
}

TEST(DurabilityObserver, SummarisesACycleOnline) {
  DurabilityObserver obs(criteria());
  double t = 0;
  CycleEnd end = feedCycle(obs, 0, {}, t);
  EXPECT_TRUE(end.stop.empty());
  EXPECT_FALSE(end.fail);
  const CycleRecord& r = end.row;
  // The charge force is the push's largest force (the lobe; the wall reaches half of it at 4 mm).
  double peak = 0;
  for (int i = 0; i < 100; ++i) peak = std::max(peak, curve(4.0 * i / 99, {}));
  EXPECT_DOUBLE_EQ(r.charge_force_n, peak);
  // The return is 0.8 x the push: its largest pull is 0.8 x the valley.
  double valley = 0;
  for (int i = 0; i < 100; ++i) valley = std::min(valley, curve(4.0 * i / 99, {}));
  EXPECT_DOUBLE_EQ(r.trigger_force_n, -0.8 * valley);
  EXPECT_EQ(r.snapped, true);
  EXPECT_TRUE(std::isnan(r.path_rms_mm));  // a spring's cycle has no path error
  EXPECT_LT(r.markers_tracked, 0);
  // The second stable state: where the push comes back up through zero after the pull lobe (~3.0-3.5 mm).
  EXPECT_GT(r.stroke_mm, 2.9);
  EXPECT_LT(r.stroke_mm, 3.6);
  // Energies: in - out = the loop area, positive because the return is lower than the push.
  EXPECT_GT(r.energy_in_mj, r.energy_out_mj);
  EXPECT_NEAR(r.hysteresis_mj, r.energy_in_mj - r.energy_out_mj, 1e-12);
}

TEST(DurabilityObserver, ForceDropStopsAtTheFirstCycleWithEnoughConsecutiveLowCycles) {
  DurabilityObserver obs(criteria());
  double t = 0;
  feedCycle(obs, 0, {}, t);
  // Cycles 1..10 at 10 N: reference 10 N (well, the peak of the shape; threshold 0.8 of it).
  std::vector<double> charge(40, 10.0);
  // Cycles 15, 16 low, 17 high (resets), 20, 21, 22 low: the stop is at the end of cycle 22, not before.
  for (int c : {15, 16, 20, 21, 22, 23}) charge[c] = 7.5;
  std::string stop;
  std::int32_t stopped_at = -1;
  for (int c = 1; c < 40 && stop.empty(); ++c) {
    CycleEnd end = feedCycle(obs, c, {charge[c], 3.0 * charge[c] / 10, true}, t);
    stop = end.stop;
    stopped_at = c;
  }
  EXPECT_EQ(stop, "force_drop");
  EXPECT_EQ(stopped_at, 22);
  double peak = 0;  // cycles 1..10 all have this charge force, so it is the reference
  for (int i = 0; i < 100; ++i) peak = std::max(peak, curve(4.0 * i / 99, {10.0, 3.0, true}));
  EXPECT_DOUBLE_EQ(obs.reference(), peak);
  auto results = obs.results();
  for (const auto& r : results) {
    if (r.name == "cycles_completed") {
      EXPECT_EQ(r.value, 22.0);
    }
    if (r.name == "charge_force_drop_pct") {
      EXPECT_NEAR(*r.value, 25.0, 1.0);
    }
  }
}

TEST(DurabilityObserver, LowCyclesInsideTheReferenceWindowCountOnceItIsKnown) {
  DurabilityCriteria c = criteria();
  c.ref_cycles = 6;
  c.stop_consecutive = 2;
  DurabilityObserver obs(c);
  double t = 0;
  feedCycle(obs, 0, {}, t);
  // Cycles 1-4 high, 5-6 low: at the end of cycle 6 the reference (mean of 1..6) is known and cycles 5, 6
  // are both below 0.8 x it.
  std::vector<double> charge{0, 12, 12, 12, 12, 6, 6};
  std::string stop;
  for (int k = 1; k <= 6; ++k) stop = feedCycle(obs, k, {charge[k], 3, true}, t).stop;
  EXPECT_EQ(stop, "force_drop");
}

TEST(DurabilityObserver, NoSnapBreakAndDurationStops) {
  {
    DurabilityObserver obs(criteria());
    double t = 0;
    feedCycle(obs, 0, {}, t);
    EXPECT_TRUE(feedCycle(obs, 1, {}, t).stop.empty());
    CycleEnd end = feedCycle(obs, 2, {9, 3, false}, t);
    EXPECT_EQ(end.stop, "no_snap");
    EXPECT_EQ(end.row.snapped, false);
    EXPECT_TRUE(std::isnan(end.row.trigger_force_n));
  }
  {
    DurabilityCriteria c = criteria();
    c.stop_on_no_snap = false;
    DurabilityObserver obs(c);
    double t = 0;
    feedCycle(obs, 0, {}, t);
    EXPECT_TRUE(feedCycle(obs, 1, {9, 3, false}, t).stop.empty());  // no snap, but that stop is off
    // A cracked spring: 5 % of the force it had, below break_force_n.
    DurabilityObserver obs2(c);
    double t2 = 0;
    feedCycle(obs2, 0, {}, t2);
    SampleRecord s;
    s.cycle = 1;
    s.phase = Phase::kPush;
    for (int i = 0; i < 100; ++i) {
      s.deflection_mm = 4.0 * i / 99;
      s.force_n = 0.05 * curve(s.deflection_mm, {});
      obs2.onSample(s);
    }
    EXPECT_EQ(obs2.onCycleEnd(1, 1.0).stop, "break");
  }
  {
    DurabilityCriteria c = criteria();
    c.max_duration_s = 5.0;  // each cycle takes 2 s of the synthetic clock
    DurabilityObserver obs(c);
    double t = 0;
    feedCycle(obs, 0, {}, t);
    EXPECT_TRUE(feedCycle(obs, 1, {}, t).stop.empty());
    CycleEnd end = feedCycle(obs, 2, {}, t);
    EXPECT_EQ(end.stop, "duration");
  }
}

TEST(DurabilityObserver, CharacterisationCycleFarFromTheModelFails) {
  DurabilityCriteria c = criteria();
  c.predicted_turn_mm = 10.0;  // the model expects the push to turn at 10 mm; it turned at 4
  DurabilityObserver obs(c);
  double t = 0;
  CycleEnd end = feedCycle(obs, 0, {}, t);
  EXPECT_TRUE(end.fail);
  EXPECT_NE(end.detail.find("characterisation"), std::string::npos);
}

TEST(DurabilityObserver, ARestoredObserverDecidesLikeOneThatNeverStopped) {
  std::vector<double> charge(60, 10.0);
  for (int c = 30; c < 60; ++c) charge[c] = c % 2 ? 7.0 : 7.5;  // degrades from cycle 30
  for (int split : {3, 10, 11, 31}) {
    DurabilityObserver straight(criteria()), first(criteria());
    double t1 = 0, t2 = 0;
    feedCycle(straight, 0, {}, t1);
    feedCycle(first, 0, {}, t2);
    int stop_straight = -1, stop_resumed = -1;
    for (int c = 1; c < 60 && stop_straight < 0; ++c)
      if (!feedCycle(straight, c, {charge[c], 3, true}, t1).stop.empty()) stop_straight = c;
    for (int c = 1; c <= split; ++c) feedCycle(first, c, {charge[c], 3, true}, t2);
    DurabilityObserver resumed(criteria());
    resumed.restore(nlohmann::json::parse(first.state().dump()));
    for (int c = split + 1; c < 60 && stop_resumed < 0; ++c)
      if (!feedCycle(resumed, c, {charge[c], 3, true}, t2).stop.empty()) stop_resumed = c;
    EXPECT_EQ(stop_straight, 32) << "split " << split;
    EXPECT_EQ(stop_resumed, stop_straight) << "split " << split;
  }
}
