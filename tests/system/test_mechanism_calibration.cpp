// The mechanism calibration through the daemon process and the CLI: seven four-bar prints of one batch whose
// hidden deviations (stiffer hinges, larger cells, a soft pin, more friction) the nominal slot drive does not
// know, driven by motion runs on the simulated bench; a calibration fitted on five predicts the other two's
// tracked paths and handle force; its report draws them; later runs predict with it, repredict and
// `sim mechanism --calibration` use it, and runs of another kind are refused.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "tests/system/daemon_process.h"

using namespace metabench::testing;
using json = nlohmann::json;

namespace {

// A camera over the mechanism as in the motion tests (no plane calibration: the scale from the marker side).
const char* kCamera =
    "[devices.camera]\ndriver = \"sim-camera\"\nfps = 15\nmarker_size_mm = 6\nnoise_sigma = 2\n"
    "tilt_deg = 0\nspecimen_y_mm = 0\nview_x_mm = 45\nview_y_mm = 30\n"
    "[tracking]\ndictionary = \"4x4_50\"\nmarker_size_mm = 6\n";

std::string list(const std::vector<int>& ids, std::size_t from, std::size_t to) {
  std::string out;
  for (std::size_t i = from; i < to; ++i) out += (out.empty() ? "" : ",") + std::to_string(ids[i]);
  return out;
}

double result(const json& run, const std::string& name, const char* source) {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

}  // namespace

TEST(MechanismCalibration, FivePrintsCalibratedPredictTheOtherTwosPathsAndForce) {
  const auto started = std::chrono::steady_clock::now();
  // The batch: hinges 30 % stiffer than drawn, cells 4 % larger, a pin compliance of 0.3 mm/N (the handle
  // lags the stage by 0.3 mm at the peak) and 0.06 N of pin friction; each print's hinges scatter by 1 %; no
  // wear (one stroke per run).
  auto b = startSimBench("mech-calibration",
                         {{"mech_hinge_scatter_pct = 10", "mech_hinge_scatter_pct = 1"},
                          {"mech_hinge_stiffness_factor = 1.0", "mech_hinge_stiffness_factor = 1.3"},
                          {"mech_scale_factor = 1.01", "mech_scale_factor = 1.04"},
                          {"mech_hinge_compliance_mm_per_n = 0.02", "mech_hinge_compliance_mm_per_n = 0.3"},
                          {"mech_friction_n = 0.02", "mech_friction_n = 0.06"},
                          {"mech_fatigue_life_cycles = 50000", "mech_fatigue_life_cycles = 0"},
                          // A print's drive is solved when it is mounted, which holds the sampler on a busy
                          // machine (README "Mechanisms").
                          {"watchdog_ms = 250", "watchdog_ms = 5000"}},
                         kCamera);
  DaemonProcess& d = *b.daemon;
  ASSERT_TRUE(d.running()) << d.stderrText();
  const std::string file = std::string(METABENCH_SOURCE_DIR) + "/config/mechanisms/four_bar.json";

  // A motion run of `specimen` at 10 mm/s, 200 samples/s: every stroke recorded at that rate (stroke / speed
  // seconds of samples), however many runs came before it in this daemon.
  auto runMotion = [&](int specimen) {
    const auto t0 = std::chrono::steady_clock::now();
    auto run = d.cli("run motion --specimen " + std::to_string(specimen) +
                     " --set speed_mm_s=10 --set sample_rate_hz=200 --wait --json");
    EXPECT_EQ(run.exit_code, 0) << run.out;
    const int id = json::parse(run.out)["id"];
    const double stroke_mm =
        json::parse(d.cli("show " + std::to_string(id) + " --json").out)["params"]["stroke_mm"].get<double>();
    const auto pushed =
        scalar(b.db, "SELECT count(*) FROM samples WHERE run_id=" + std::to_string(id) + " AND phase=2");
    const auto returned =
        scalar(b.db, "SELECT count(*) FROM samples WHERE run_id=" + std::to_string(id) + " AND phase=3");
    std::cout << "run " << id << ": "
              << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() << " s, "
              << pushed << " samples on the push, " << returned << " on the return\n";
    EXPECT_GE(pushed, 0.95 * stroke_mm / 10 * 200) << "run " << id;
    EXPECT_GE(returned, 0.95 * stroke_mm / 10 * 200) << "run " << id;
    return id;
  };

  // Seven prints of the four-bar (one design: its nominal drive is solved once, each print's own once).
  std::vector<int> runs;
  for (int i = 0; i < 7; ++i) {
    auto add = d.cli("specimen add --type mechanism --label FB-" + std::to_string(i) +
                     " --material PLA --batch M1 --mechanism " + file +
                     " --set cell_size_mm=20 --set hinge_stiffness_nmm=5 --set markers=21,7,33,24 --json");
    ASSERT_EQ(add.exit_code, 0) << add.out;
    const int specimen = json::parse(add.out)["id"];
    const int id = runMotion(specimen);
    runs.push_back(id);
  }
  for (int id : runs) {
    auto r = json::parse(d.cli("show " + std::to_string(id) + " --json").out);
    ASSERT_EQ(r["state"], "completed") << r.dump(1);
    EXPECT_TRUE(r["calibration_id"].is_null());
    EXPECT_EQ(result(r, "markers_tracked", "measured"), 4) << "run " << id;
  }

  auto cal = d.cli("calibrate --model slot-drive --runs " + list(runs, 0, 5) + " --validate-runs " +
                   list(runs, 5, 7) + " --json");
  ASSERT_EQ(cal.exit_code, 0) << cal.out;
  const json c = json::parse(cal.out);
  EXPECT_EQ(c["cell_type"], "mechanism");
  EXPECT_EQ(c["scope"]["batch"], "M1");
  EXPECT_EQ(c["residual"]["unit"], "scatter");
  for (const char* name : {"hinge_stiffness_factor", "scale_factor", "compliance_mm_per_n", "friction_n"}) {
    EXPECT_EQ(c["params"][name]["status"], "fitted") << name << ": " << c["params"].dump();
    std::cout << std::left << std::setw(24) << name << std::right << std::setprecision(4)
              << c["params"][name]["value"].get<double>() << " +- "
              << (c["params"][name]["sigma"].is_number() ? c["params"][name]["sigma"].get<double>() : NAN)
              << "\n";
  }
  std::cout << "residual RMS " << c["residual"]["before"].get<double>() << " -> "
            << c["residual"]["after"].get<double>() << " (units of each quantity's scatter)\n";
  // What it recovered, in effect: the batch's deviations. The fitted compliance also holds the load frame's
  // own (the virtual frame is 0.0015 mm/N softer than the bench subtracts), and the scale the tracker's.
  EXPECT_NEAR(c["params"]["hinge_stiffness_factor"]["value"].get<double>(), 1.3, 0.05);
  EXPECT_NEAR(c["params"]["scale_factor"]["value"].get<double>(), 1.04, 0.01);
  EXPECT_NEAR(c["params"]["compliance_mm_per_n"]["value"].get<double>(), 0.3, 0.03);
  EXPECT_NEAR(c["params"]["friction_n"]["value"].get<double>(), 0.06, 0.015);
  EXPECT_LT(c["residual"]["after"].get<double>(), 0.3 * c["residual"]["before"].get<double>());

  // The table: per quantity, before (nominal) and after, on the two prints not fitted.
  const json& summary = c["validation"]["held_out"]["summary"];
  std::cout << "quantity              before mean / max        after mean / max   (2 runs not fitted)\n";
  auto cell = [](const json& s, const char* when, const char* what) {
    std::ostringstream out;
    const json& v = s[when];
    if (v.contains("unit")) {
      out << std::fixed << std::setprecision(3)
          << v[what[0] == 'm' && what[1] == 'e' ? "mean" : "max"].get<double>() << " "
          << v["unit"].get<std::string>();
    } else {
      out << std::fixed << std::setprecision(2) << v[what].get<double>() << " %";
    }
    return out.str();
  };
  for (const char* q : {"path_rms_mm", "path_rigid_rms_mm", "force_rms_n", "handle_force_max_n"}) {
    ASSERT_TRUE(summary.contains(q)) << q << ": " << summary.dump();
    const json& s = summary[q];
    const bool pct = !s["before"].contains("unit");
    std::cout << std::left << std::setw(20) << q << std::right << std::setw(11)
              << cell(s, "before", pct ? "mean_abs_pct" : "mean") << " /" << std::setw(9)
              << cell(s, "before", pct ? "max_abs_pct" : "max") << std::setw(12)
              << cell(s, "after", pct ? "mean_abs_pct" : "mean") << " /" << std::setw(9)
              << cell(s, "after", pct ? "max_abs_pct" : "max") << "\n";
    EXPECT_EQ(s["after"]["runs"], 2) << q;
  }
  // The nominal drive is 10-15 % off on the peak force and by the scale on the paths. Calibrated, the force
  // follows within the prints' own hinge scatter, and the paths, with their size (rigid) or without it, to
  // the tracker's noise: measured 0.016-0.017 mm on both, 0.005-0.006 N on the force (README "Calibration",
  // "Mechanisms"); the bounds leave about three times that.
  const json& force_max = summary["handle_force_max_n"];
  EXPECT_GT(force_max["before"]["mean_abs_pct"].get<double>(), 8.0);
  EXPECT_LT(force_max["after"]["mean_abs_pct"].get<double>(), 3.0);
  EXPECT_LT(force_max["after"]["max_abs_pct"].get<double>(), 5.0);
  const json& force = summary["force_rms_n"];
  EXPECT_LT(force["after"]["max"].get<double>(), 0.15 * force["before"]["mean"].get<double>());
  const json& rigid = summary["path_rigid_rms_mm"];
  EXPECT_GT(rigid["before"]["mean"].get<double>(), 1.0);
  EXPECT_LT(rigid["after"]["max"].get<double>(), 0.05);
  const json& path = summary["path_rms_mm"];
  EXPECT_GT(path["before"]["mean"].get<double>(), 0.15);
  EXPECT_LT(path["after"]["max"].get<double>(), 0.05);

  // The report: per run drawn its handle force over stage deflection and its rigid path error, measured
  // against the nominal and the calibrated drive, then the parameters and the errors in their own units.
  const std::int64_t cal_id = c["id"];
  const std::string id = std::to_string(cal_id);
  const auto svg = b.dir / "mechanism-calibration.svg", png = b.dir / "mechanism-calibration.png";
  for (const auto& f : {svg, png}) {
    auto report = d.cli("report --calibration " + id + " -o " + f.string() + " --json");
    ASSERT_EQ(report.exit_code, 0) << report.out;
    EXPECT_EQ(json::parse(report.out)["calibration"], cal_id);
  }
  const std::string picture = readFile(svg), image = readFile(png);
  EXPECT_EQ(image.substr(0, 4), "\x89PNG");
  EXPECT_GT(image.size(), 100000u);  // six panels of curves and the tables, not an empty frame
  EXPECT_GT(picture.size(), 100000u);
  // Drawn: the first four fitted runs and both validation runs; the fifth fitted one is left out.
  std::vector<std::string> wants = {"measured push",           "measured return",
                                    "before: nominal model",   "after: calibration " + id,
                                    "[v] not fitted",          "handle force F [N]",
                                    "stage deflection d [mm]", "rigid path error",
                                    "path error [mm]",         "drawn: 6 of its 7 runs",
                                    "fitted runs (5 runs)",    "validation on runs not fitted (2 runs)",
                                    "path rigid rms [mm]",     "force rms [N]",
                                    "handle force max [N]",    "+/- sigma"};
  for (std::size_t i : {0, 1, 2, 3, 5, 6})
    wants.push_back("run " + std::to_string(runs[i]) + "  FB-" + std::to_string(i));
  // The fitted values as the table prints them (5 significant figures).
  for (const char* name : {"hinge_stiffness_factor", "scale_factor", "compliance_mm_per_n", "friction_n"}) {
    char value[32];
    std::snprintf(value, sizeof value, "%.5g", c["params"][name]["value"].get<double>());
    wants.push_back(name);
    wants.push_back(std::string(">") + value + "<");
  }
  // The validation's path error after calibration in mm (3 significant figures), not in %.
  {
    const double v = rigid["after"]["mean"].get<double>();
    char text[32];
    std::snprintf(text, sizeof text, v >= 1 ? "%.2f mm" : "%#.3g mm", v);
    wants.push_back(std::string(">") + text + "<");
  }
  for (const auto& want : wants) EXPECT_NE(picture.find(want), std::string::npos) << want;
  EXPECT_EQ(picture.find("run " + std::to_string(runs[4]) + "  FB-4"), std::string::npos);  // not drawn
  // The curves: per run drawn the measured strokes, both predictions of them and of each marker's path
  // error (four markers); the measured ones are real strokes, not a few points.
  auto lines = [&](const std::string& color, std::size_t min_points) {
    std::size_t n = 0;
    const std::string tag = "<polyline fill=\"none\" stroke=\"" + color + "\"";
    for (auto at = picture.find(tag); at != std::string::npos; at = picture.find(tag, at + 1)) {
      const auto points = picture.find("points=\"", at), end = picture.find('"', points + 8);
      if (points == std::string::npos || end == std::string::npos) break;
      const std::string list = picture.substr(points + 8, end - points - 8);
      if (static_cast<std::size_t>(std::count(list.begin(), list.end(), ',')) >= min_points) ++n;
    }
    return n;
  };
  EXPECT_GE(lines("#0d47a1", 50), 6u);      // measured pushes
  EXPECT_GE(lines("#e65100", 10), 6u * 6);  // nominal: push, return, four path errors
  EXPECT_GE(lines("#2e7d32", 10), 6u * 6);  // calibrated: the same
  // Bad input: exit 2, nothing written.
  auto refused = [&](const std::string& args, const std::filesystem::path& file, const std::string& says) {
    auto out = d.cli("report " + args + " -o " + file.string() + " 2>&1");
    EXPECT_EQ(out.exit_code, 2) << args << "\n" << out.out;
    EXPECT_NE(out.out.find(says), std::string::npos) << args << "\n" << out.out;
    EXPECT_FALSE(std::filesystem::exists(file)) << file;
  };
  refused("--calibration 999", b.dir / "unknown.png", "no calibration 999");
  refused("--calibration " + id, b.dir / "no-such-folder" / "report.png", "cannot write report file");
  refused("--calibration " + id, b.dir / "no-such-folder" / "report.svg", "cannot write report file");

  // A later run of the batch predicts with it and names it; its measured path error against the calibrated
  // prediction is below the nominal one's of the same print.
  const std::string last = std::to_string(runs[6]);
  const int again = runMotion(json::parse(d.cli("show " + last + " --json").out)["specimen"].get<int>());
  const json r2 = json::parse(d.cli("show " + std::to_string(again) + " --json").out);
  const json r1 = json::parse(d.cli("show " + last + " --json").out);
  EXPECT_EQ(r2["calibration_id"], cal_id);
  EXPECT_LT(result(r2, "path_rms_mm", "measured"), result(r1, "path_rms_mm", "measured"));
  const double f2 = result(r2, "handle_force_max_n", "measured"),
               p2 = result(r2, "handle_force_max_n", "predicted");
  EXPECT_LT(std::abs(p2 - f2) / f2, 0.05);

  // repredict: a stored motion run under the calibration and under the nominal model.
  auto rep = d.cli("repredict " + last + " --calibration " + std::to_string(cal_id) + " --json");
  ASSERT_EQ(rep.exit_code, 0) << rep.out;
  const json rp = json::parse(rep.out);
  const double calibrated = rp["repredictions"][0]["predicted"]["handle_force_max_n"]["value"].get<double>();
  EXPECT_NEAR(calibrated, p2, 1e-6 * p2);
  auto nom = d.cli("repredict " + last + " --calibration none --json");
  ASSERT_EQ(nom.exit_code, 0) << nom.out;
  EXPECT_NEAR(
      json::parse(nom.out)["repredictions"][0]["predicted"]["handle_force_max_n"]["value"].get<double>(),
      result(r1, "handle_force_max_n", "predicted"), 1e-9);

  // sim mechanism with the calibration: the same drive the runs were predicted with.
  auto sim = d.cli("sim mechanism " + file + " --calibration " + std::to_string(cal_id) +
                   " --set cell_size_mm=20 --set hinge_stiffness_nmm=5 --points 201 --json");
  ASSERT_EQ(sim.exit_code, 0) << sim.out;
  const json sj = json::parse(sim.out);
  EXPECT_EQ(sj["calibration_id"], cal_id);
  double peak = 0;
  for (const auto& s : sj["samples"]) peak = std::max(peak, s["push_force_n"].get<double>());
  EXPECT_NEAR(peak, p2, 0.01 * p2);
  auto sim_none = d.cli("sim mechanism " + file + " --calibration none --set cell_size_mm=20 --json");
  ASSERT_EQ(sim_none.exit_code, 0) << sim_none.out;
  EXPECT_TRUE(json::parse(sim_none.out)["calibration_id"].is_null());
  EXPECT_EQ(d.cli("sim mechanism " + file + " --calibration x").exit_code, 2);

  // Refused: another model's calibration of mechanism runs.
  auto wrong = d.cli("calibrate --model bit-cell --runs " + list(runs, 0, 3) + " 2>&1");
  EXPECT_EQ(wrong.exit_code, 2);
  EXPECT_NE(wrong.out.find("predicted by slot-drive"), std::string::npos) << wrong.out;
  auto frame = d.cli("calibrate --model load-frame --runs " + list(runs, 0, 2) + " 2>&1");
  EXPECT_EQ(frame.exit_code, 2);
  EXPECT_NE(frame.out.find("predicted by slot-drive"), std::string::npos) << frame.out;

  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  std::cout << "took " << seconds << " s\n";
}
