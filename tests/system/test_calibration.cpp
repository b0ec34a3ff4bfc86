// Calibration through the daemon process and the CLI. The goal: ten springs of different geometry from one
// batch run on the simulated bench, a calibration fitted on five predicts the other five within 2 % (charge
// and trigger force, stroke, charge and output energy) where the nominal model is 20-30 % off; later runs
// predict with it and name it; pins, retirement, repredict and bad input; the load frame's calibration, a job
// that the API answers beside and the CLI follows.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <thread>
#include <tuple>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "tests/system/daemon_process.h"

using namespace metabench::testing;
using json = nlohmann::json;

namespace {

const char* kQuantities[] = {"charge_force_n", "trigger_force_n", "stroke_mm", "charge_energy_mj",
                             "output_energy_mj"};

double value(const json& run, const std::string& name, const char* source) {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

// Ten bistable bit-cell geometries of the thesis's design space (arm angle, bridge strength, thickness).
std::vector<std::string> geometries() {
  return {"arm_angle_deg=20",
          "arm_angle_deg=20 --set bridge_thickness_factor=1.45 --set bridge_buckle_ratio=0.24",
          "arm_angle_deg=25",
          "arm_angle_deg=25 --set thickness_mm=0.2",
          "arm_angle_deg=30",
          "arm_angle_deg=30 --set thickness_mm=0.16",
          "arm_angle_deg=30 --set bridge_thickness_factor=1.45 --set bridge_buckle_ratio=0.24",
          "arm_angle_deg=35",
          "arm_angle_deg=40",
          "arm_angle_deg=25 --set bridge_thickness_factor=1.35 --set bridge_buckle_ratio=0.2"};
}

// Registers the ten springs of batch B1 and runs each once; returns the run ids in order.
std::vector<int> runTen(DaemonProcess& d, const std::string& prefix) {
  std::vector<int> runs;
  int i = 0;
  for (const auto& g : geometries()) {
    auto add = d.cli("specimen add --type bistable_spring --label " + prefix + std::to_string(i++) +
                     " --material PLA --printer MK4 --batch B1 --set " + g + " --json");
    EXPECT_EQ(add.exit_code, 0) << add.out;
    const int specimen = json::parse(add.out)["id"];
    auto run = d.cli("run spring --specimen " + std::to_string(specimen) + " --wait --json");
    EXPECT_EQ(run.exit_code, 0) << run.out;
    runs.push_back(json::parse(run.out)["id"]);
  }
  return runs;
}

std::string list(const std::vector<int>& ids, std::size_t from, std::size_t to) {
  std::string out;
  for (std::size_t i = from; i < to; ++i) out += (out.empty() ? "" : ",") + std::to_string(ids[i]);
  return out;
}

}  // namespace

TEST(Calibration, FiveSpringsCalibratedPredictTheOtherFiveWithinTwoPercentOnAverage) {
  // A batch of its own: stiffer and less lossy than the shipped virtual lab's (the calibration must follow
  // the hidden deviations), printed tightly enough for a 2 % target: 0.25 % scatter of each print's modulus
  // and thickness (about 0.8 % on its forces). At the shipped 1 % the scatter alone is about 3 % on the
  // forces (README "Calibration").
  auto b = startSimBench("calibration", {{"youngs_modulus_factor = 1.15", "youngs_modulus_factor = 1.22"},
                                         {"hysteresis = 0.17", "hysteresis = 0.14"},
                                         {"specimen_scatter_pct = 1.0", "specimen_scatter_pct = 0.25"}});
  DaemonProcess& d = *b.daemon;
  ASSERT_TRUE(d.running()) << d.stderrText();
  // The load frame first, as a lab would: its compliance bends every measured curve (without this step the
  // calibrated charge force here is 1.5 % off on average instead of 1 %).
  ASSERT_EQ(d.cli("calibrate-frame").exit_code, 0);
  const auto runs = runTen(d, "CAL-");
  ASSERT_EQ(runs.size(), 10u);

  // Before: the nominal model, and it is 20-30 % off on the forces.
  for (int id : runs) {
    auto r = json::parse(d.cli("show " + std::to_string(id) + " --json").out);
    ASSERT_EQ(r["state"], "completed");
    EXPECT_TRUE(r["calibration_id"].is_null());
    const double m = value(r, "charge_force_n", "measured"), p = value(r, "charge_force_n", "predicted");
    EXPECT_GT(std::abs(p - m) / m, 0.15) << "run " << id;
  }

  auto cal = d.cli("calibrate --model bit-cell --runs " + list(runs, 0, 5) + " --validate-runs " +
                   list(runs, 5, 10) + " --json");
  ASSERT_EQ(cal.exit_code, 0) << cal.out;
  const json c = json::parse(cal.out);
  EXPECT_EQ(c["state"], "active");
  EXPECT_EQ(c["scope"]["batch"], "B1");  // what the runs share
  EXPECT_EQ(c["scope"]["material"], "PLA");
  // Stiffness, geometry and loss are identified by five prints, and so is the loss's turn-round width once
  // each run's contact offset is profiled out (without that it came out at half the virtual batch's 0.05 mm,
  // and with it the trigger force 4-6 % too deep: the pull valley lies only 0.05-0.12 mm past the turn).
  for (const char* name : {"modulus_factor", "thickness_factor", "loss_factor", "loss_width_mm"}) {
    EXPECT_EQ(c["params"][name]["status"], "fitted") << name;
    EXPECT_TRUE(c["params"][name]["sigma"].is_number()) << name;
  }
  EXPECT_NEAR(c["params"]["loss_width_mm"]["value"].get<double>(), 0.05, 0.005);
  EXPECT_LT(c["residual"]["after"].get<double>(), 0.2 * c["residual"]["before"].get<double>());

  // The table the issue asks for: per quantity, before and after, on the five runs not fitted.
  const json& summary = c["validation"]["held_out"]["summary"];
  std::cout << "quantity              before mean/max      after mean/max   (runs not fitted)\n";
  for (const char* q : kQuantities) {
    ASSERT_TRUE(summary.contains(q)) << q;
    const json& s = summary[q];
    std::cout << std::left << std::setw(20) << q << std::right << std::fixed << std::setprecision(2)
              << std::setw(8) << s["before"]["mean_abs_pct"].get<double>() << " %" << std::setw(8)
              << s["before"]["max_abs_pct"].get<double>() << " %" << std::setw(10)
              << s["after"]["mean_abs_pct"].get<double>() << " %" << std::setw(8)
              << s["after"]["max_abs_pct"].get<double>() << " %\n";
    EXPECT_EQ(s["after"]["runs"], 5) << q;
    // Within 2 % on average over the five prints; a single print's own scatter takes one a little past it.
    EXPECT_LT(s["after"]["mean_abs_pct"].get<double>(), 2.0) << q;
    EXPECT_LT(s["after"]["max_abs_pct"].get<double>(), 3.0) << q;
  }
  EXPECT_GT(summary["charge_force_n"]["before"]["mean_abs_pct"].get<double>(), 15.0);
  EXPECT_GT(summary["charge_energy_mj"]["before"]["mean_abs_pct"].get<double>(), 15.0);
  // What it recovered, in effect: the batch's modulus and loss (thickness is shared with the modulus through
  // the geometry; their product is what the forces see).
  EXPECT_NEAR(c["params"]["loss_factor"]["value"].get<double>(), 0.14, 0.01);
  const double stiffness = c["params"]["modulus_factor"]["value"].get<double>() *
                           std::pow(c["params"]["thickness_factor"]["value"].get<double>(), 3);
  EXPECT_NEAR(stiffness, 1.22 * std::pow(1.02, 3), 0.03);

  // Later runs of the batch predict with it and say so.
  const std::int64_t cal_id = c["id"];
  const int specimen = json::parse(d.cli("show " + std::to_string(runs[7]) + " --json").out)["specimen"];
  auto again = json::parse(d.cli("run spring --specimen " + std::to_string(specimen) + " --wait --json").out);
  EXPECT_EQ(again["calibration_id"], cal_id);
  for (const char* q : kQuantities) {
    const double m = value(again, q, "measured"), p = value(again, q, "predicted");
    EXPECT_LT(std::abs(p - m) / std::abs(m), 0.03) << q << ": predicted " << p << ", measured " << m;
  }
  EXPECT_EQ(scalar(b.db, "SELECT calibration_id FROM runs WHERE id=" + again["id"].dump()), cal_id);

  // The offline predictor reads the same calibration and gives the same charge force as the run's prediction.
  auto offline =
      d.cli("sim spring --set " + geometries()[7] + " --calibration " + std::to_string(cal_id) + " --json");
  ASSERT_EQ(offline.exit_code, 0) << offline.out;
  const json sim = json::parse(offline.out);
  EXPECT_EQ(sim["calibration_id"], cal_id);
  EXPECT_NEAR(sim["results"]["charge_force_n"].get<double>(), value(again, "charge_force_n", "predicted"),
              0.005 * value(again, "charge_force_n", "predicted"));
  EXPECT_EQ(d.cli("sim spring --model curved-beam --calibration " + std::to_string(cal_id)).exit_code, 2);

  // A pin to the nominal model.
  auto nominal = json::parse(
      d.cli("run spring --specimen " + std::to_string(specimen) + " --calibration none --wait --json").out);
  EXPECT_TRUE(nominal["calibration_id"].is_null());
  EXPECT_GT(
      std::abs(value(nominal, "charge_force_n", "predicted") - value(nominal, "charge_force_n", "measured")) /
          value(nominal, "charge_force_n", "measured"),
      0.15);

  // Repredict: the first runs under the calibration, beside their own nominal predictions.
  auto rep = d.cli("repredict " + list(runs, 0, 2) + " --calibration " + std::to_string(cal_id) + " --json");
  ASSERT_EQ(rep.exit_code, 0) << rep.out;
  auto shown = json::parse(d.cli("show " + std::to_string(runs[0]) + " --json").out);
  EXPECT_TRUE(shown["calibration_id"].is_null());  // its own prediction is untouched
  const double m0 = value(shown, "charge_force_n", "measured");
  const double p0 = shown["repredictions"][std::to_string(cal_id)]["charge_force_n"]["value"];
  EXPECT_LT(std::abs(p0 - m0) / m0, 0.03);

  // Versioning: a second fit supersedes the first; activating the first again swaps them; retiring stops it.
  auto second = json::parse(d.cli("calibrate --model bit-cell --runs " + list(runs, 0, 10) + " --json").out);
  EXPECT_EQ(second["supersedes"], cal_id);
  auto first = json::parse(d.cli("calibration show " + std::to_string(cal_id) + " --json").out);
  EXPECT_EQ(first["state"], "inactive");
  EXPECT_EQ(first["superseded_by"], json::array({second["id"]}));
  EXPECT_EQ(d.cli("calibration activate " + std::to_string(cal_id)).exit_code, 0);
  EXPECT_EQ(text(b.db, "SELECT state FROM calibrations WHERE id=" + second["id"].dump()), "inactive");
  EXPECT_EQ(d.cli("calibration retire " + std::to_string(cal_id)).exit_code, 0);
  auto after_retire =
      json::parse(d.cli("run spring --specimen " + std::to_string(specimen) + " --wait --json").out);
  EXPECT_TRUE(after_retire["calibration_id"].is_null());  // nothing active for the scope now
  auto pinned_retired = d.cli("run spring --specimen " + std::to_string(specimen) + " --calibration " +
                              std::to_string(cal_id) + " 2>&1");
  EXPECT_NE(pinned_retired.exit_code, 0);
  EXPECT_NE(pinned_retired.out.find("retired"), std::string::npos) << pinned_retired.out;
  auto listed = json::parse(d.cli("calibration list --json").out);
  EXPECT_EQ(listed["calibrations"].size(), 3u);  // the frame and both spring fits: nothing deleted

  // Human output: the parameter table with uncertainties and the error table.
  auto human = d.cli("calibration show " + std::to_string(cal_id));
  EXPECT_NE(human.out.find("modulus_factor"), std::string::npos) << human.out;
  EXPECT_NE(human.out.find("validation on runs not fitted"), std::string::npos) << human.out;
}

TEST(Calibration, BadInputIsRefusedAndNothingIsStored) {
  auto b = startSimBench("calibration-bad");
  DaemonProcess& d = *b.daemon;
  ASSERT_TRUE(d.running()) << d.stderrText();
  auto add = d.cli("specimen add --type bistable_spring --label S1 --material PLA --batch B1 --json");
  const int s1 = json::parse(add.out)["id"];
  const int good =
      json::parse(d.cli("run spring --specimen " + std::to_string(s1) + " --wait --json").out)["id"];
  auto row = d.cli(
      "specimen add --type fold_row --label R1 --material ninjaflex --set "
      "hinge_thickness_mm=0.6,0.8,0.4,1.0 --json");
  const int r1 = json::parse(row.out)["id"];
  const int fold =
      json::parse(d.cli("run fold --specimen " + std::to_string(r1) + " --wait --json").out)["id"];
  auto expect_refused = [&](const std::string& args, const std::string& says) {
    auto out = d.cli(args + " 2>&1");
    EXPECT_EQ(out.exit_code, 2) << args << "\n" << out.out;
    EXPECT_NE(out.out.find(says), std::string::npos) << args << "\n" << out.out;
  };
  expect_refused("calibrate --model bit-cell --runs " + std::to_string(fold), "fold_row");
  expect_refused("calibrate --model curved-beam --runs " + std::to_string(good), "not by curved-beam");
  expect_refused("calibrate --model nosuch --runs " + std::to_string(good), "no calibratable model");
  expect_refused("calibrate --model bit-cell --runs " + std::to_string(good) + " --scope material=TPU",
                 "matches none of the runs");
  expect_refused("calibrate --model bit-cell --runs " + std::to_string(good) + " --params stiffness",
                 "no calibration parameter 'stiffness'");
  expect_refused("calibrate --model bit-cell --runs 999", "no run 999");
  expect_refused("calibrate --model bit-cell --runs 3-1", "backwards");
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM calibrations"), 0);

  // One print cannot tell the batch from its own scatter: refused. Two prints for four parameters: the
  // directions they cannot span are flagged and held, not silently fitted.
  expect_refused("calibrate --model bit-cell --runs " + std::to_string(good), "cannot identify");
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM calibrations"), 0);
  auto add2 = d.cli(
      "specimen add --type bistable_spring --label S2 --material PLA --batch B1 --set arm_angle_deg=25 "
      "--json");
  const int s2 = json::parse(add2.out)["id"];
  const int second =
      json::parse(d.cli("run spring --specimen " + std::to_string(s2) + " --wait --json").out)["id"];
  auto two = d.cli("calibrate --model bit-cell --runs " + std::to_string(good) + "," +
                   std::to_string(second) + " --json");
  ASSERT_EQ(two.exit_code, 0) << two.out;
  const json c = json::parse(two.out);
  ASSERT_EQ(c["fit"]["unidentified"].size(), 3u) << c["params"].dump();
  const std::string held = c["fit"]["unidentified"][0]["held"];
  EXPECT_EQ(c["params"][held]["status"], "held (not identified)");
  EXPECT_TRUE(c["params"][held]["sigma"].is_null());
  auto human = d.cli("calibration show " + c["id"].dump());
  EXPECT_NE(human.out.find("NOT IDENTIFIED"), std::string::npos) << human.out;
}

TEST(Calibration, RunsThatDidNotCompleteAreExcludedWithANoteAndTheReportDrawsTheOthers) {
  auto b = startSimBench("calibration-excluded");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  const auto runs = [&] {
    std::vector<int> ids;
    for (int i : {0, 2, 4}) {
      auto add = b.daemon->cli("specimen add --type bistable_spring --label EX-" + std::to_string(i) +
                               " --material PLA --batch B2 --set " + geometries()[i] + " --json");
      const int specimen = json::parse(add.out)["id"];
      auto run = b.daemon->cli("run spring --specimen " + std::to_string(specimen) + " --wait --json");
      EXPECT_EQ(run.exit_code, 0) << run.out;
      ids.push_back(json::parse(run.out)["id"]);
    }
    return ids;
  }();
  ASSERT_EQ(runs.size(), 3u);
  const std::string specimen =
      json::parse(b.daemon->cli("show " + std::to_string(runs[0]) + " --json").out)["specimen"].dump();
  // A slow run (tens of seconds of wall time even in simulated time), the daemon killed under it: at the
  // next start it is interrupted.
  const std::string slow =
      "run spring --specimen " + specimen + " --set speed_mm_s=0.001 --set sample_rate_hz=5000 --json";
  auto queued = b.daemon->cli(slow);
  ASSERT_EQ(queued.exit_code, 0) << queued.out;
  const int interrupted = json::parse(queued.out)["id"];
  for (int i = 0; i < 400; ++i) {
    if (json::parse(b.daemon->cli("status --json").out)["active_run"] == interrupted) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  b.daemon->stop(SIGKILL);
  b.daemon = std::make_unique<DaemonProcess>(b.dir, (b.dir / "bench.toml").string(), b.db);
  DaemonProcess& d = *b.daemon;
  ASSERT_TRUE(d.running()) << d.stderrText();
  ASSERT_EQ(json::parse(d.cli("show " + std::to_string(interrupted) + " --json").out)["state"],
            "interrupted");
  // Another one aborted.
  const int aborted = json::parse(d.cli(slow).out)["id"];
  ASSERT_EQ(d.cli("abort " + std::to_string(aborted)).exit_code, 0);
  json state;
  for (int i = 0; i < 400; ++i) {
    state = json::parse(d.cli("show " + std::to_string(aborted) + " --json").out)["state"];
    if (state != "queued" && state != "running") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(state, "aborted");

  // Given to the fit, both are left out with a note stored with the calibration; the others are fitted.
  const std::string bad = std::to_string(interrupted) + "," + std::to_string(aborted);
  auto cal = d.cli("calibrate --model bit-cell --runs " + list(runs, 0, 2) + "," + bad + " --validate-runs " +
                   std::to_string(runs[2]) + " --json");
  ASSERT_EQ(cal.exit_code, 0) << cal.out;
  const json c = json::parse(cal.out);
  EXPECT_EQ(c["runs"], json::array({runs[0], runs[1]}));
  const json stored = json::parse(text(b.db, "SELECT fit FROM calibrations WHERE id=" + c["id"].dump()));
  ASSERT_EQ(stored["excluded"].size(), 2u) << stored["excluded"].dump();
  EXPECT_EQ(stored["excluded"][0]["run"], interrupted);
  EXPECT_EQ(stored["excluded"][0]["why"], "it is interrupted, not completed");
  EXPECT_EQ(stored["excluded"][1]["run"], aborted);
  EXPECT_EQ(stored["excluded"][1]["why"], "it is aborted, not completed");
  for (const auto& r : stored["per_run"]) {
    EXPECT_NE(r["run"], interrupted);
    EXPECT_NE(r["run"], aborted);
  }
  auto human = d.cli("calibration show " + c["id"].dump());
  EXPECT_NE(
      human.out.find("excluded run " + std::to_string(interrupted) + ": it is interrupted, not completed"),
      std::string::npos)
      << human.out;
  // Only runs that did not complete: nothing to fit, nothing stored.
  auto none = d.cli("calibrate --model bit-cell --runs " + bad + " 2>&1");
  EXPECT_EQ(none.exit_code, 2) << none.out;
  EXPECT_NE(none.out.find("no usable run left"), std::string::npos) << none.out;
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM calibrations"), 1);

  // The report: each run measured over the nominal and the calibrated prediction, the run not fitted
  // marked, the parameters with their status, the error tables and the note of the runs left out.
  const std::string id = c["id"].dump();
  const auto svg = b.dir / "calibration.svg", png = b.dir / "calibration.png";
  for (const auto& file : {svg, png}) {
    auto report = d.cli("report --calibration " + id + " -o " + file.string() + " --json");
    ASSERT_EQ(report.exit_code, 0) << report.out;
    EXPECT_EQ(json::parse(report.out)["calibration"], c["id"]);
  }
  const std::string picture = readFile(svg);
  for (const std::string& want :
       {std::string("measured push"), std::string("measured return"), std::string("before: nominal model"),
        "after: calibration " + id, "run " + std::to_string(runs[0]) + "  EX-0",
        "run " + std::to_string(runs[2]) + "  EX-4", std::string("[v] not fitted"),
        std::string("deflection d [mm]"), std::string("force F [N]"), std::string("modulus_factor"),
        std::string("held (not identified)"), std::string("+/- sigma"), std::string("fitted runs (2 runs)"),
        std::string("validation on runs not fitted (1 run)"), std::string("charge force [N]"),
        std::string("before: mean"), std::string("after: mean"),
        "excluded from the fit: run " + std::to_string(interrupted) + " (it is interrupted, not completed)"})
    EXPECT_NE(picture.find(want), std::string::npos) << want;
  EXPECT_EQ(picture.find("run " + std::to_string(interrupted) + "  "), std::string::npos);  // not drawn
  EXPECT_EQ(readFile(png).substr(0, 4), "\x89PNG");

  // Bad input: exit 2, nothing written.
  auto refused = [&](const std::string& args, const std::filesystem::path& file, const std::string& says) {
    auto out = d.cli("report " + args + " -o " + file.string() + " 2>&1");
    EXPECT_EQ(out.exit_code, 2) << args << "\n" << out.out;
    EXPECT_NE(out.out.find(says), std::string::npos) << args << "\n" << out.out;
    EXPECT_FALSE(std::filesystem::exists(file)) << file;
  };
  refused("--calibration 999", b.dir / "unknown.svg", "no calibration 999");
  refused("--calibration " + id, b.dir / "no-such-folder" / "report.svg", "cannot write report file");
  refused("--calibration " + id, b.dir / "report.txt", "must end in .svg or .png");
  refused("--calibration " + id + " " + std::to_string(runs[0]), b.dir / "both.svg", "one of them");
  // A calibration that names no runs (as one stored before schema version 7 may).
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(b.db.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "INSERT INTO calibrations(cell_type, model, params, runs, created_at, state) VALUES("
                         "'bistable_spring', 'bit-cell', '{}', '[]', '2026-01-01T00:00:00Z', 'retired')",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  const std::string empty = std::to_string(sqlite3_last_insert_rowid(db));
  sqlite3_close(db);
  refused("--calibration " + empty, b.dir / "empty.svg", "names no runs");
}

TEST(Calibration, TheFrameCalibrationMeasuresTheLoadFrameAndEveryLaterRunUsesIt) {
  auto b = startSimBench("calibration-frame");
  DaemonProcess& d = *b.daemon;
  ASSERT_TRUE(d.running()) << d.stderrText();
  // The simulated bench ships a load frame softer (0.0035 mm/N) than its config says (0.002 mm/N).
  auto out = d.cli("calibrate-frame --json");
  ASSERT_EQ(out.exit_code, 0) << out.out;
  const json r = json::parse(out.out);
  const auto& results = r["run"]["results"]["frame_compliance_mm_per_n"];
  EXPECT_NEAR(results["sim_truth"].get<double>(), 0.0035, 1e-12);
  EXPECT_NEAR(results["predicted"].get<double>(), 0.002, 1e-12);  // what runs subtracted until now
  EXPECT_NEAR(results["measured"].get<double>(), 0.0035, 0.0035 * 0.02);
  EXPECT_GT(r["run"]["results"]["linearity_r2"]["measured"].get<double>(), 0.999);
  const json& c = r["calibration"];
  EXPECT_EQ(c["cell_type"], "rigid_stop");
  EXPECT_EQ(c["state"], "active");
  EXPECT_EQ(c["residual"]["unit"], "mm");
  const double fitted = c["params"]["frame_compliance_mm_per_n"]["value"];
  EXPECT_NEAR(fitted, 0.0035, 0.0035 * 0.02);
  EXPECT_TRUE(c["params"]["frame_compliance_mm_per_n"]["sigma"].is_number());

  // Its report: the run's frame deflection over force, the fitted line with its value ± sigma.
  const auto svg = b.dir / "frame.svg";
  auto report = d.cli("report --calibration " + c["id"].dump() + " -o " + svg.string());
  ASSERT_EQ(report.exit_code, 0) << report.out;
  const std::string picture = readFile(svg);
  char fitted_text[32];
  std::snprintf(fitted_text, sizeof fitted_text, "%.5g", fitted);
  for (const std::string& want :
       {"run " + r["run"]["id"].dump(), "after: calibration " + c["id"].dump(),
        std::string("before: in use when measured"), std::string("frame deflection [mm]"),
        std::string("force F [N]"), std::string("frame_compliance_mm_per_n"), std::string("mm/N"),
        "fitted " + std::string(fitted_text) + " +/- "})
    EXPECT_NE(picture.find(want), std::string::npos) << want;

  // A second push with the calibration in use: the compliance subtracted now matches the frame's.
  auto again = json::parse(d.cli("calibrate-frame --json").out);
  const auto& again_results = again["run"]["results"]["frame_compliance_mm_per_n"];
  EXPECT_NEAR(again_results["predicted"].get<double>(), fitted, 1e-12);
  EXPECT_LT(std::abs(again_results["error_pct"].get<double>()), 2.0);
  EXPECT_GT(std::abs(results["error_pct"].get<double>()), 30.0);  // before: 43 % too stiff
  EXPECT_EQ(again["calibration"]["supersedes"], c["id"]);

  // Every later run's deflection subtracts it (the frozen plan says so), also after a restart.
  auto add = d.cli("specimen add --type bistable_spring --label F1 --json");
  const int s = json::parse(add.out)["id"];
  b.daemon->stop(SIGTERM);
  b.daemon.reset();
  b.daemon = std::make_unique<DaemonProcess>(b.dir, (b.dir / "bench.toml").string(), b.db);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  DaemonProcess& d2 = *b.daemon;
  auto run = json::parse(d2.cli("run spring --specimen " + std::to_string(s) + " --wait --json").out);
  const double in_plan = json::parse(
      text(b.db, "SELECT plan FROM runs WHERE id=" + run["id"].dump()))["frame_compliance_mm_per_n"];
  EXPECT_NEAR(in_plan, again["calibration"]["params"]["frame_compliance_mm_per_n"]["value"].get<double>(),
              1e-12);

  // Retired: back to the config's value.
  EXPECT_EQ(d2.cli("calibration retire " + again["calibration"]["id"].dump()).exit_code, 0);
  EXPECT_EQ(d2.cli("calibration retire " + c["id"].dump()).exit_code, 0);
  auto plain = json::parse(d2.cli("run spring --specimen " + std::to_string(s) + " --wait --json").out);
  const double plain_plan = json::parse(
      text(b.db, "SELECT plan FROM runs WHERE id=" + plain["id"].dump()))["frame_compliance_mm_per_n"];
  EXPECT_NEAR(plain_plan, 0.002, 1e-12);
}

namespace {

// The daemon's HTTP API with its token; answers are {status, JSON body, Location header}.
struct Answer {
  int status = 0;
  json body;
  std::string location;
};
struct FrameApi {
  httplib::Client http;
  httplib::Headers auth;
  FrameApi(const DaemonProcess& d, const std::string& token_file) : http("127.0.0.1", d.port()) {
    http.set_read_timeout(60, 0);
    auth = {{"Authorization", "Bearer " + readToken(token_file)}};
  }
  static Answer answer(const httplib::Result& r) {
    if (!r) return {};
    return {r->status, json::parse(r->body, nullptr, false), r->get_header_value("Location")};
  }
  Answer get(const std::string& path) { return answer(http.Get(("/api/v1" + path).c_str(), auth)); }
  Answer post(const std::string& path, const json& body) {
    return answer(http.Post(("/api/v1" + path).c_str(), auth, body.dump(), "application/json"));
  }
};

double secondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

TEST(Calibration, TheFrameCalibrationIsAJobThatLeavesTheApiAnsweringAndRefusesBadInputBeforeMoving) {
  // Real time, so that the push lasts seconds (about ten: a quicker approach and push than the defaults).
  const auto dir = tempDir("calibration-frame-job");
  writeFile(dir / "bench.toml", simConfig("real"));
  const std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running()) << d.stderrText();
  FrameApi api(d, db + ".token");
  const json quick{{"approach_speed_mm_s", 1.2}, {"speed_mm_s", 0.05}};

  // Bad input is refused with the reason, and nothing is stored or moves.
  // The stage position as the daemon's idle monitor last read it (NaN until it has).
  auto position = [&]() -> double {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    for (;;) {
      const json live = api.get("/status").body.value("live", json());
      if (live.is_object() && live["position_mm"].is_number()) return live["position_mm"].get<double>();
      if (std::chrono::steady_clock::now() > until) return NAN;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  };
  const double before_mm = position();
  ASSERT_TRUE(std::isfinite(before_mm));
  const std::vector<std::tuple<json, int, std::string>> bad = {
      {{{"params", {{"max_force_n", 1e7}}}}, 422, "max_force_n"},
      {{{"params", {{"speed_mm_s", -1.0}}}}, 422, "speed_mm_s"},
      {{{"params", {{"approach_speed_mm_s", 500.0}}}}, 422, "approach_speed_mm_s"},
      {{{"params", {{"push_depth_mm", 1.0}}}}, 422, "push_depth_mm"},
      {{{"params", {{"speed_mm_s", "fast"}}}}, 422, "speed_mm_s"},
      {{{"stiffness_n_per_mm", -5.0}}, 422, "stiffness_n_per_mm"},
      {{{"note", 5}}, 400, "note"},
      {{{"colour", "red"}}, 400, "colour"},
  };
  for (const auto& [body, status, names] : bad) {
    auto r = api.post("/calibrations/frame", body);
    EXPECT_EQ(r.status, status) << body.dump() << " " << r.body.dump();
    EXPECT_NE(r.body["error"]["message"].get<std::string>().find(names), std::string::npos) << r.body.dump();
  }
  auto cli_bad = d.cli("calibrate-frame --set speed_mm_s=50 --json");
  EXPECT_NE(cli_bad.exit_code, 0);
  EXPECT_NE(json::parse(cli_bad.out)["error"].get<std::string>().find("speed_mm_s"), std::string::npos)
      << cli_bad.out;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM runs"), 0);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM specimens"), 0);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM calibrations"), 0);
  EXPECT_NEAR(position(), before_mm, 1e-3);

  // Accepted at once (202), with where to follow it, while its run has not even ended.
  const auto posted = std::chrono::steady_clock::now();
  auto job = api.post("/calibrations/frame", {{"params", quick}, {"note", "job test"}});
  const double post_s = secondsSince(posted);
  ASSERT_EQ(job.status, 202) << job.body.dump();
  const std::int64_t run = job.body["run"]["id"];
  const std::string path = "/calibrations/frame/" + std::to_string(run);
  EXPECT_EQ(job.location, "/api/v1" + path);
  EXPECT_EQ(job.body["location"], "/api/v1" + path);
  EXPECT_TRUE(job.body["state"] == "queued" || job.body["state"] == "running") << job.body.dump();
  EXPECT_TRUE(job.body["calibration"].is_null());
  EXPECT_LT(post_s, 2.0);

  // While the stage pushes, the API answers at once; recovery moves are refused (the run holds the bench).
  auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  Answer polled = api.get(path);
  while (polled.body["state"] == "queued" && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    polled = api.get(path);
  }
  ASSERT_EQ(polled.body["state"], "running") << polled.body.dump();
  for (int i = 0; i < 5; ++i) {
    const auto t = std::chrono::steady_clock::now();
    auto status = api.get("/status");
    EXPECT_LT(secondsSince(t), 1.0) << "GET /status";
    EXPECT_EQ(status.status, 200);
    EXPECT_EQ(status.body["active_run"], run);
    const auto t2 = std::chrono::steady_clock::now();
    auto runs = api.get("/runs");
    EXPECT_LT(secondsSince(t2), 1.0) << "GET /runs";
    ASSERT_EQ(runs.status, 200);
    ASSERT_FALSE(runs.body.empty());
    EXPECT_EQ(runs.body[0]["id"], run);
  }
  auto jog = api.post("/jog", {{"distance_mm", 1.0}});
  EXPECT_EQ(jog.status, 409) << jog.body.dump();
  EXPECT_EQ(api.get(path).body["state"], "running");  // all of the above happened during the push

  // Then it completes: the run and the calibration it stored, active for every later run.
  deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  for (polled = api.get(path); polled.body["state"] != "completed" && polled.body["state"] != "failed" &&
                               std::chrono::steady_clock::now() < deadline;
       polled = api.get(path))
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  ASSERT_EQ(polled.body["state"], "completed") << polled.body.dump();
  EXPECT_EQ(polled.body["run"]["state"], "completed");
  EXPECT_TRUE(polled.body["error"].is_null());
  const json& c = polled.body["calibration"];
  EXPECT_EQ(c["cell_type"], "rigid_stop");
  EXPECT_EQ(c["state"], "active");
  EXPECT_EQ(c["note"], "job test");
  EXPECT_EQ(c["runs"], json::array({run}));
  EXPECT_GT(c["params"]["frame_compliance_mm_per_n"]["value"].get<double>(), 0);
  EXPECT_EQ(api.get("/calibrations/frame/999").status, 404);

  // The CLI follows the job to its end and shows what was stored.
  auto cli = d.cli("calibrate-frame --set approach_speed_mm_s=1.2 --set speed_mm_s=0.05");
  ASSERT_EQ(cli.exit_code, 0) << cli.out;
  EXPECT_NE(cli.out.find("queued"), std::string::npos) << cli.out;
  EXPECT_NE(cli.out.find("every later run subtracts"), std::string::npos) << cli.out;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM calibrations WHERE cell_type='rigid_stop' AND state='active'"),
            1);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM calibrations WHERE cell_type='rigid_stop'"), 2);

  // Aborted mid-push: the job fails, saying so, and stores no calibration.
  auto doomed = api.post("/calibrations/frame", {{"params", quick}});
  ASSERT_EQ(doomed.status, 202) << doomed.body.dump();
  const std::string doomed_run = doomed.body["run"]["id"].dump();
  const std::string doomed_path = "/calibrations/frame/" + doomed_run;
  deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  for (polled = api.get(doomed_path);
       polled.body["state"] == "queued" && std::chrono::steady_clock::now() < deadline;
       polled = api.get(doomed_path))
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_EQ(polled.body["state"], "running") << polled.body.dump();
  EXPECT_EQ(api.post("/runs/" + doomed_run + "/abort", json::object()).status, 200);
  deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  for (polled = api.get(doomed_path);
       polled.body["state"] != "failed" && std::chrono::steady_clock::now() < deadline;
       polled = api.get(doomed_path))
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_EQ(polled.body["state"], "failed") << polled.body.dump();
  EXPECT_EQ(polled.body["run"]["state"], "aborted");
  EXPECT_NE(polled.body["error"].get<std::string>().find("ended aborted"), std::string::npos)
      << polled.body.dump();
  EXPECT_TRUE(polled.body["calibration"].is_null());
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM calibrations WHERE cell_type='rigid_stop'"), 2);
}
