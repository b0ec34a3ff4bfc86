// Report pictures and sweep tables: content, formats, and errors.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "analysis/report/spring_report.h"
#include "sim/spring/virtual_spring.h"

using namespace metabench;

namespace {

analysis::ReportData report() {
  auto model = sim::makeSpringModel("bit-cell", {});
  static const auto pred = analysis::predictSpring(*model, 0, 400);
  sim::VirtualSpring spring("bit-cell", {}, sim::springDeviationFromSeed(2));
  static const auto meas = analysis::virtualSpringTruth(spring, model->travelMm(), 400);
  auto r = analysis::springReport("S-0412 bistable spring, run 17", "bit-cell, PLA", &meas, &pred);
  r.note = "gauge noise 0.003 N";
  return r;
}

std::size_t count(const std::string& s, const std::string& what) {
  std::size_t n = 0;
  for (auto p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

}  // namespace

TEST(SpringReport, RowsCoverTheQuantities) {
  analysis::SpringQuantities m{2, 1, 3, 4, 0.5, 3, true}, p{2.2, 0.9, 3.3, 4.4, 0.4, 4.4, true};
  const auto rows = analysis::springQuantityRows(&m, &p);
  ASSERT_EQ(rows.size(), 9u);
  EXPECT_EQ(rows[0].name, "charge force");
  EXPECT_DOUBLE_EQ(rows[0].measured, 2);
  EXPECT_DOUBLE_EQ(rows[0].predicted, 2.2);
  EXPECT_DOUBLE_EQ(rows[6].measured, 0.75);  // output / charge
  EXPECT_DOUBLE_EQ(rows[7].measured, 6);     // output / trigger: fan-out
  EXPECT_EQ(rows[8].unit, "yes/no");
  const auto only_pred = analysis::springQuantityRows(nullptr, &p);
  EXPECT_TRUE(std::isnan(only_pred[2].measured));
}

TEST(SpringReport, SvgHasAxesLegendMarkersAndTable) {
  const std::string svg = analysis::forceDisplacementSvg(report());
  EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  EXPECT_NE(svg.find("S-0412 bistable spring, run 17"), std::string::npos);
  EXPECT_NE(svg.find("displacement d [mm]"), std::string::npos);
  EXPECT_NE(svg.find("force F [N]"), std::string::npos);
  for (const char* label : {"measured push", "measured return", "predicted push", "predicted return"}) {
    EXPECT_EQ(count(svg, std::string(">") + label + "<"), 1u) << label;
  }
  EXPECT_EQ(count(svg, "stroke-dasharray"), 2u + 2u);  // two predicted curves + their legend samples
  EXPECT_NE(svg.find(">charge peak<"), std::string::npos);
  EXPECT_NE(svg.find(">valley (pred.)<"), std::string::npos);
  EXPECT_NE(svg.find(">stroke [mm]<"), std::string::npos);
  // Relative errors are printed for the quantities (measured is stiffer: the prediction is low).
  EXPECT_GE(count(svg, " %<"), 6u);
  EXPECT_NE(svg.find("gauge noise 0.003 N"), std::string::npos);
}

TEST(SpringReport, PngDecodesToTheScaledSize) {
  const auto png = analysis::forceDisplacementPng(report(), 1.0);
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png[1], 'P');
  const cv::Mat img = cv::imdecode(png, cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 1100);
  EXPECT_EQ(img.rows, 660);
  // Something is drawn: not a blank page.
  cv::Mat grey;
  cv::extractChannel(img, grey, 0);
  EXPECT_LT(cv::mean(grey)[0], 250);
}

TEST(SpringReport, FileFormatFollowsTheExtension) {
  const auto dir = std::filesystem::temp_directory_path() / "metabench_report_test";
  std::filesystem::create_directories(dir);
  const auto svg = (dir / "r.SVG").string(), png = (dir / "r.png").string();
  analysis::writeForceDisplacementReport(report(), svg);
  analysis::writeForceDisplacementReport(report(), png);
  std::ifstream a(svg), b(png, std::ios::binary);
  std::string head(5, '\0');
  a.read(head.data(), 5);
  EXPECT_EQ(head, "<?xml");
  char sig[4] = {};
  b.read(sig, 4);
  EXPECT_EQ(std::string(sig + 1, 3), "PNG");
  EXPECT_THROW(analysis::writeForceDisplacementReport(report(), (dir / "r.pdf").string()),
               std::invalid_argument);
  EXPECT_THROW(analysis::writeForceDisplacementReport(report(), "/nonexistent-dir/x/r.svg"),
               std::runtime_error);
  std::filesystem::remove_all(dir);
}

TEST(SweepReport, TablesAndGridCoverAllSprings) {
  std::vector<analysis::SweepResult> results;
  int non_bistable = 0;
  for (const auto& p : sim::thesisSpringSweep()) {
    auto model = sim::makeSpringModel("bit-cell", p);
    analysis::SweepResult r;
    r.params = model->params();
    r.predicted = analysis::predictSpring(*model, 0, 300).quantities;
    non_bistable += !r.predicted->bistable;
    results.push_back(r);
  }
  const std::string md = analysis::sweepTableMarkdown(results);
  EXPECT_EQ(count(md, "\n| "), 75u);  // data rows (the header starts the text)
  EXPECT_NE(md.find("charge force pred. [N]"), std::string::npos);
  EXPECT_EQ(md.find("meas."), std::string::npos);
  const std::string csv = analysis::sweepTableCsv(results);
  EXPECT_EQ(count(csv, "\n"), 76u);
  EXPECT_EQ(
      csv.rfind("arm_angle_deg,bridge_length_ratio,bridge_thickness_factor,bridge_buckle_ratio,source,", 0),
      0u);
  EXPECT_EQ(count(csv, ",predicted,0,"), static_cast<std::size_t>(non_bistable));
  const std::string svg = analysis::sweepGridSvg(results, false, "sweep");
  for (const char* q :
       {"charge force", "trigger force", "stroke", "charge energy", "trigger energy", "output energy"}) {
    EXPECT_NE(svg.find(std::string(">") + q + "<"), std::string::npos) << q;
  }
  for (const char* a : {"arm angle 20 deg", "arm angle 30 deg", "arm angle 40 deg"}) {
    EXPECT_NE(svg.find(a), std::string::npos);
  }
  // Measured values get their own columns and CSV rows.
  results[3].measured = analysis::SpringQuantities{1.5, 0.5, 2.0, 1.0, 0.1, 0.7, true};
  const std::string md2 = analysis::sweepTableMarkdown(results);
  EXPECT_NE(md2.find("charge force meas. [N]"), std::string::npos);
  EXPECT_NE(md2.find("| 1.50 |"), std::string::npos);
  EXPECT_EQ(count(analysis::sweepTableCsv(results), ",measured,"), 1u);
  const std::string msvg = analysis::sweepGridSvg(results, true, "measured sweep");
  EXPECT_NE(msvg.find(">1.5<"), std::string::npos);  // the one measured charge force, in its cell
  // Six hatch strokes per non-bistable cell and quantity.
  EXPECT_EQ(count(svg, "stroke=\"#ced4da\""), static_cast<std::size_t>(6 * 6 * non_bistable));
}
