// Fold-row report picture: a prediction alone, a measured test over its prediction (curves, fold labels, the
// comparison table), labels of close folds, and the files.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "analysis/report/fold_report.h"
#include "analysis/report/plot.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using analysis::CurvePoint;
using analysis::FoldMark;

namespace {

// A fold row's force over compression, piecewise linear: up to each fold's force at its position, a sudden
// drop to `after` of it as the cell folds, then on up to the next fold; 3 mm past the last one.
std::vector<CurvePoint> sawtooth(const std::vector<FoldMark>& folds, double after) {
  std::vector<CurvePoint> out;
  double d0 = 0, f0 = 0;
  for (const auto& m : folds) {
    for (int i = 0; i <= 40; ++i) {
      const double t = i / 40.0;
      out.push_back({d0 + t * (m.position_mm - d0), f0 + t * (m.force_n - f0)});
    }
    d0 = m.position_mm + 0.05;
    f0 = after * m.force_n;
  }
  const double slope = folds.empty() ? 1 : folds.back().force_n / folds.back().position_mm;
  for (int i = 0; i <= 20; ++i) out.push_back({d0 + 0.15 * i, f0 + 0.15 * i * slope});
  return out;
}

// The thesis row (seed 6.4.3) predicted, and a test of it in which the last two cells folded the other way
// round.
analysis::FoldReportData measuredRow() {
  analysis::FoldReportData r;
  r.title = "F-0031 fold row, run 42";
  r.subtitle = "hinges 0.6, 0.8, 0.4, 1.0 mm";
  r.folds = {{2, 3.0, 1.35}, {0, 3.65, 9.6}, {1, 6.4, 17.9}, {3, 8.15, 26.2}};
  r.measured_folds = {{2, 3.05, 1.42}, {0, 3.7, 9.3}, {3, 6.2, 18.4}, {1, 8.0, 26.0}};
  r.curve = sawtooth(r.folds, 0.55);
  r.measured = sawtooth(r.measured_folds, 0.5);
  r.note = "compression from first contact";
  return r;
}

std::size_t count(const std::string& s, const std::string& what) {
  std::size_t n = 0;
  for (auto p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

bool hasText(const std::string& svg, const std::string& text) {
  return svg.find(">" + text + "<") != std::string::npos;
}

struct Polyline {
  std::size_t points;
  bool dashed;
};

// The polylines of an SVG document with their number of points.
std::vector<Polyline> polylines(const std::string& svg) {
  static const std::regex line(R"re(<polyline ([^>]*)points="([^"]*)"/>)re");
  std::vector<Polyline> out;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), line); it != std::sregex_iterator(); ++it) {
    const std::string attrs = (*it)[1], points = (*it)[2];
    out.push_back({count(points, ","), attrs.find("stroke-dasharray") != std::string::npos});
  }
  return out;
}

// The curves among them: every other polyline (grid, ticks, frame, legend samples, leaders) has a few points.
std::vector<Polyline> curves(const std::string& svg) {
  std::vector<Polyline> out;
  for (const auto& p : polylines(svg))
    if (p.points > 20) out.push_back(p);
  return out;
}

struct Text {
  double x, y, size;
  std::string anchor, fill, content;
  bool bold;
};

std::vector<Text> texts(const std::string& svg) {
  static const std::regex text(
      R"re(<text x="([-0-9.]+)" y="([-0-9.]+)" font-size="([0-9.]+)" fill="(#[0-9a-f]+)" )re"
      R"re(text-anchor="(\w+)"([^>]*)>([^<]*)</text>)re");
  std::vector<Text> out;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), text); it != std::sregex_iterator(); ++it) {
    const auto& m = *it;
    out.push_back({std::stod(m[1]), std::stod(m[2]), std::stod(m[3]), m[5], m[4], m[7],
                   std::string(m[6]).find("bold") != std::string::npos});
  }
  return out;
}

// The rectangles of the document by fill colour.
std::size_t rectsFilled(const std::string& svg, const std::string& fill) {
  return count(svg, "fill=\"" + fill + "\"/>") + count(svg, "fill=\"" + fill + "\" stroke");
}

std::string readFile(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

const std::string kPngSignature("\x89PNG\r\n\x1a\n", 8);

}  // namespace

TEST(FoldReport, ErrorIsThePredictionsDeviationFromTheMeasurement) {
  // (predicted - measured) / |measured|, as every report's error column.
  EXPECT_EQ(analysis::plot::relativeErrorPct(3.0, 3.1), "+3.3");
  EXPECT_EQ(analysis::plot::relativeErrorPct(3.1, 3.0), "-3.2");
  EXPECT_EQ(analysis::plot::relativeErrorPct(-2.0, -1.0), "+50.0");
  EXPECT_EQ(analysis::plot::relativeErrorPct(0.0, 1.0), "-");
  EXPECT_EQ(analysis::plot::relativeErrorPct(NAN, 1.0), "-");
  EXPECT_EQ(analysis::plot::relativeErrorPct(1.0, NAN), "-");
}

TEST(FoldReport, PredictionAloneKeepsItsTableAndCellLabels) {
  auto r = measuredRow();
  r.measured.clear();
  r.measured_folds.clear();
  r.hinge_thickness_mm = {0.6, 0.8, 0.4, 1.0};
  const std::string svg = analysis::foldReportSvg(r);
  EXPECT_TRUE(hasText(svg, "folds in order"));
  EXPECT_FALSE(hasText(svg, "folds, measured vs predicted"));
  EXPECT_FALSE(hasText(svg, "measured"));
  for (int cell = 0; cell < 4; ++cell) EXPECT_EQ(count(svg, ">cell " + std::to_string(cell) + "<"), 1u);
  EXPECT_TRUE(hasText(svg, "0.400"));  // the hinge of cell 2, the first to fold
  const auto lines = curves(svg);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_FALSE(lines[0].dashed);
}

TEST(FoldReport, MeasuredCurveOverDashedPrediction) {
  const auto r = measuredRow();
  const std::string svg = analysis::foldReportSvg(r);
  EXPECT_TRUE(hasText(svg, "folds, measured vs predicted"));
  EXPECT_FALSE(hasText(svg, "folds in order"));
  const auto lines = curves(svg);
  ASSERT_EQ(lines.size(), 2u);
  // The prediction first (underneath) and dashed, every point of each curve drawn.
  EXPECT_TRUE(lines[0].dashed);
  EXPECT_EQ(lines[0].points, r.curve.size());
  EXPECT_FALSE(lines[1].dashed);
  EXPECT_EQ(lines[1].points, r.measured.size());
  // Legend with the curve names as given.
  auto renamed = r;
  renamed.measured_label = "run 42";
  renamed.predicted_label = "calibration 7";
  const std::string legend = analysis::foldReportSvg(renamed);
  for (const char* label : {"run 42", "calibration 7", "run 42 fold", "calibration 7 fold"})
    EXPECT_TRUE(hasText(legend, label)) << label;
}

TEST(FoldReport, OneLabelPerMeasuredFoldWithItsCell) {
  const auto r = measuredRow();
  const std::string svg = analysis::foldReportSvg(r);
  for (std::size_t k = 0; k < r.measured_folds.size(); ++k) {
    const std::string label = std::to_string(k + 1) + ": cell " + std::to_string(r.measured_folds[k].cell);
    EXPECT_EQ(count(svg, ">" + label + "<"), 1u) << label;
  }
  // No label for a fold that was not measured.
  EXPECT_EQ(count(svg, ": cell "), r.measured_folds.size());
  // A filled dot per measured fold, a ring per predicted one (and one of each in the legend).
  EXPECT_EQ(count(svg, "<circle "), r.measured_folds.size() + r.folds.size() + 2);
}

TEST(FoldReport, TableShowsBothSidesAndTheForceError) {
  auto r = measuredRow();
  r.measured_folds[0].force_n = 3.0;
  r.folds[0].force_n = 3.1;
  const std::string svg = analysis::foldReportSvg(r);
  char expected[16];
  std::snprintf(expected, sizeof expected, "%+.1f", 100 * (3.1 - 3.0) / 3.0);
  EXPECT_STREQ(expected, "+3.3");
  EXPECT_TRUE(hasText(svg, expected));
  // Every row's error from its own numbers.
  for (std::size_t k = 1; k < r.folds.size(); ++k) {
    const double m = r.measured_folds[k].force_n, p = r.folds[k].force_n;
    std::snprintf(expected, sizeof expected, "%+.1f", 100 * (p - m) / std::abs(m));
    EXPECT_TRUE(hasText(svg, expected)) << "fold " << k + 1 << ": " << expected;
  }
  // Forces and compressions of both sides.
  for (const char* v : {"3.00", "3.10", "3.70", "3.65", "6.20", "6.40", "8.00", "8.15"})
    EXPECT_TRUE(hasText(svg, v)) << v;
  for (const char* v : {"1.42", "1.35", "9.30", "9.60", "18.4", "17.9", "26.0", "26.2"})
    EXPECT_TRUE(hasText(svg, v)) << v;
  EXPECT_FALSE(hasText(svg, "-"));  // nothing missing
}

TEST(FoldReport, CellsThatDifferAreHighlighted) {
  auto matching = measuredRow();
  matching.measured_folds[2].cell = 1;
  matching.measured_folds[3].cell = 3;
  const auto swapped = measuredRow();  // folds 3 and 4 in the other cells
  const std::string same = analysis::foldReportSvg(matching), differ = analysis::foldReportSvg(swapped);
  // The cell numbers of the table are plain when they agree, bold (and in another colour) where not.
  auto boldCells = [](const std::string& svg) {
    std::vector<Text> out;
    for (const auto& t : texts(svg))
      if (t.bold && std::regex_match(t.content, std::regex("[0-9]"))) out.push_back(t);
    return out;
  };
  EXPECT_TRUE(boldCells(same).empty());
  const auto marked = boldCells(differ);
  ASSERT_EQ(marked.size(), 4u);  // measured and predicted cell of folds 3 and 4
  EXPECT_EQ(marked[0].content, "3");
  EXPECT_EQ(marked[1].content, "1");
  EXPECT_EQ(marked[2].content, "1");
  EXPECT_EQ(marked[3].content, "3");
  for (const auto& t : marked) EXPECT_EQ(t.fill, marked[0].fill);
  // Behind each marked cell (the two of each of the two rows) a rectangle in a fill that the matching report
  // does not have.
  const std::string before_cell =
      differ.substr(0, differ.find("font-weight=\"bold\">" + marked[0].content + "</text>"));
  static const std::regex rect(R"re(<rect [^>]*fill="(#[0-9a-f]+)")re");
  std::string highlight;  // of the last rectangle before the first marked cell
  for (auto it = std::sregex_iterator(before_cell.begin(), before_cell.end(), rect);
       it != std::sregex_iterator(); ++it)
    highlight = (*it)[1];
  ASSERT_FALSE(highlight.empty());
  EXPECT_EQ(rectsFilled(differ, highlight), 4u);
  EXPECT_EQ(rectsFilled(same, highlight), 0u);
  EXPECT_TRUE(hasText(differ, "cell as predicted: 2 of 4 folds"));
  EXPECT_TRUE(hasText(same, "cell as predicted: 4 of 4 folds"));
}

TEST(FoldReport, AFoldWithoutPartnerShowsDashes) {
  auto extra = measuredRow();
  extra.measured_folds.push_back({4, 9.1, 29.0});
  extra.measured = sawtooth(extra.measured_folds, 0.5);
  const std::string svg = analysis::foldReportSvg(extra);
  EXPECT_TRUE(hasText(svg, "9.10"));
  EXPECT_TRUE(hasText(svg, "29.0"));
  EXPECT_TRUE(hasText(svg, "5: cell 4"));
  // Predicted cell, force, error and compression of fold 5.
  EXPECT_EQ(count(svg, ">-<"), 4u);
  EXPECT_NE(svg.find("; 5 measured, 4 predicted<"), std::string::npos);

  auto missing = measuredRow();
  missing.measured_folds.pop_back();
  const std::string fewer = analysis::foldReportSvg(missing);
  EXPECT_EQ(count(fewer, ">-<"), 4u);  // measured cell, force, error and compression of fold 4
  EXPECT_TRUE(hasText(fewer, "8.15"));
  EXPECT_EQ(count(fewer, ": cell "), 3u);
}

TEST(FoldReport, LabelsOfCloseFoldsDoNotOverlap) {
  auto r = measuredRow();
  // Three folds within 0.3 mm and 0.15 N, and two near the end.
  r.measured_folds = {{2, 3.05, 1.42}, {0, 3.1, 1.6}, {3, 3.2, 1.7}, {1, 8.0, 26.0}, {4, 8.1, 26.3}};
  r.measured = sawtooth(r.measured_folds, 0.9);
  const std::string svg = analysis::foldReportSvg(r);
  struct Box {
    double x0, y0, x1, y1;
  };
  std::vector<Box> boxes;
  for (const auto& t : texts(svg)) {
    if (t.content.find(": cell ") == std::string::npos) continue;
    // As the SVG canvas measures bold text: 0.64 em a character, cap height above the baseline.
    const double w = static_cast<double>(t.content.size()) * t.size * 0.64;
    const double x0 = t.anchor == "start" ? t.x : t.anchor == "middle" ? t.x - w / 2 : t.x - w;
    boxes.push_back({x0, t.y - 0.8 * t.size, x0 + w, t.y + 0.25 * t.size});
  }
  ASSERT_EQ(boxes.size(), r.measured_folds.size());
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    for (std::size_t j = i + 1; j < boxes.size(); ++j) {
      const Box &a = boxes[i], &b = boxes[j];
      const bool overlap = a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1;
      EXPECT_FALSE(overlap) << "labels " << i + 1 << " and " << j + 1;
    }
  }
}

class FoldReportFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = metabench::testing::TestDir(metabench::testing::testDirName("fold-report"));
  }
  metabench::testing::TestDir dir_;  // removed when the test passes
};

TEST_F(FoldReportFiles, PngAndSvgByExtension) {
  for (const auto& r : {measuredRow(), [] {
                          auto p = measuredRow();
                          p.measured.clear();
                          p.measured_folds.clear();
                          return p;
                        }()}) {
    const auto png = dir_ / "fold.PNG", svg = dir_ / "fold.svg";
    analysis::writeFoldReport(r, png.string());
    analysis::writeFoldReport(r, svg.string());
    const std::string bytes = readFile(png);
    ASSERT_GT(bytes.size(), 8u);
    EXPECT_EQ(bytes.substr(0, 8), kPngSignature);
    const cv::Mat img =
        cv::imdecode(std::vector<unsigned char>(bytes.begin(), bytes.end()), cv::IMREAD_COLOR);
    ASSERT_FALSE(img.empty());
    EXPECT_EQ(img.cols, 1650);  // 1100 × 1.5
    EXPECT_EQ(img.rows, 960);   // 640 × 1.5
    EXPECT_EQ(readFile(svg), analysis::foldReportSvg(r));
  }
  const auto bytes = analysis::foldReportPng(measuredRow(), 1.0);
  ASSERT_GT(bytes.size(), 8u);
  EXPECT_EQ(std::string(bytes.begin(), bytes.begin() + 8), kPngSignature);
  EXPECT_EQ(cv::imdecode(bytes, cv::IMREAD_COLOR).cols, 1100);
  EXPECT_THROW(analysis::writeFoldReport(measuredRow(), (dir_ / "fold.jpg").string()), std::invalid_argument);
  EXPECT_THROW(analysis::writeFoldReport(measuredRow(), (dir_ / "missing" / "fold.png").string()),
               std::runtime_error);
}
