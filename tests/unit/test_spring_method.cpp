// The spring method on the simulated bench: every virtual print of a design is its own specimen, with a
// deterministic scatter around the batch's deviations; the hidden truth and the mounted specimen agree.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/methods/method.h"
#include "sim/spring/virtual_spring.h"
#include "sim/world.h"

using namespace metabench;

namespace {

std::string benchText(const std::string& scatter_line) {
  return R"(
[bench]
time = "simulated"
[safety]
max_force_n = 45
[devices.gauge]
driver = "sim-gauge"
capacity_n = 50
[devices.stage]
driver = "sim-stage"
min_mm = 0
max_mm = 50
[world]
seed = 42
youngs_modulus_factor = 1.15
thickness_factor = 1.02
)" + scatter_line +
         "\n";
}

std::unique_ptr<daemon::Bench> makeBench(const std::string& scatter_line) {
  const std::string text = benchText(scatter_line);
  return std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "test.toml")),
                                         text);
}

// Specimen `id` of the default bit-cell design (every print of it has the same nominal parameters).
daemon::SpecimenInfo print(std::int64_t id) {
  daemon::SpecimenInfo s;
  s.id = id;
  s.label = "P-" + std::to_string(id);
  s.cell_type = "bistable_spring";
  s.model = "bit-cell";
  return s;
}

double truth(const daemon::Prepared& p, const std::string& name) {
  for (const auto& r : p.truth) {
    if (r.name == name) return r.value.value_or(NAN);
  }
  return NAN;
}

double predicted(const daemon::Prepared& p, const std::string& name) {
  for (const auto& r : p.predicted) {
    if (r.name == name) return r.value.value_or(NAN);
  }
  return NAN;
}

const daemon::Method& spring() {
  return *daemon::findMethod("spring");
}

double relativeSpread(const std::vector<double>& v) {
  double mean = 0, var = 0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  for (double x : v) var += (x - mean) * (x - mean);
  return std::sqrt(var / static_cast<double>(v.size() - 1)) / mean;
}

}  // namespace

TEST(SpringMethod, PrintsOfOneDesignHaveDifferentChargeForcesOfTheExpectedSpread) {
  auto bench = makeBench("");  // specimen_scatter_pct not set: the documented default, 1 %
  EXPECT_EQ(bench->worldSettings().cell("specimen_scatter_pct"), 1.0);
  std::vector<double> forces;
  for (std::int64_t id = 1; id <= 3; ++id) {
    auto p = spring().prepare(print(id), {}, *bench);
    forces.push_back(truth(p, "charge_force_n"));
    // The prediction is for the nominal design: the same for every print.
    EXPECT_EQ(predicted(p, "charge_force_n"),
              predicted(spring().prepare(print(1), {}, *bench), "charge_force_n"));
  }
  EXPECT_NE(forces[0], forces[1]);
  EXPECT_NE(forces[1], forces[2]);
  EXPECT_NE(forces[0], forces[2]);
  // Charge force goes with E (1 % scatter) and about the cube of the thickness (1 % scatter): a
  // print-to-print spread of about 3 %. Three draws vary, so check the order on three and the size on twenty
  // prints.
  RecordProperty("charge_force_n_of_three", std::to_string(forces[0]) + " " + std::to_string(forces[1]) +
                                                " " + std::to_string(forces[2]));
  RecordProperty("relative_spread_of_three", std::to_string(relativeSpread(forces)));
  EXPECT_GT(relativeSpread(forces), 0.003);
  EXPECT_LT(relativeSpread(forces), 0.10);
  for (std::int64_t id = 4; id <= 20; ++id)
    forces.push_back(truth(spring().prepare(print(id), {}, *bench), "charge_force_n"));
  RecordProperty("relative_spread_of_twenty", std::to_string(relativeSpread(forces)));
  EXPECT_GT(relativeSpread(forces), 0.015);
  EXPECT_LT(relativeSpread(forces), 0.06);
}

TEST(SpringMethod, TheSameSpecimenAlwaysHasTheSameTruthAndIsTheOneMounted) {
  auto bench = makeBench("specimen_scatter_pct = 1.0");
  auto first = spring().prepare(print(2), {}, *bench);
  auto again = spring().prepare(print(2), {}, *bench);
  ASSERT_EQ(first.truth.size(), again.truth.size());
  for (std::size_t i = 0; i < first.truth.size(); ++i) {
    EXPECT_EQ(first.truth[i].name, again.truth[i].name);
    EXPECT_EQ(first.truth[i].value, again.truth[i].value) << first.truth[i].name;
  }
  // A fresh bench from the same config (a restarted daemon) gives the same print.
  auto restarted = makeBench("specimen_scatter_pct = 1.0");
  EXPECT_EQ(truth(spring().prepare(print(2), {}, *restarted), "charge_force_n"),
            truth(first, "charge_force_n"));

  // What the run mounts is that same print: its factors are the batch's with this specimen's draw.
  sim::SpringDeviation batch;
  batch.youngs_factor = 1.15;
  batch.thickness_factor = 1.02;
  const auto expected = sim::scatterSpringDeviation(batch, 42, 2, 1.0);
  spring().mount(print(2), first, *bench, nullptr);
  auto mounted = bench->world()->specimenTruth();
  EXPECT_EQ(mounted.at("youngs_factor"), expected.youngs_factor);
  EXPECT_EQ(mounted.at("thickness_factor"), expected.thickness_factor);
  EXPECT_NE(mounted.at("youngs_factor"), 1.15);
  spring().mount(print(3), spring().prepare(print(3), {}, *bench), *bench, nullptr);
  EXPECT_NE(bench->world()->specimenTruth().at("youngs_factor"), expected.youngs_factor);
}

TEST(SpringMethod, ZeroScatterMakesEveryPrintOfADesignIdentical) {
  auto bench = makeBench("specimen_scatter_pct = 0");
  const double f1 = truth(spring().prepare(print(1), {}, *bench), "charge_force_n");
  EXPECT_EQ(truth(spring().prepare(print(2), {}, *bench), "charge_force_n"), f1);
  EXPECT_EQ(truth(spring().prepare(print(3), {}, *bench), "charge_force_n"), f1);
  spring().mount(print(3), spring().prepare(print(3), {}, *bench), *bench, nullptr);
  EXPECT_EQ(bench->world()->specimenTruth().at("youngs_factor"), 1.15);
  EXPECT_EQ(bench->world()->specimenTruth().at("thickness_factor"), 1.02);
}

TEST(SpringMethod, SpecimenScatterOutOfRangeIsAConfigError) {
  EXPECT_THROW(makeBench("specimen_scatter_pct = 25"), config::ConfigError);
  EXPECT_THROW(makeBench("specimen_scatter_pct = -1"), config::ConfigError);
}
