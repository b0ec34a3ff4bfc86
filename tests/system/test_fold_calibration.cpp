// Fold-row calibration through the daemon process and the CLI: eight rows of one batch on the simulated
// bench, calibrated on four and validated on the other four (fold forces much closer after than before, the
// figures printed); the thesis's Fig. 6.11 row imported from its dataset file and calibrated, its provenance
// shown; bad input refused with nothing stored.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <iomanip>
#include <iostream>

#include <nlohmann/json.hpp>

#include "tests/system/daemon_process.h"

using namespace metabench::testing;
using json = nlohmann::json;

namespace {

const std::string kDataset =
    std::string(METABENCH_SOURCE_DIR) + "/config/datasets/thesis_fig6_11_fold_row.json";

double result(const json& run, const std::string& name, const char* source) {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

std::string list(const std::vector<int>& ids, std::size_t from, std::size_t to) {
  std::string out;
  for (std::size_t i = from; i < to; ++i) out += (out.empty() ? "" : ",") + std::to_string(ids[i]);
  return out;
}

// Mean and largest |error| in % over every fold force of the validation's runs, before and after.
struct ForceErrors {
  double before_mean = 0, before_max = 0, after_mean = 0, after_max = 0;
  int folds = 0;
};
ForceErrors foldForceErrors(const json& validation) {
  ForceErrors e;
  for (const auto& run : validation["runs"]) {
    for (const auto& [name, q] : run["quantities"].items()) {
      if (name.rfind("fold_", 0) != 0 || name.find("_force_n") == std::string::npos) continue;
      const double b = std::abs(q["before_error_pct"].get<double>()),
                   a = std::abs(q["after_error_pct"].get<double>());
      e.before_mean += b, e.after_mean += a, ++e.folds;
      e.before_max = std::max(e.before_max, b), e.after_max = std::max(e.after_max, a);
    }
  }
  if (e.folds > 0) e.before_mean /= e.folds, e.after_mean /= e.folds;
  return e;
}

}  // namespace

TEST(FoldCalibration, FourRowsCalibratedPredictTheFoldForcesOfFourOthers) {
  // A batch of its own: TPU printed 25 % stiffer than the datasheet, every hinge 0.03 mm thick, each hinge
  // its own 0.01 mm scatter.
  auto b =
      startSimBench("fold-calibration", {{"fold_modulus_factor = 1.08", "fold_modulus_factor = 1.25"},
                                         {"fold_hinge_offset_mm = 0.0", "fold_hinge_offset_mm = 0.03"},
                                         {"fold_hinge_scatter_mm = 0.03", "fold_hinge_scatter_mm = 0.01"}});
  DaemonProcess& d = *b.daemon;
  ASSERT_TRUE(d.running()) << d.stderrText();
  const std::vector<std::string> rows = {"0.6,0.8,0.4,1.0", "0.4,0.6",     "0.5,0.7,0.9", "1.0,0.8,0.6",
                                         "0.3,0.9,1.2",     "0.7,0.5,1.1", "0.45,0.85",   "0.55,0.95,0.75"};
  std::vector<int> runs, specimens;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    auto add = d.cli("specimen add --type fold_row --label ROW-" + std::to_string(i) +
                     " --material ninjaflex --batch T1 --set hinge_thickness_mm=" + rows[i] + " --json");
    ASSERT_EQ(add.exit_code, 0) << add.out;
    specimens.push_back(json::parse(add.out)["id"]);
    auto run = d.cli("run fold --specimen " + std::to_string(specimens.back()) + " --wait --json");
    ASSERT_EQ(run.exit_code, 0) << run.out;
    const json r = json::parse(run.out);
    ASSERT_EQ(r["state"], "completed");
    EXPECT_TRUE(r["calibration_id"].is_null());
    runs.push_back(r["id"]);
  }

  auto cal = d.cli("calibrate --model fold-row --runs " + list(runs, 0, 4) + " --validate-runs " +
                   list(runs, 4, 8) + " --json");
  ASSERT_EQ(cal.exit_code, 0) << cal.out;
  const json c = json::parse(cal.out);
  EXPECT_EQ(c["cell_type"], "fold_row");
  EXPECT_EQ(c["scope"]["batch"], "T1");
  EXPECT_EQ(c["scope"]["material"], "ninjaflex");
  EXPECT_EQ(c["residual"]["unit"], "%");
  EXPECT_EQ(c["fit"]["clusters"]["count"], 4);  // four rows for three parameters: the prints are the clusters
  for (const char* name : {"modulus_factor", "hinge_offset_mm", "prefold_factor"}) {
    EXPECT_EQ(c["params"][name]["status"], "fitted") << name << ": " << c["params"].dump();
  }
  // What it recovered: the batch's modulus and hinge offset (the virtual rows fold at the model's
  // compression).
  const auto& p = c["params"];
  std::cout << "fitted: modulus_factor " << p["modulus_factor"]["value"] << " ± "
            << p["modulus_factor"]["sigma"] << ", hinge_offset_mm " << p["hinge_offset_mm"]["value"] << " ± "
            << p["hinge_offset_mm"]["sigma"] << ", prefold_factor " << p["prefold_factor"]["value"] << " ± "
            << p["prefold_factor"]["sigma"] << "\n";
  EXPECT_NEAR(p["modulus_factor"]["value"].get<double>(), 1.25,
              3 * p["modulus_factor"]["sigma"].get<double>() + 0.02);
  EXPECT_NEAR(p["hinge_offset_mm"]["value"].get<double>(), 0.03,
              3 * p["hinge_offset_mm"]["sigma"].get<double>() + 0.01);
  EXPECT_NEAR(p["prefold_factor"]["value"].get<double>(), 1.0, 0.03);
  std::cout << "residual RMS " << c["residual"]["before"] << " % -> " << c["residual"]["after"] << " %\n";
  EXPECT_LT(c["residual"]["after"].get<double>(), 0.2 * c["residual"]["before"].get<double>());

  // The figures: every fold force of the four rows not fitted, before and after.
  const ForceErrors e = foldForceErrors(c["validation"]["held_out"]);
  std::cout << "fold forces of the " << e.folds << " folds not fitted:  nominal mean " << std::fixed
            << std::setprecision(2) << e.before_mean << " % (max " << e.before_max << " %)  calibrated mean "
            << e.after_mean << " % (max " << e.after_max << " %)\n";
  const json& summary = c["validation"]["held_out"]["summary"];
  for (const auto& [q, s] : summary.items()) {
    if (!s["before"].is_object() || !s["after"].is_object()) continue;
    std::cout << "  " << std::left << std::setw(22) << q << std::right << std::setw(8)
              << s["before"]["mean_abs_pct"].get<double>() << " % ->" << std::setw(7)
              << s["after"]["mean_abs_pct"].get<double>() << " %  (" << s["after"]["runs"] << " rows)\n";
  }
  std::cout.unsetf(std::ios::fixed);
  EXPECT_EQ(e.folds, 11);
  EXPECT_GT(e.before_mean, 20.0);  // the nominal model: the batch's stiffer TPU and thicker hinges
  EXPECT_LT(e.after_mean, 0.2 * e.before_mean);
  EXPECT_LT(e.after_max, e.before_mean);
  ASSERT_TRUE(summary.contains("stiffness_n_per_mm"));
  EXPECT_LT(summary["stiffness_n_per_mm"]["after"]["mean_abs_pct"].get<double>(),
            summary["stiffness_n_per_mm"]["before"]["mean_abs_pct"].get<double>());

  // A later run of the batch predicts with it and says so.
  const std::int64_t cal_id = c["id"];
  auto again =
      json::parse(d.cli("run fold --specimen " + std::to_string(specimens[5]) + " --wait --json").out);
  EXPECT_EQ(again["calibration_id"], cal_id);
  for (int k = 1; k <= 3; ++k) {
    const std::string q = "fold_" + std::to_string(k) + "_force_n";
    const double m = result(again, q, "measured"), pr = result(again, q, "predicted");
    EXPECT_LT(std::abs(pr - m) / m, 0.05) << q << ": predicted " << pr << ", measured " << m;
  }

  // The offline predictor with the same calibration gives the run's predicted folds; with none, the nominal
  // ones the first rows were predicted with.
  auto offline = d.cli("sim fold --material ninjaflex --set hinge_thickness_mm=" + rows[5] +
                       " --calibration " + std::to_string(cal_id) + " --json");
  ASSERT_EQ(offline.exit_code, 0) << offline.out;
  const json sim = json::parse(offline.out);
  EXPECT_EQ(sim["calibration_id"], cal_id);
  ASSERT_EQ(sim["events"].size(), 3u);
  for (int k = 1; k <= 3; ++k) {
    const double predicted = result(again, "fold_" + std::to_string(k) + "_force_n", "predicted");
    EXPECT_NEAR(sim["events"][k - 1]["force_n"].get<double>(), predicted, 0.005 * predicted) << "fold " << k;
  }
  auto plain = json::parse(d.cli("sim fold --material ninjaflex --set hinge_thickness_mm=" + rows[0] +
                                 " --calibration none --json")
                               .out);
  EXPECT_TRUE(plain["calibration_id"].is_null());
  const json first = json::parse(d.cli("show " + std::to_string(runs[0]) + " --json").out);
  for (int k = 1; k <= 4; ++k) {
    const double predicted = result(first, "fold_" + std::to_string(k) + "_force_n", "predicted");
    EXPECT_NEAR(plain["events"][k - 1]["force_n"].get<double>(), predicted, 0.005 * predicted)
        << "fold " << k;
  }
  auto spring_cal = d.cli("sim fold --set hinge_thickness_mm=0.6,0.8 --calibration 999 2>&1");
  EXPECT_EQ(spring_cal.exit_code, 2) << spring_cal.out;

  // The report: every drawn row's folds beside both predictions, the tables.
  const auto svg = b.dir / "fold-calibration.svg", png = b.dir / "fold-calibration.png";
  for (const auto& file : {svg, png}) {
    auto report = d.cli("report --calibration " + std::to_string(cal_id) + " -o " + file.string());
    ASSERT_EQ(report.exit_code, 0) << report.out;
  }
  const std::string picture = readFile(svg);
  for (const std::string& want :
       {std::string("fold force [N]"), std::string("compression [mm]"), "run " + std::to_string(runs[0]),
        "run " + std::to_string(runs[7]), std::string("before: nominal model"),
        "after: calibration " + std::to_string(cal_id), std::string("validation on runs not fitted (4 runs)"),
        std::string("fitted runs (4 runs)"), std::string("fold 1 force [N]"), std::string("hinge_offset_mm"),
        std::string("modulus_factor")})
    EXPECT_NE(picture.find(want), std::string::npos) << want;
  EXPECT_EQ(readFile(png).substr(0, 4), "\x89PNG");

  // Repredict: the first run under the calibration, beside its own nominal prediction; the nominal model
  // again gives the stored prediction exactly.
  auto rep =
      d.cli("repredict " + std::to_string(runs[0]) + " --calibration " + std::to_string(cal_id) + " --json");
  ASSERT_EQ(rep.exit_code, 0) << rep.out;
  auto nominal =
      json::parse(d.cli("repredict " + std::to_string(runs[0]) + " --calibration none --json").out);
  auto shown = json::parse(d.cli("show " + std::to_string(runs[0]) + " --json").out);
  EXPECT_TRUE(shown["calibration_id"].is_null());
  for (int k = 1; k <= 4; ++k) {
    const std::string q = "fold_" + std::to_string(k) + "_force_n";
    const double m = result(shown, q, "measured");
    const double before = result(shown, q, "predicted");
    EXPECT_DOUBLE_EQ(nominal["repredictions"][0]["predicted"][q]["value"].get<double>(), before) << q;
    const double after = shown["repredictions"][std::to_string(cal_id)][q]["value"];
    EXPECT_LT(std::abs(after - m), std::abs(before - m)) << q;
  }
}

TEST(FoldCalibration, TheThesisRowIsImportedFromItsDatasetAndCalibratesNinjaflex) {
  auto b = startSimBench("fold-calibration-thesis");
  DaemonProcess& d = *b.daemon;
  ASSERT_TRUE(d.running()) << d.stderrText();
  auto imp = d.cli("import --dataset " + kDataset + " --json");
  ASSERT_EQ(imp.exit_code, 0) << imp.out;
  const json run = json::parse(imp.out);
  EXPECT_EQ(run["source"], "imported");
  EXPECT_EQ(run["state"], "completed");
  EXPECT_EQ(run["sample_count"], 0);
  EXPECT_TRUE(run["specimen_registered"].get<bool>());
  EXPECT_EQ(run["source_file"]["file"], "thesis_fig6_11_fold_row.json");
  EXPECT_EQ(run["source_file"]["kind"], "dataset");
  EXPECT_NE(run["source_file"]["source"]["where"].get<std::string>().find("Fig. 6.11"), std::string::npos);
  // The thesis's folds, in the order they happened, and the nominal prediction beside them.
  const double forces[] = {3.0, 3.65, 6.4, 8.15};
  const int cells[] = {2, 0, 1, 3};
  for (int k = 1; k <= 4; ++k) {
    const std::string key = "fold_" + std::to_string(k) + "_";
    EXPECT_EQ(result(run, key + "force_n", "measured"), forces[k - 1]);
    EXPECT_EQ(result(run, key + "cell", "measured"), cells[k - 1]);
    EXPECT_TRUE(std::isnan(result(run, key + "position_mm", "measured")));  // not given
    EXPECT_GT(result(run, key + "force_n", "predicted"), 0);
  }
  EXPECT_EQ(result(run, "order_matches", "measured"), 1);
  const std::string id = run["id"].dump();
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM samples WHERE run_id=" + id), 0);
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM predictions WHERE run_id=" + id), 1);
  EXPECT_EQ(text(b.db, "SELECT label FROM specimens WHERE id=" + run["specimen"].dump()), "THESIS-FIG6.11");
  EXPECT_EQ(text(b.db, "SELECT material FROM specimens WHERE id=" + run["specimen"].dump()), "ninjaflex");

  // The same dataset twice would count its folds twice: refused, nothing stored.
  auto twice = d.cli("import --dataset " + kDataset + " 2>&1");
  EXPECT_EQ(twice.exit_code, 2) << twice.out;
  EXPECT_NE(twice.out.find("imported already, as run " + id), std::string::npos) << twice.out;
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM runs"), 1);
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM specimens"), 1);

  // One row of four forces: the modulus is identified (the folds as independent observations), the hinge
  // offset and the compression at the fold are not, and are held.
  auto cal =
      d.cli("calibrate --model fold-row --runs " + id +
            " --scope material=ninjaflex --note \"the thesis's Fig. 6.11 row, from its dataset\" --json");
  ASSERT_EQ(cal.exit_code, 0) << cal.out;
  const json c = json::parse(cal.out);
  EXPECT_EQ(c["scope"]["material"], "ninjaflex");
  EXPECT_EQ(c["scope"]["printer"], "");
  EXPECT_EQ(c["params"]["modulus_factor"]["status"], "fitted");
  EXPECT_EQ(c["params"]["hinge_offset_mm"]["status"], "held (not identified)");
  EXPECT_EQ(c["params"]["prefold_factor"]["status"], "held (not identified)");
  EXPECT_EQ(c["fit"]["clusters"]["count"], 0);
  // F0 and beta of the fold-force law were fitted to these four points: the modulus found is the nominal one
  // within its standard error.
  const double m = c["params"]["modulus_factor"]["value"], sigma = c["params"]["modulus_factor"]["sigma"];
  std::cout << "thesis row: modulus_factor " << m << " ± " << sigma << "\n";
  EXPECT_NEAR(m, 1.0, 2 * sigma);
  EXPECT_GT(sigma, 0.01);

  // Its provenance: run, dataset, thesis.
  auto shown = d.cli("calibration show " + c["id"].dump());
  ASSERT_EQ(shown.exit_code, 0) << shown.out;
  for (const char* says :
       {"from runs [", "thesis_fig6_11_fold_row.json", "Metamaterial Devices", "Fig. 6.11",
        "the thesis's Fig. 6.11 row", "NOT IDENTIFIED", "clusters of the standard errors: none"})
    EXPECT_NE(shown.out.find(says), std::string::npos) << says << "\n" << shown.out;

  // A NinjaFlex row registered later predicts with it (scope material=ninjaflex).
  auto add =
      d.cli("specimen add --type fold_row --material ninjaflex --set hinge_thickness_mm=0.5,0.7 --json");
  const int row = json::parse(add.out)["id"];
  auto later = json::parse(d.cli("run fold --specimen " + std::to_string(row) + " --wait --json").out);
  EXPECT_EQ(later["calibration_id"], c["id"]);
  // And the imported run can be predicted again under it.
  auto rep = d.cli("repredict " + id + " --calibration " + c["id"].dump() + " --json");
  ASSERT_EQ(rep.exit_code, 0) << rep.out;
  const double before = result(run, "fold_1_force_n", "predicted");
  const double after = json::parse(rep.out)["repredictions"][0]["predicted"]["fold_1_force_n"]["value"];
  EXPECT_NEAR(after / before, m, 1e-6);  // the modulus scales the fold force
}

TEST(FoldCalibration, BadInputIsRefusedAndNothingIsStored) {
  auto b = startSimBench("fold-calibration-bad");
  DaemonProcess& d = *b.daemon;
  ASSERT_TRUE(d.running()) << d.stderrText();
  auto expect_refused = [&](const std::string& args, const std::string& says) {
    auto out = d.cli(args + " 2>&1");
    EXPECT_EQ(out.exit_code, 2) << args << "\n" << out.out;
    EXPECT_NE(out.out.find(says), std::string::npos) << args << "\n" << out.out;
  };

  // A spring run is no fold run.
  auto add = d.cli("specimen add --type bistable_spring --label S1 --material PLA --json");
  const int spring = json::parse(add.out)["id"];
  const int spring_run =
      json::parse(d.cli("run spring --specimen " + std::to_string(spring) + " --wait --json").out)["id"];
  expect_refused("calibrate --model fold-row --runs " + std::to_string(spring_run), "bistable_spring");
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM calibrations"), 0);

  // Malformed datasets: each refused by the key at fault, and nothing stored.
  const json good = json::parse(readFile(kDataset));
  auto broken = [&](const std::string& name, const std::function<void(json&)>& change) {
    json j = good;
    change(j);
    const auto path = b.dir / name;
    writeFile(path, j.dump(2));
    return path.string();
  };
  writeFile(b.dir / "not-json.json", "{\"metabench_dataset\": 1, \"title\": ");
  expect_refused("import --dataset " + (b.dir / "not-json.json").string(),
                 "not-json.json: not a JSON document");
  expect_refused(
      "import --dataset " + broken("no-citation.json", [](json& j) { j["source"].erase("citation"); }),
      "source.citation: missing");
  expect_refused(
      "import --dataset " + broken("negative.json", [](json& j) { j["run"]["folds"][1]["force_n"] = -3.65; }),
      "run.folds[1].force_n");
  expect_refused("import --dataset " + broken("cell.json", [](json& j) { j["run"]["folds"][0]["cell"] = 9; }),
                 "run.folds[0].cell: 9 is not a cell of the row");
  expect_refused(
      "import --dataset " + broken("twice.json", [](json& j) { j["run"]["folds"][1]["cell"] = 2; }),
      "cell 2 folds twice");
  expect_refused("import --dataset " +
                     broken("hinge.json", [](json& j) { j["run"]["folds"][0]["hinge_thickness_mm"] = 0.6; }),
                 "run.folds[0].hinge_thickness_mm");
  expect_refused("import --dataset " + broken("key.json", [](json& j) { j["run"]["speed_mm_s"] = 0.5; }),
                 "run.speed_mm_s: unknown key");
  expect_refused("import --dataset " + broken("method.json", [](json& j) { j["run"]["method"] = "spring"; }),
                 "only fold runs");
  expect_refused("import --dataset " + broken("version.json", [](json& j) { j["metabench_dataset"] = 2; }),
                 "version 2 is not supported");
  expect_refused("import --dataset " + broken("row.json",
                                              [](json& j) {
                                                j["specimen"]["params"]["hinge_thickness_mm"] = {0.6, -1};
                                              }),
                 "specimen");
  expect_refused("import --dataset " + kDataset + " --method fold", "for CSV recordings");
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM runs WHERE source='imported'"), 0);
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM specimens"), 1);  // the spring only

  // A specimen of the dataset's label that is another row: refused, nothing stored.
  ASSERT_EQ(d.cli("specimen add --type fold_row --label THESIS-FIG6.11 --material ninjaflex --set "
                  "hinge_thickness_mm=0.6,0.8 --json")
                .exit_code,
            0);
  expect_refused("import --dataset " + kDataset, "exists already and is not the dataset's");
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM runs WHERE source='imported'"), 0);
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM specimens"), 2);
}
