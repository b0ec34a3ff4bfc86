// Report pictures and sweep tables: content, formats, and errors.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "analysis/report/spring_report.h"
#include "sim/spring/virtual_spring.h"
#include "tests/fixtures/test_dir.h"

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
  const metabench::testing::TestDir dir("spring-report");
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

namespace {

struct SvgText {
  double x0, y0, x1, y1;
  std::string label;
};

// Text boxes inside the plot frame (84..704 x 78..548), with the SVG back end's width (0.6 em per
// character), cap height above and descenders below the baseline.
std::vector<SvgText> plotTexts(const std::string& svg) {
  std::vector<SvgText> out;
  std::regex re(
      R"re(<text x="([-0-9.]+)" y="([-0-9.]+)" font-size="([0-9.]+)" fill="#[0-9a-f]+" text-anchor="(\w+)"[^>]*>([^<]*)</text>)re");
  for (std::sregex_iterator it(svg.begin(), svg.end(), re), end; it != end; ++it) {
    const double x = std::stod((*it)[1]), y = std::stod((*it)[2]), size = std::stod((*it)[3]);
    const std::string anchor = (*it)[4], label = (*it)[5];
    if (x < 84 || x > 704 || y < 78 || y > 548) continue;
    const double w = 0.6 * size * static_cast<double>(label.size());
    const double x0 = anchor == "start" ? x : anchor == "middle" ? x - w / 2 : x - w;
    out.push_back({x0, y - 0.8 * size, x0 + w, y + 0.25 * size, label});
  }
  return out;
}

// Horizontal two-point lines drawn inside the plot with width 1.2: the zero line and the stroke dimension
// lines.
std::vector<SvgText> plotRules(const std::string& svg) {
  std::vector<SvgText> out;
  std::regex re(
      R"re(<polyline fill="none" stroke="#[0-9a-f]+" stroke-width="1.20"[^>]*points="([-0-9.]+),([-0-9.]+) ([-0-9.]+),([-0-9.]+) "/>)re");
  for (std::sregex_iterator it(svg.begin(), svg.end(), re), end; it != end; ++it) {
    const double x0 = std::stod((*it)[1]), y0 = std::stod((*it)[2]), x1 = std::stod((*it)[3]),
                 y1 = std::stod((*it)[4]);
    if (y0 != y1) continue;
    out.push_back({std::min(x0, x1), y0 - 0.6, std::max(x0, x1), y0 + 0.6, "rule"});
  }
  return out;
}

bool overlap(const SvgText& a, const SvgText& b) {
  return a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1;
}

void expectNoOverlaps(const analysis::ReportData& r, const char* what) {
  const std::string svg = analysis::forceDisplacementSvg(r);
  const auto texts = plotTexts(svg);
  const auto rules = plotRules(svg);
  ASSERT_GE(texts.size(), 8u) << what;  // key-point labels, two stroke labels, the legend
  ASSERT_GE(rules.size(), 3u) << what;  // zero line, two stroke dimension lines
  for (std::size_t i = 0; i < texts.size(); ++i) {
    for (std::size_t j = i + 1; j < texts.size(); ++j)
      EXPECT_FALSE(overlap(texts[i], texts[j]))
          << what << ": '" << texts[i].label << "' / '" << texts[j].label << "'";
    for (const auto& rule : rules)
      EXPECT_FALSE(overlap(texts[i], rule))
          << what << ": '" << texts[i].label << "' on a line at y " << rule.y0;
  }
}

}  // namespace

TEST(SpringReport, PlotLabelsNeitherOverlapEachOtherNorTheLines) {
  expectNoOverlaps(report(), "measured beside prediction");
  // The hardest case: measurement and prediction on top of each other, every label pair at one point.
  auto model = sim::makeSpringModel("bit-cell", {});
  const auto pred = analysis::predictSpring(*model, 0, 400);
  expectNoOverlaps(analysis::springReport("same", "", &pred, &pred), "identical curves");
}

TEST(SpringReport, ASeriesLeavingAFocusedAxisIsClippedAndMarkedWithItsPeak) {
  // The prediction over the model's whole travel climbs far into the wall behind the second stable state:
  // the force axis keeps the spring's features, the curve is clipped at the frame and its peak printed.
  auto model = sim::makeSpringModel("bit-cell", {});
  const auto pred = analysis::predictSpring(*model, 0, 400);
  double peak = 0;
  for (const auto& p : pred.forward) peak = std::max(peak, p.f_n);
  ASSERT_GT(peak, 3 * pred.quantities.charge_force_n);
  const std::string svg = analysis::forceDisplacementSvg(analysis::springReport("wall", "", nullptr, &pred));
  char label[64];
  std::snprintf(label, sizeof label, peak >= 100 ? ">off scale: up to %.0f N<" : ">off scale: up to %.1f N<",
                peak);
  EXPECT_NE(svg.find(label), std::string::npos) << label;
  // Every drawn series carries the plot's clip path.
  std::size_t series = 0;
  for (auto pos = svg.find("stroke-dasharray"); pos != std::string::npos;
       pos = svg.find("stroke-dasharray", pos + 1)) {
    const auto line_end = svg.find('\n', pos);
    const auto line_start = svg.rfind('\n', pos);
    const std::string line = svg.substr(line_start, line_end - line_start);
    if (std::count(line.begin(), line.end(), ',') < 10) continue;  // legend samples
    ++series;
    EXPECT_NE(line.find("clip-path"), std::string::npos);
  }
  EXPECT_EQ(series, 2u);
  // A curve that fits is not marked: the same prediction ending just past the second stable state.
  const auto short_pred = analysis::predictSpring(*model, pred.points.stable_mm + 0.05, 400);
  EXPECT_EQ(analysis::forceDisplacementSvg(analysis::springReport("fits", "", nullptr, &short_pred))
                .find("off scale"),
            std::string::npos);
}

TEST(SpringReport, TheElasticPredictionOfOutputOverChargeIsLabelled) {
  const auto rows = analysis::springQuantityRows(nullptr, nullptr);
  EXPECT_EQ(rows[6].name, "output / charge");
  EXPECT_NE(rows[6].footnote.find("elastic"), std::string::npos);
  const std::string svg = analysis::forceDisplacementSvg(report());
  EXPECT_NE(svg.find(">output / charge *<"), std::string::npos);
  EXPECT_NE(svg.find("the prediction is elastic (no losses)"), std::string::npos);
}
