// Calibration report picture: the spring, fold-row, frame and mechanism layouts carry their legend, panels
// and tables; PNG and SVG files; bad paths refused without a file.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <regex>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "analysis/report/calibration_report.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using analysis::CalibrationReportData;
using analysis::CalibrationReportKind;
using analysis::CurvePoint;

namespace {

// A bistable spring's push (a lobe up, a valley below zero) scaled by `k`, and its return a little lower.
std::vector<CurvePoint> lobe(double k, double shift) {
  std::vector<CurvePoint> out;
  for (int i = 0; i <= 100; ++i) {
    const double d = 0.1 * i;
    out.push_back({d, k * (std::sin(d * M_PI / 5) + 0.15 * d) - shift});
  }
  return out;
}

// A report of `kind` headed `title`, its calibrated model named `calibrated_label` in the legend.
CalibrationReportData reportData(CalibrationReportKind kind, const std::string& title,
                                 const std::string& calibrated_label) {
  CalibrationReportData r;
  r.kind = kind;
  r.title = title;
  r.calibrated_label = calibrated_label;
  return r;
}

// One set of curves of a panel: the force scale k (the nominal model is 1) and how far below the push the
// return runs.
struct Curves {
  double k, loss;
};

// A run's force panel: the measured push and return, and the nominal and calibrated predictions along them,
// each drawn by `curve(k, loss, back)`.
analysis::CalibrationCurvePanel curvePanel(
    const std::string& title, bool validation,
    const std::function<std::vector<CurvePoint>(double k, double loss, bool back)>& curve, Curves measured,
    Curves nominal, Curves calibrated) {
  analysis::CalibrationCurvePanel p;
  p.title = title;
  p.validation = validation;
  p.measured_push = curve(measured.k, measured.loss, false);
  p.measured_return = curve(measured.k, measured.loss, true);
  p.nominal_push = curve(nominal.k, nominal.loss, false);
  p.nominal_return = curve(nominal.k, nominal.loss, true);
  p.calibrated_push = curve(calibrated.k, calibrated.loss, false);
  p.calibrated_return = curve(calibrated.k, calibrated.loss, true);
  return p;
}

CalibrationReportData springData() {
  CalibrationReportData r = reportData(CalibrationReportKind::kSpring,
                                       "calibration 4   bit-cell (bistable_spring)", "calibration 4");
  r.subtitle = "scope material=PLA,batch=B1   active   fitted on runs 2-4, validated on runs 5-6";
  const auto spring = [](double k, double loss, bool back) { return lobe(k, back ? loss : 0); };
  for (int i = 0; i < 5; ++i)
    r.panels.push_back(curvePanel("run " + std::to_string(i + 2) + "  CAL-" + std::to_string(i), i >= 3,
                                  spring, {1.2, 0.2}, {1.0, 0}, {1.19, 0.19}));
  r.params = {{"modulus_factor", 1.2154, 0.011, "", "fitted"},
              {"thickness_factor", 1.0187, 0.004, "", "fitted"},
              {"loss_factor", 0.1403, 0.002, "", "fitted"},
              {"loss_width_mm", 0.3, NAN, "mm", "held (not identified)"}};
  r.errors = {{"fitted runs (3)",
               {{"charge force [N]", 30.7, 31.5, 1.55, 2.67, 3}, {"stroke [mm]", 0.12, 0.21, 0.05, 0.08, 3}}},
              {"validation on runs not fitted (2)",
               {{"charge force [N]", 29.1, 30.2, 1.8, 2.1, 2}, {"stroke [mm]", 0.2, 0.3, 0.1, 0.12, 2}}}};
  r.notes = {
      "before: the nominal model; after: calibration 4. Curves: the measured strokes and the predictions "
      "along each run's own stroke.",
      "excluded run 7: it is interrupted, not completed"};
  return r;
}

CalibrationReportData foldData() {
  CalibrationReportData r =
      reportData(CalibrationReportKind::kFold, "calibration 9   fold-row (fold_row)", "calibration 9");
  const double forces[] = {3.6, 6.4, 3.0, 8.1};
  for (int run = 0; run < 3; ++run) {
    for (int k = 0; k < 4; ++k) {
      analysis::CalibrationFold f;
      f.run = "run " + std::to_string(10 + run);
      f.validation = run == 2;
      f.fold = k + 1;
      f.cell = k;
      f.measured_force_n = forces[k];
      f.nominal_force_n = forces[k] / 1.25;
      f.calibrated_force_n = forces[k] * 1.01;
      f.measured_position_mm = 2.0 + 3 * k;
      f.nominal_position_mm = 2.1 + 3 * k;
      f.calibrated_position_mm = 2.01 + 3 * k;
      r.folds.push_back(f);
    }
  }
  r.params = {{"modulus_factor", 1.252, 0.033, "", "fitted"},
              {"hinge_offset_mm", 0.032, 0.015, "mm", "fitted"},
              {"prefold_factor", 1, NAN, "", "held (not identified)"}};
  r.errors = {{"validation on runs not fitted (1)", {{"fold 1 force [N]", 23.5, 25.9, 1.3, 3.4, 1}}}};
  return r;
}

CalibrationReportData frameData() {
  CalibrationReportData r =
      reportData(CalibrationReportKind::kFrame, "calibration 1   load-frame (rigid_stop)", "calibration 1");
  analysis::CalibrationFrameRun run;
  run.label = "run 1";
  run.fit_from_n = 4;
  run.fit_to_n = 18;
  for (int i = 0; i <= 200; ++i) run.points.push_back({0.0035 * 0.1 * i + 0.00001 * std::sin(i), 0.1 * i});
  r.frame_runs = {run};
  r.compliance_mm_per_n = 0.0035;
  r.compliance_sigma_mm_per_n = 0.00002;
  r.previous_compliance_mm_per_n = 0.002;
  r.params = {{"frame_compliance_mm_per_n", 0.0035, 0.00002, "mm/N", "fitted"}};
  return r;
}

// A mechanism's handle force over stage deflection: rising to a peak at 12 mm, k times the nominal; the
// return `friction` lower.
std::vector<CurvePoint> handleForce(double k, double friction, bool back) {
  std::vector<CurvePoint> out;
  for (int i = 0; i <= 100; ++i) {
    const double d = 0.2 * (back ? 100 - i : i);
    out.push_back({d, k * 0.5 * std::sin(d * M_PI / 24) - (back ? friction : 0)});
  }
  return out;
}

CalibrationReportData mechanismData() {
  CalibrationReportData r = reportData(CalibrationReportKind::kMechanism,
                                       "calibration 3   slot-drive (mechanism)", "calibration 3");
  const auto handle = [](double k, double friction, bool back) {
    return handleForce(k, back ? friction : 0, back);
  };
  for (int i = 0; i < 4; ++i) {
    analysis::CalibrationMechanismPanel m;
    m.force = curvePanel("run " + std::to_string(i + 5) + "  FB-" + std::to_string(i), i == 3, handle,
                         {1.3, 0.12}, {1.0, 0}, {1.29, 0.12});
    // Two markers on arcs; the nominal prediction 4 % too small, the calibrated one within 0.05 mm.
    for (int marker : {7, 21}) {
      for (int k = 0; k <= 40; ++k) {
        const double d = 0.5 * (k <= 20 ? k : 40 - k), a = d / 20, radius = marker == 7 ? 10 : 15;
        analysis::CalibrationPathPoint q;
        q.d_mm = d;
        q.marker = marker;
        q.x_mm = radius * std::cos(a);
        q.y_mm = radius * std::sin(a);
        q.nominal_x_mm = q.x_mm / 1.04;
        q.nominal_y_mm = q.y_mm / 1.04;
        q.calibrated_x_mm = q.x_mm + 0.05 * std::sin(k);
        q.calibrated_y_mm = q.y_mm;
        m.paths.push_back(q);
      }
    }
    m.nominal_path_rigid_rms_mm = 0.52;
    m.calibrated_path_rigid_rms_mm = 0.031;
    r.mechanism_runs.push_back(m);
  }
  r.params = {{"hinge_stiffness_factor", 1.2921, 0.005, "", "fitted"},
              {"scale_factor", 1.0401, 0.0002, "", "fitted"},
              {"compliance_mm_per_n", 0.26, 0.014, "mm/N", "fitted"},
              {"friction_n", 0.06, NAN, "N", "held (not identified)"}};
  r.errors = {{"validation on runs not fitted (1 run)",
               {{"handle force max [N]", 14.9, 15.2, 0.3, 0.59, 1},
                {"path rigid rms [mm]", 1.79, 1.8, 0.54, 0.541, 1, "mm"},
                {"force rms [N]", 0.106, 0.107, 0.0151, 0.0152, 1, "N"}}}};
  return r;
}

const std::filesystem::path& outDir() {
  static const metabench::testing::TestDir dir("calibration-report");
  return dir.path();
}

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

int count(const std::string& text, const std::string& what) {
  int n = 0;
  for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

}  // namespace

TEST(CalibrationReport, SpringPanelsLegendAndTables) {
  const auto r = springData();
  const std::string svg = analysis::calibrationReportSvg(r);
  for (const char* s : {"measured push", "measured return", "before: nominal model", "after: calibration 4",
                        "run 2  CAL-0", "run 6  CAL-4", "deflection d [mm]", "force F [N]", "modulus_factor",
                        "1.2154", "0.011", "held (not identified)", "loss_width_mm *", "charge force [N]",
                        "validation on runs not fitted (2)", "1.55 %", "30.70 %", "excluded run 7"})
    EXPECT_NE(svg.find(s), std::string::npos) << s;
  // One panel per run, each with its axis titles; the runs not fitted are marked.
  EXPECT_EQ(count(svg, "deflection d [mm]"), 5);
  EXPECT_EQ(count(svg, "[v] not fitted"), 2);
  // The picture grows with its content: two rows of panels and the tables.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(svg, m, std::regex("viewBox=\"0 0 1100[.0-9]* ([0-9.]+)\"")));
  EXPECT_GT(std::stod(m[1]), 900);
  // A sixth run is drawn, a seventh is not.
  auto more = r;
  while (more.panels.size() < 7) {
    more.panels.push_back(more.panels.back());
    more.panels.back().title = "run " + std::to_string(more.panels.size() + 1) + "  extra";
  }
  const std::string seven = analysis::calibrationReportSvg(more);
  EXPECT_NE(seven.find("run 7  extra"), std::string::npos);
  EXPECT_EQ(seven.find("run 8  extra"), std::string::npos);
}

TEST(CalibrationReport, FoldRowShowsEveryFoldAndItsRun) {
  const std::string svg = analysis::calibrationReportSvg(foldData());
  for (const char* s : {"fold force [N]", "compression [mm]", "run 10", "run 12", "before: nominal model",
                        "after: calibration 9", "runs not fitted (validation)", "prefold_factor *",
                        "fold 1 force [N]", "23.50 %"})
    EXPECT_NE(svg.find(s), std::string::npos) << s;
  // Without compressions the second panel is left out and the picture says why.
  auto forces_only = foldData();
  for (auto& f : forces_only.folds) f.measured_position_mm = NAN;
  const std::string f = analysis::calibrationReportSvg(forces_only);
  EXPECT_EQ(f.find("compression [mm]"), std::string::npos);
  EXPECT_NE(f.find("no compressions measured"), std::string::npos);
}

TEST(CalibrationReport, FrameShowsTheFittedComplianceWithItsSigma) {
  const std::string svg = analysis::calibrationReportSvg(frameData());
  for (const char* s : {"fitted 0.0035 +/- 2e-05 mm/N", "run 1", "before: in use when measured",
                        "frame deflection [mm]", "force F [N]", "frame_compliance_mm_per_n", "mm/N"})
    EXPECT_NE(svg.find(s), std::string::npos) << s;
}

TEST(CalibrationReport, MechanismForceAndPathErrorPerRunAndErrorsInTheirUnits) {
  const std::string svg = analysis::calibrationReportSvg(mechanismData());
  for (const char* s :
       {"measured push", "measured return", "before: nominal model", "after: calibration 3", "run 5  FB-0",
        "run 8  FB-3", "handle force F [N]", "path error [mm]", "rigid path error",
        "RMS 0.520 -&gt; 0.0310 mm", "hinge_stiffness_factor", "1.2921", "friction_n *",
        "handle force max [N]", ">14.90 %<", ">1.79 mm<", ">0.540 mm<", ">0.0151 N<", "in mm and N, the RMS"})
    EXPECT_NE(svg.find(s), std::string::npos) << s;
  // Per run a force panel and a path panel, each with its stage deflection axis; the run not fitted marked.
  EXPECT_EQ(count(svg, "stage deflection d [mm]"), 8);
  EXPECT_EQ(count(svg, "[v] not fitted"), 1);
  // The data errors are not written as percentages.
  EXPECT_EQ(svg.find("1.79 %"), std::string::npos);
  // The lines: per run the nominal force (push, return) and each marker's nominal path error, dashed.
  EXPECT_GE(count(svg, "<polyline fill=\"none\" stroke=\"#e65100\""), 4 * (2 + 2));
  // Without tracked positions the path panel says so.
  auto untracked = mechanismData();
  for (auto& m : untracked.mechanism_runs) m.paths.clear();
  EXPECT_EQ(count(analysis::calibrationReportSvg(untracked), "no tracked positions"), 4);
}

TEST(CalibrationReport, FilesAreWrittenAndBadPathsRefusedWithoutAFile) {
  const auto dir = outDir();
  for (const auto& [name, data] :
       {std::pair{"spring", springData()}, std::pair{"fold", foldData()}, std::pair{"frame", frameData()},
        std::pair{"mechanism", mechanismData()}}) {
    const auto png = dir / (std::string(name) + ".png"), svg = dir / (std::string(name) + ".svg");
    std::filesystem::remove(png);
    analysis::writeCalibrationReport(data, png.string());
    analysis::writeCalibrationReport(data, svg.string());
    const cv::Mat image = cv::imread(png.string());
    ASSERT_FALSE(image.empty()) << png;
    EXPECT_EQ(image.cols, 1650);  // 1100 px at 1.5
    EXPECT_NE(slurp(svg).find("<svg"), std::string::npos);
  }
  EXPECT_THROW(analysis::writeCalibrationReport(springData(), (dir / "report.txt").string()),
               std::invalid_argument);
  EXPECT_FALSE(std::filesystem::exists(dir / "report.txt"));
  const auto missing = dir / "no-such-folder" / "report.svg";
  EXPECT_THROW(analysis::writeCalibrationReport(springData(), missing.string()), std::runtime_error);
  EXPECT_FALSE(std::filesystem::exists(missing));
}
