// Fatigue of the virtual spring: damage per half-cycle by the amplitude law, the stiffness loss, the loss of
// bistability and the crack in the order the defaults promise, the per-print scatter of the life, the
// [world] keys, and counting through the simulated world.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/methods/virtual_specimen.h"
#include "sim/clock.h"
#include "sim/spring/virtual_spring.h"
#include "sim/world.h"

using namespace metabench;

namespace {

sim::SpringDeviation withLife(double life_cycles) {
  sim::SpringDeviation dev;  // the default as-printed deviation and fatigue law
  dev.fatigue_life_cycles = life_cycles;
  return dev;
}

// Where the spring method turns its push on this spring when new: once the force has been below a quarter of
// the pull valley, the first point where it is back up to half the charge peak.
double pushTurningPoint(const sim::VirtualSpring& spring) {
  const auto forward = spring.quasiStaticStroke(spring.trueModel().travelMm(), 4000).first;
  double charge = 0, valley = 0;
  bool pulled = false;
  for (const auto& [d, f] : forward) {
    pulled = pulled || f < 0;
    if (!pulled) charge = std::max(charge, f);
    valley = std::min(valley, f);
  }
  bool armed = false;
  for (const auto& [d, f] : forward) {
    armed = armed || f < 0.25 * valley;
    if (armed && f >= 0.5 * charge) return d;
  }
  return spring.trueModel().travelMm();
}

struct CycleReading {
  double charge_peak_n = 0;  // largest push force over the first half of the push
  double least_push_n = 0;   // smallest push force: negative while the spring still pulls into its snap
  double damage = 0;         // during the push
};

// One quasi-static cycle 0 -> amplitude_mm -> 0 through force(), n points each way.
CycleReading cycle(sim::VirtualSpring& spring, double amplitude_mm, int n = 400) {
  CycleReading r;
  r.least_push_n = std::numeric_limits<double>::infinity();
  for (int i = 1; i <= n; ++i) {
    const double d = amplitude_mm * i / n;
    const double f = spring.force(d, 0);
    if (d <= 0.5 * amplitude_mm) r.charge_peak_n = std::max(r.charge_peak_n, f);
    r.least_push_n = std::min(r.least_push_n, f);
  }
  r.damage = spring.damage();
  for (int i = n - 1; i >= 0; --i) spring.force(amplitude_mm * i / n, 0);
  return r;
}

std::string benchText(const std::string& world_lines) {
  return R"(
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
)" + world_lines +
         "\n";
}

std::unique_ptr<daemon::Bench> makeBench(const std::string& world_lines) {
  const std::string text = benchText(world_lines);
  return std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "test.toml")),
                                         text);
}

}  // namespace

// The documented promise of the defaults, for a bit-cell spring cycled from rest to where the spring method
// turns its push (1-2 % past a_ref): the charge force has lost 20 % at 0.6-0.7 N_f, the pull lobe is gone
// (no snap) at 0.8-0.9 N_f, and the spring cracks at 0.9-1.0 N_f; before the crack it keeps over 60 % of
// its charge force, after it less than 5 %. The charge peak never rises.
TEST(Fatigue, DefaultsLoseForceThenBistabilityThenCrackInOrder) {
  const double life = 200;
  sim::VirtualSpring spring("bit-cell", {}, withLife(life));
  const double turn_mm = pushTurningPoint(spring);
  EXPECT_GT(turn_mm, spring.fatigueReferenceMm());
  EXPECT_LT(turn_mm, 1.03 * spring.fatigueReferenceMm());

  const CycleReading first = cycle(spring, turn_mm);
  ASSERT_LT(first.least_push_n, 0) << "a new spring snaps";
  int drop_20 = 0, no_snap = 0, cracked = 0;
  CycleReading previous = first;
  for (int k = 2; k <= 300 && cracked == 0; ++k) {
    const CycleReading now = cycle(spring, turn_mm);
    if (now.damage < 1) {
      EXPECT_LT(now.charge_peak_n, previous.charge_peak_n) << "cycle " << k;
      EXPECT_GT(now.charge_peak_n, 0.6 * first.charge_peak_n) << "cycle " << k;
    } else {
      EXPECT_LE(now.charge_peak_n, previous.charge_peak_n) << "cycle " << k;
    }
    if (drop_20 == 0 && now.charge_peak_n <= 0.8 * first.charge_peak_n) drop_20 = k;
    if (no_snap == 0 && now.least_push_n >= 0) no_snap = k;
    if (no_snap != 0) {
      EXPECT_GE(now.least_push_n, 0) << "the lobe does not come back, cycle " << k;
    }
    if (now.charge_peak_n < 0.05 * first.charge_peak_n) cracked = k;
    previous = now;
  }
  RecordProperty("cycle_of_20pct_drop", drop_20);
  RecordProperty("first_cycle_without_snap", no_snap);
  RecordProperty("cycle_of_crack", cracked);
  ASSERT_GT(drop_20, 0);
  ASSERT_GT(no_snap, 0);
  ASSERT_GT(cracked, 0);
  EXPECT_LT(drop_20, no_snap);
  EXPECT_LT(no_snap, cracked);
  EXPECT_GE(drop_20, 0.6 * life);
  EXPECT_LE(drop_20, 0.7 * life);
  EXPECT_GE(no_snap, 0.8 * life);
  EXPECT_LE(no_snap, 0.9 * life);
  EXPECT_GE(cracked, 0.9 * life);
  EXPECT_LE(cracked, 1.0 * life);
  EXPECT_GE(spring.damage(), 1.0);
}

// A half-cycle counts once the motion has turned; after k cycles ending at rest 2k - 1 have counted (the
// last return counts when the next push starts). Each adds 0.5 (a / a_ref)^m / N_f, so a smaller amplitude
// fatigues more slowly by the exponent law.
TEST(Fatigue, DamageFollowsTheAmplitudeLaw) {
  const double life = 1000;
  for (double exponent : {2.0, 3.0, 6.0}) {
    sim::SpringDeviation dev = withLife(life);
    dev.fatigue_exponent = exponent;
    sim::VirtualSpring full("bit-cell", {}, dev), half("bit-cell", {}, dev);
    const double a_ref = full.fatigueReferenceMm();
    const double turn_mm = pushTurningPoint(full);
    const int k = 20;
    CycleReading full_last, half_last;
    for (int i = 0; i < k; ++i) {
      full_last = cycle(full, turn_mm);
      half_last = cycle(half, 0.5 * turn_mm);
    }
    const double expected = (2 * k - 1) * 0.5 * std::pow(turn_mm / a_ref, exponent) / life;
    EXPECT_NEAR(full.damage(), expected, 1e-12 * expected) << "m " << exponent;
    EXPECT_NEAR(half.damage() / full.damage(), std::pow(0.5, exponent), 1e-9) << "m " << exponent;
    EXPECT_GT(half_last.charge_peak_n, full_last.charge_peak_n) << "m " << exponent;
  }
}

TEST(Fatigue, ZeroLifeMeansNoFatigue) {
  sim::VirtualSpring spring("bit-cell", {}, withLife(0));
  const double turn_mm = pushTurningPoint(spring);
  cycle(spring, turn_mm);
  const CycleReading second = cycle(spring, turn_mm);
  CycleReading last;
  for (int i = 0; i < 500; ++i) last = cycle(spring, turn_mm, 100);
  last = cycle(spring, turn_mm);
  EXPECT_EQ(spring.damage(), 0.0);
  EXPECT_DOUBLE_EQ(last.charge_peak_n, second.charge_peak_n);
  EXPECT_DOUBLE_EQ(last.least_push_n, second.least_push_n);
}

// Stops and settles wiggle by far less than 1 % of a_ref: no cycles. peekForce() never counts.
TEST(Fatigue, TinyReversalsAndPeeksDoNotCount) {
  sim::VirtualSpring spring("bit-cell", {}, withLife(100));
  const double a_ref = spring.fatigueReferenceMm();
  for (int i = 1; i <= 200; ++i) spring.force(0.01 * i, 0);  // to 2 mm
  for (int i = 0; i < 1000; ++i) spring.force(2.0 - 0.0005 * (i % 2), 0);
  for (int i = 0; i < 100; ++i) spring.peekForce(0.0, 0);
  EXPECT_EQ(spring.damage(), 0.0);
  spring.force(2.0 - 0.009 * a_ref, 0);  // back by less than 1 % of a_ref
  EXPECT_EQ(spring.damage(), 0.0);
  spring.force(2.0 - 0.011 * a_ref, 0);  // now the turn at 2 mm counts
  EXPECT_NEAR(spring.damage(), 0.5 * std::pow(2.0 / a_ref, 3) / 100, 1e-15);
}

TEST(Fatigue, ResetMountsAFreshPrint) {
  sim::VirtualSpring spring("bit-cell", {}, withLife(50));
  sim::VirtualSpring fresh("bit-cell", {}, withLife(50));
  const double turn_mm = pushTurningPoint(spring);
  for (int i = 0; i < 20; ++i) cycle(spring, turn_mm);
  ASSERT_GT(spring.damage(), 0.3);
  spring.reset();
  EXPECT_EQ(spring.damage(), 0.0);
  EXPECT_EQ(spring.truth().at("fatigue_damage"), 0.0);
  const CycleReading again = cycle(spring, turn_mm), as_new = cycle(fresh, turn_mm);
  EXPECT_EQ(again.charge_peak_n, as_new.charge_peak_n);
  EXPECT_EQ(again.damage, 0.0);
}

// quasiStaticStroke() shows the spring at its current damage, which the stroke does not change.
TEST(Fatigue, SetDamageAndTheFrozenQuasiStaticStroke) {
  sim::VirtualSpring spring("bit-cell", {}, withLife(100));
  const double travel = spring.trueModel().travelMm();
  auto peak = [&](const std::vector<std::pair<double, double>>& curve) {  // over the first half of the push
    double p = 0;
    for (const auto& [d, f] : curve) {
      if (d <= 0.5 * travel) p = std::max(p, f);
    }
    return p;
  };
  const double new_peak = peak(spring.quasiStaticStroke(travel, 2000).first);
  spring.setDamage(0.5);
  const auto damaged = spring.quasiStaticStroke(travel, 2000);
  EXPECT_EQ(spring.damage(), 0.5);
  EXPECT_LT(peak(damaged.first), 0.9 * new_peak);
  EXPECT_GT(peak(damaged.first), 0.8 * new_peak);
  EXPECT_EQ(peak(spring.quasiStaticStroke(travel, 2000).first), peak(damaged.first));
  spring.setDamage(1.0);
  EXPECT_LT(peak(spring.quasiStaticStroke(travel, 2000).first), 0.05 * new_peak);
  EXPECT_EQ(spring.truth().at("fatigue_damage"), 1.0);
  EXPECT_THROW(spring.setDamage(-0.1), sim::ParamError);
  EXPECT_THROW(spring.setDamage(std::nan("")), sim::ParamError);
  EXPECT_EQ(spring.damage(), 1.0);
}

TEST(Fatigue, TruthReportsTheLaw) {
  sim::SpringDeviation dev = withLife(12345);
  dev.fatigue_exponent = 4;
  dev.fatigue_stiffness_loss = 0.25;
  dev.fatigue_set = 0.01;
  sim::VirtualSpring spring("bit-cell", {}, dev);
  spring.setDamage(0.125);
  const auto t = spring.truth();
  EXPECT_EQ(t.at("fatigue_life_cycles"), 12345);
  EXPECT_EQ(t.at("fatigue_exponent"), 4);
  EXPECT_EQ(t.at("fatigue_stiffness_loss"), 0.25);
  EXPECT_EQ(t.at("fatigue_set"), 0.01);
  EXPECT_EQ(t.at("fatigue_damage"), 0.125);
  EXPECT_EQ(t.at("fatigue_reference_mm"), spring.fatigueReferenceMm());
  // a_ref is the second stable state: the elastic force crosses zero upwards there.
  sim::SpringState state;
  const auto& model = spring.trueModel();
  const double a_ref = spring.fatigueReferenceMm();
  model.forceN(0.5 * a_ref, state);
  EXPECT_LT(model.forceN(a_ref - 0.01, state), 0);
  EXPECT_GT(model.forceN(a_ref + 0.01, state), 0);
}

TEST(Fatigue, BadValuesAreRefused) {
  struct Case {
    const char* what;
    void (*set)(sim::SpringDeviation&);
  };
  const Case cases[] = {
      {"negative life", [](sim::SpringDeviation& d) { d.fatigue_life_cycles = -1; }},
      {"infinite life", [](sim::SpringDeviation& d) { d.fatigue_life_cycles = INFINITY; }},
      {"nan life", [](sim::SpringDeviation& d) { d.fatigue_life_cycles = NAN; }},
      {"zero exponent", [](sim::SpringDeviation& d) { d.fatigue_exponent = 0; }},
      {"nan exponent", [](sim::SpringDeviation& d) { d.fatigue_exponent = NAN; }},
      {"loss of 1", [](sim::SpringDeviation& d) { d.fatigue_stiffness_loss = 1; }},
      {"negative loss", [](sim::SpringDeviation& d) { d.fatigue_stiffness_loss = -0.1; }},
      {"negative set", [](sim::SpringDeviation& d) { d.fatigue_set = -0.001; }},
  };
  for (const auto& c : cases) {
    sim::SpringDeviation dev;
    c.set(dev);
    EXPECT_THROW(sim::VirtualSpring("bit-cell", {}, dev), sim::ParamError) << c.what;
  }
  try {
    sim::SpringDeviation dev;
    dev.fatigue_exponent = -2;
    sim::VirtualSpring("bit-cell", {}, dev);
    ADD_FAILURE() << "accepted a negative exponent";
  } catch (const sim::ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("fatigue_exponent"), std::string::npos) << e.what();
  }
  EXPECT_THROW(sim::scatterFatigueLife({}, 42, 1, -1), sim::ParamError);
  EXPECT_THROW(sim::scatterFatigueLife({}, 42, 1, 101), sim::ParamError);
}

TEST(Fatigue, LifeScatterIsPerPrintDeterministicAndLognormal) {
  const sim::SpringDeviation batch = withLife(20000);
  const auto a = sim::scatterFatigueLife(batch, 42, 7, 20);
  EXPECT_EQ(a.fatigue_life_cycles, sim::scatterFatigueLife(batch, 42, 7, 20).fatigue_life_cycles);
  EXPECT_NE(a.fatigue_life_cycles, sim::scatterFatigueLife(batch, 42, 8, 20).fatigue_life_cycles);
  EXPECT_NE(a.fatigue_life_cycles, sim::scatterFatigueLife(batch, 43, 7, 20).fatigue_life_cycles);
  EXPECT_NE(a.fatigue_life_cycles, batch.fatigue_life_cycles);
  // Only the life scatters.
  EXPECT_EQ(a.youngs_factor, batch.youngs_factor);
  EXPECT_EQ(a.thickness_factor, batch.thickness_factor);
  EXPECT_EQ(a.fatigue_exponent, batch.fatigue_exponent);
  EXPECT_EQ(sim::scatterFatigueLife(batch, 42, 7, 0).fatigue_life_cycles, 20000);
  EXPECT_EQ(sim::scatterFatigueLife(withLife(0), 42, 7, 20).fatigue_life_cycles, 0);

  // Over 2000 prints: ln(N_f / median) has mean 0 and standard deviation pct/100, no draw beyond 3 of them,
  // and it is independent of the print's stiffness draw.
  const int n = 2000;
  double s = 0, ss = 0, sy = 0, syy = 0, sxy = 0;
  for (int id = 1; id <= n; ++id) {
    const double x = std::log(sim::scatterFatigueLife(batch, 42, id, 20).fatigue_life_cycles / 20000);
    const double y = sim::scatterSpringDeviation(batch, 42, id, 2.0).youngs_factor / batch.youngs_factor - 1;
    EXPECT_LE(std::abs(x), 0.6 + 1e-12);
    s += x;
    ss += x * x;
    sy += y;
    syy += y * y;
    sxy += x * y;
  }
  const double mean = s / n, sd = std::sqrt(ss / n - mean * mean);
  const double my = sy / n, sdy = std::sqrt(syy / n - my * my);
  EXPECT_NEAR(mean, 0, 0.02);
  EXPECT_NEAR(sd, 0.2, 0.02);
  EXPECT_LT(std::abs((sxy / n - mean * my) / (sd * sdy)), 0.1);
}

TEST(Fatigue, WorldKeysAreReadRangeCheckedAndGiveEachPrintItsLife) {
  auto defaults = makeBench("");
  const auto& w = defaults->worldSettings();
  EXPECT_EQ(w.cell("fatigue_life_cycles"), 20000);
  EXPECT_EQ(w.cell("fatigue_exponent"), 3);
  EXPECT_EQ(w.cell("fatigue_stiffness_loss"), 0.3);
  EXPECT_EQ(w.cell("fatigue_set"), 0.005);
  EXPECT_EQ(w.cell("fatigue_scatter_pct"), 20);

  auto bench = makeBench(
      "fatigue_life_cycles = 5000\nfatigue_exponent = 4\nfatigue_stiffness_loss = 0.2\nfatigue_set = 0.01\n"
      "fatigue_scatter_pct = 10");
  const auto& s = bench->worldSettings();
  const auto d3 = daemon::virtualSpringDeviation(s, 3);
  sim::SpringDeviation batch;
  batch.youngs_factor = s.cell("youngs_modulus_factor");
  batch.thickness_factor = s.cell("thickness_factor");
  batch.fatigue_life_cycles = 5000;
  EXPECT_EQ(d3.fatigue_life_cycles, sim::scatterFatigueLife(batch, 42, 3, 10).fatigue_life_cycles);
  EXPECT_NE(d3.fatigue_life_cycles, daemon::virtualSpringDeviation(s, 4).fatigue_life_cycles);
  EXPECT_EQ(d3.fatigue_exponent, 4);
  EXPECT_EQ(d3.fatigue_stiffness_loss, 0.2);
  EXPECT_EQ(d3.fatigue_set, 0.01);
  // The stiffness scatter is the one it was before fatigue had a draw of its own.
  EXPECT_EQ(d3.youngs_factor,
            sim::scatterSpringDeviation(batch, 42, 3, s.cell("specimen_scatter_pct")).youngs_factor);
  daemon::SpecimenInfo print;
  print.id = 3;
  print.cell_type = "bistable_spring";
  print.model = "bit-cell";
  EXPECT_EQ(daemon::virtualSpring(print, s)->truth().at("fatigue_life_cycles"), d3.fatigue_life_cycles);

  EXPECT_EQ(daemon::virtualSpringDeviation(makeBench("fatigue_life_cycles = 0")->worldSettings(), 3)
                .fatigue_life_cycles,
            0);
  for (const char* bad : {"fatigue_life_cycles = -1", "fatigue_exponent = 0.5", "fatigue_exponent = 25",
                          "fatigue_stiffness_loss = 1", "fatigue_set = -0.1", "fatigue_set = 2",
                          "fatigue_scatter_pct = -5", "fatigue_scatter_pct = 150"}) {
    EXPECT_THROW(makeBench(bad), config::ConfigError) << bad;
  }
}

// Through the world: the compliance solve peeks dozens of times per sample and the stage holds at both ends,
// yet exactly the half-cycles the deflection made are counted, with the amplitudes it made.
TEST(Fatigue, TheWorldCountsEachHalfCycleOnce) {
  sim::SimClock clock;
  sim::World world(clock, {0.002, 1});
  auto spring = std::make_shared<sim::VirtualSpring>("bit-cell", sim::ParamValues{}, withLife(100));
  const double contact_mm = 5.0, turn_mm = pushTurningPoint(*spring);
  world.setPosition(contact_mm - 0.5);
  world.mount(spring, contact_mm);
  const double a_ref = spring->fatigueReferenceMm();

  std::vector<double> turns;  // deflection extremes: rest, top, rest, ...
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  double t = 0;
  auto run = [&](double until_s) {
    for (; t < until_s; t += 1e-3) {
      world.forceAt(t);
      // The specimen sees a deflection whenever the stage is past contact (tens of nanometres below 0 at the
      // start of a push, where the viscous force compresses the frame).
      const double d = world.lastDeflectionMm();
      if (world.kinematicsAt(t).position_mm > contact_mm) {
        lo = std::min(lo, d);
        hi = std::max(hi, d);
      }
    }
  };
  const int cycles = 3;
  for (int k = 0; k < cycles; ++k) {
    world.commandMove(contact_mm + turn_mm, 10, 200, t);
    run(t + 1.0);  // 0.5 s of motion, then a hold at the top
    turns.push_back(lo);
    lo = std::numeric_limits<double>::infinity();
    world.commandMove(contact_mm - 0.5, 10, 200, t);
    run(t + 1.0);
    turns.push_back(hi);
    hi = -std::numeric_limits<double>::infinity();
  }
  ASSERT_EQ(turns.size(), 2u * cycles);
  // turns = {rest, top, rest, top, ...} in time order; the spring's first turning point is its mounted rest
  // position (0), and the last return to rest is still pending.
  turns[0] = 0;
  double expected = 0;
  for (int i = 0; i + 1 < 2 * cycles; ++i)
    expected += 0.5 * std::pow(std::abs(turns[i + 1] - turns[i]) / a_ref, 3) / 100;
  EXPECT_GT(turns[1], 0.99 * turn_mm);  // the frame compliance takes a little of the stroke
  EXPECT_NEAR(spring->damage(), expected, 1e-9 * expected);
  EXPECT_EQ(world.specimenTruth().at("fatigue_damage"), spring->damage());
}

// A spring test at the default life: the push is the same force for force, the return differs by far less
// than the sim gauge's noise (0.003 N): one counted half-cycle, D = 2.6e-5.
TEST(Fatigue, ASpringTestAtTheDefaultLifeMeasuresAsWithoutFatigue) {
  std::vector<std::vector<double>> forces;
  for (double life : {20000.0, 0.0}) {
    sim::SimClock clock;
    sim::World world(clock, {0.002, 1});
    auto spring = std::make_shared<sim::VirtualSpring>("bit-cell", sim::ParamValues{}, withLife(life));
    const double contact_mm = 5.0, turn_mm = pushTurningPoint(*spring);
    world.setPosition(contact_mm - 0.5);
    world.mount(spring, contact_mm);
    std::vector<double> f;
    double t = 0;
    world.commandMove(contact_mm + turn_mm, 2, 200, t);
    for (; t < 3.0; t += 1e-3) f.push_back(world.forceAt(t));
    world.commandMove(contact_mm - 0.5, 2, 200, t);
    for (; t < 6.0; t += 1e-3) f.push_back(world.forceAt(t));
    if (life > 0) {
      EXPECT_GT(spring->damage(), 0);
      EXPECT_LT(spring->damage(), 3e-5);
    }
    forces.push_back(f);
  }
  ASSERT_EQ(forces[0].size(), forces[1].size());
  const std::size_t push_samples = 3000;
  double largest_difference = 0;
  for (std::size_t i = 0; i < forces[0].size(); ++i) {
    if (i < push_samples) {
      EXPECT_EQ(forces[0][i], forces[1][i]) << "push sample " << i;
    }
    largest_difference = std::max(largest_difference, std::abs(forces[0][i] - forces[1][i]));
  }
  RecordProperty("largest_difference_n", std::to_string(largest_difference));
  EXPECT_GT(largest_difference, 0);
  EXPECT_LT(largest_difference, 0.001);
}
