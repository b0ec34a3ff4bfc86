// Motion report picture: the rest outline, predicted (dashed) and tracked (solid) paths per marker on one
// equal scale, marker labels without overlaps, a marker never seen named as such, the force panel, the table
// values, a run without tracks, and the files.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <regex>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "analysis/report/motion_report.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using analysis::MotionPathPoint;

namespace {

constexpr double kPi = 3.14159265358979323846;

// A four-bar as the bench sees it: 4 × 3 cells of 20 mm (rigid, shear, rigid rows), the top member's
// vertices swinging on arcs of radius 40 mm as the handle travels 10 mm; the marker on vertex 2_2 is given a
// full circle of radius 8 mm (no mechanism does that; it shows the axes' scales), the one on 4_1 never seen.
// Tracked paths are the predicted ones shifted by (0.5, -0.3) mm.
analysis::MotionReportData fourBar() {
  analysis::MotionReportData r;
  r.title = "FOUR-BAR   mechanism motion   run 7";
  r.subtitle = "four-bar, cells 20 mm; completed";
  r.note = "600 push/return samples";
  for (int j = 0; j < 3; ++j) {
    for (int i = 0; i < 4; ++i) {
      analysis::MotionCellOutline c;
      c.cell = std::to_string(i) + "_" + std::to_string(j);
      c.type = j == 1 ? 'S' : 'R';
      const double x0 = 20.0 * i, y0 = 20.0 * j - 60;
      c.corners = {{NAN, x0, y0}, {NAN, x0 + 20, y0}, {NAN, x0 + 20, y0 + 20}, {NAN, x0, y0 + 20}};
      r.outline.push_back(c);
    }
  }
  auto arc = [](double x0, double y0) {
    std::vector<MotionPathPoint> out;
    for (int k = 0; k <= 50; ++k) {
      const double s = 10.0 * k / 50, t = s / 40;
      out.push_back({s, x0 + 40 * std::sin(t), y0 - 40 * (1 - std::cos(t))});
    }
    return out;
  };
  auto shifted = [](std::vector<MotionPathPoint> path) {
    for (auto& q : path) {
      q.x_mm += 0.5;
      q.y_mm -= 0.3;
    }
    return path;
  };
  analysis::MotionMarkerPaths a{"0_3", 10, arc(0, 0), {}, 290, 0.0456, 0.04};
  a.tracked = shifted(a.predicted);
  analysis::MotionMarkerPaths b{"4_3", 11, arc(80, 0), {}, 288, 0.0512, 0.05};
  b.tracked = shifted(b.predicted);
  analysis::MotionMarkerPaths circle{"2_2", 12, {}, {}, 290, 0.03, NAN};
  for (int k = 0; k <= 72; ++k) {
    const double t = 2 * kPi * k / 72;
    circle.predicted.push_back({10.0 * k / 72, 40 + 8 * std::cos(t), -30 + 8 * std::sin(t)});
  }
  circle.tracked = shifted(circle.predicted);
  analysis::MotionMarkerPaths lost{"4_1", 13, {}, {}, 0, NAN, 0.02};
  lost.predicted = {{0, 80, -40}, {10, 80, -40}};
  r.markers = {a, b, circle, lost};
  for (int k = 0; k <= 49; ++k) {
    const double s = 10.0 * k / 49;
    r.predicted_force.push_back({s, 0.25 * s});
  }
  for (int k = 0; k <= 59; ++k) {
    const double s = 10.0 * k / 59;
    r.push.push_back({s, 0.24 * s + 0.02});
    r.back.push_back({10 - s, 0.22 * (10 - s) - 0.02});
  }
  r.quantities = {{"path rms", "mm", 0.123, NAN, 0.11},
                  {"path max", "mm", 0.345, NAN, 0.3},
                  {"path scale", "", 1.0101, 1.0, 1.01, 4},
                  {"handle force max", "N", 2.35, 2.5, 2.4},
                  {"markers tracked (of 4)", "", 3, NAN, NAN, 0}};
  r.alignment = {true, 1.0101, 0.5, 20.0, -1.0, 868};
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
  std::vector<std::pair<double, double>> points;
  bool dashed;
  double minX() const {
    double m = INFINITY;
    for (const auto& p : points) m = std::min(m, p.first);
    return m;
  }
  double maxX() const {
    double m = -INFINITY;
    for (const auto& p : points) m = std::max(m, p.first);
    return m;
  }
  double minY() const {
    double m = INFINITY;
    for (const auto& p : points) m = std::min(m, p.second);
    return m;
  }
  double maxY() const {
    double m = -INFINITY;
    for (const auto& p : points) m = std::max(m, p.second);
    return m;
  }
};

// Where a curve is drawn: the paths panel (top left), the error strip under it, the force panel (right).
enum class Panel { kPaths, kError, kForce };

// The long polylines (the curves; grid lines, ticks, legend samples and leaders have a few points) of one
// panel.
std::vector<Polyline> curves(const std::string& svg, Panel panel) {
  static const std::regex line(R"re(<polyline ([^>]*)points="([^"]*)"/>)re");
  static const std::regex point(R"re(([-0-9.]+),([-0-9.]+))re");
  std::vector<Polyline> out;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), line); it != std::sregex_iterator(); ++it) {
    const std::string attrs = (*it)[1], points = (*it)[2];
    Polyline p{{}, attrs.find("stroke-dasharray") != std::string::npos};
    for (auto q = std::sregex_iterator(points.begin(), points.end(), point); q != std::sregex_iterator(); ++q)
      p.points.push_back({std::stod((*q)[1]), std::stod((*q)[2])});
    if (p.points.size() <= 20) continue;
    const Panel in = p.minX() > 790 ? Panel::kForce : p.minY() > 610 ? Panel::kError : Panel::kPaths;
    if (in == panel) out.push_back(std::move(p));
  }
  return out;
}

struct Text {
  double x, y, size;
  std::string anchor, content;
  bool bold;
};

std::vector<Text> texts(const std::string& svg) {
  static const std::regex text(
      R"re(<text x="([-0-9.]+)" y="([-0-9.]+)" font-size="([0-9.]+)" fill="(#[0-9a-f]+)" )re"
      R"re(text-anchor="(\w+)"([^>]*)>([^<]*)</text>)re");
  std::vector<Text> out;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), text); it != std::sregex_iterator(); ++it) {
    const auto& m = *it;
    out.push_back({std::stod(m[1]), std::stod(m[2]), std::stod(m[3]), m[5], m[7],
                   std::string(m[6]).find("bold") != std::string::npos});
  }
  return out;
}

std::string readFile(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

const std::string kPngSignature("\x89PNG\r\n\x1a\n", 8);

}  // namespace

TEST(MotionReport, OutlineCellsFilledByType) {
  const std::string svg = analysis::motionReportSvg(fourBar());
  EXPECT_EQ(count(svg, "<polygon "), 12u);
  // Rigid and shear cells in two fills: 8 of one, 4 of the other.
  static const std::regex fill(R"re(<polygon fill="(#[0-9a-f]+)")re");
  std::map<std::string, int> fills;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), fill); it != std::sregex_iterator(); ++it)
    ++fills[(*it)[1]];
  ASSERT_EQ(fills.size(), 2u);
  std::vector<int> n;
  for (const auto& [colour, k] : fills) n.push_back(k);
  std::sort(n.begin(), n.end());
  EXPECT_EQ(n, (std::vector<int>{4, 8}));
  EXPECT_TRUE(hasText(svg, "rigid cell"));
  EXPECT_TRUE(hasText(svg, "shear cell"));
}

TEST(MotionReport, PredictedDashedTrackedSolidOnOneScale) {
  const auto r = fourBar();
  const std::string svg = analysis::motionReportSvg(r);
  const auto paths = curves(svg, Panel::kPaths);
  // Tracked (solid) paths of the three seen markers first, then the predicted (dashed) ones over them; the
  // marker never seen has a predicted path of two points only, drawn but not counted here.
  ASSERT_EQ(paths.size(), 6u);
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_FALSE(paths[k].dashed) << k;
    EXPECT_EQ(paths[k].points.size(), r.markers[k].tracked.size()) << k;
    EXPECT_TRUE(paths[3 + k].dashed) << k;
    EXPECT_EQ(paths[3 + k].points.size(), r.markers[k].predicted.size()) << k;
  }
  // The circle of radius 8 mm is as wide as it is high: equal scale on both axes.
  const auto& circle = paths[5];
  const double w = circle.maxX() - circle.minX(), h = circle.maxY() - circle.minY();
  EXPECT_GT(w, 60);  // a real size on the page
  EXPECT_NEAR(w, h, 0.05);
  // The tracked circle is the predicted one 0.5 mm right and 0.3 mm down (y grows upwards).
  const double px_per_mm = w / 16;
  EXPECT_NEAR(paths[2].points[0].first - circle.points[0].first, 0.5 * px_per_mm, 0.05);
  EXPECT_NEAR(paths[2].points[0].second - circle.points[0].second, 0.3 * px_per_mm, 0.05);
  EXPECT_TRUE(hasText(svg, "x along the stage axis [mm]"));
  EXPECT_TRUE(hasText(svg, "y across it [mm]"));
  EXPECT_TRUE(hasText(svg, "predicted path"));
  EXPECT_TRUE(hasText(svg, "tracked path (aligned)"));
}

TEST(MotionReport, EveryMarkerLabelledWithoutOverlaps) {
  auto r = fourBar();
  // Two more markers right beside the first one's rest position.
  for (int k = 0; k < 2; ++k) {
    analysis::MotionMarkerPaths m{"0_" + std::to_string(2 - k), 14 + k, {}, {}, 100, 0.05, NAN};
    m.predicted = {{0, 0.8 * (k + 1), -2.0 * (k + 1)}, {10, 1.5 + 0.8 * (k + 1), -2.0 * (k + 1)}};
    m.tracked = m.predicted;
    r.markers.push_back(m);
  }
  const std::string svg = analysis::motionReportSvg(r);
  for (const auto& m : r.markers) {
    const std::string label = "vertex " + m.vertex + " (id " + std::to_string(m.marker_id) + ")";
    // In the picture, and (as plain text) in the table.
    if (m.observations == 0) {
      EXPECT_EQ(count(svg, ">" + label + ": not tracked<"), 1u) << label;
      EXPECT_EQ(count(svg, ">" + label + "<"), 1u) << label;
    } else {
      EXPECT_EQ(count(svg, ">" + label + "<"), 2u) << label;
    }
  }
  struct Box {
    double x0, y0, x1, y1;
  };
  std::vector<Box> boxes;
  for (const auto& t : texts(svg)) {
    if (!t.bold || t.content.rfind("vertex ", 0) != 0) continue;
    // As the SVG canvas measures bold text: 0.64 em a character, cap height above the baseline.
    const double w = static_cast<double>(t.content.size()) * t.size * 0.64;
    const double x0 = t.anchor == "start" ? t.x : t.anchor == "middle" ? t.x - w / 2 : t.x - w;
    boxes.push_back({x0, t.y - 0.8 * t.size, x0 + w, t.y + 0.25 * t.size});
  }
  ASSERT_EQ(boxes.size(), r.markers.size());
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    EXPECT_LT(boxes[i].x1, 790) << "label " << i << " runs into the right column";
    for (std::size_t j = i + 1; j < boxes.size(); ++j) {
      const Box &a = boxes[i], &b = boxes[j];
      const bool overlap = a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1;
      EXPECT_FALSE(overlap) << "labels " << i << " and " << j;
    }
  }
}

TEST(MotionReport, ErrorStripShowsEachMarkersDistanceFromItsPath) {
  const auto r = fourBar();
  const std::string svg = analysis::motionReportSvg(r);
  const auto lines = curves(svg, Panel::kError);
  // One line per tracked marker, a point per tracked position.
  ASSERT_EQ(lines.size(), 3u);
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_FALSE(lines[k].dashed);
    EXPECT_EQ(lines[k].points.size(), r.markers[k].tracked.size()) << k;
    // Every tracked position is hypot(0.5, 0.3) mm from its predicted one: a flat line, the same for all.
    EXPECT_NEAR(lines[k].maxY(), lines[k].minY(), 0.02) << k;
    EXPECT_NEAR(lines[k].minY(), lines[0].minY(), 0.02) << k;
  }
  // Spanning the travel (0 .. 10 mm) across the strip.
  EXPECT_GT(lines[0].maxX() - lines[0].minX(), 400);
  EXPECT_TRUE(hasText(svg, "off path [mm]"));
  // A marker further off draws higher (y grows upwards).
  auto worse = r;
  for (auto& q : worse.markers[1].tracked) q.y_mm -= 0.5;
  const auto moved = curves(analysis::motionReportSvg(worse), Panel::kError);
  ASSERT_EQ(moved.size(), 3u);
  EXPECT_LT(moved[1].maxY(), moved[0].minY() - 10);
}

TEST(MotionReport, ForcePanelMeasuredOverPrediction) {
  const auto r = fourBar();
  const std::string svg = analysis::motionReportSvg(r);
  const auto lines = curves(svg, Panel::kForce);
  ASSERT_EQ(lines.size(), 3u);
  // Return, push, then the dashed prediction on top.
  EXPECT_FALSE(lines[0].dashed);
  EXPECT_EQ(lines[0].points.size(), r.back.size());
  EXPECT_FALSE(lines[1].dashed);
  EXPECT_EQ(lines[1].points.size(), r.push.size());
  EXPECT_TRUE(lines[2].dashed);
  EXPECT_EQ(lines[2].points.size(), r.predicted_force.size());
  for (const char* t : {"handle travel s [mm]", "handle force [N]", "measured push", "measured return"})
    EXPECT_TRUE(hasText(svg, t)) << t;
}

TEST(MotionReport, TableHasTheQuantitiesAndEveryMarker) {
  const std::string svg = analysis::motionReportSvg(fourBar());
  for (const char* t : {"path rms [mm]",
                        "0.123",
                        "0.110",
                        "path max [mm]",
                        "0.345",
                        "path scale",
                        "1.0101",
                        "1.0000",
                        "1.0100",
                        "handle force max [N]",
                        "2.35",
                        "2.50",
                        "2.40",
                        "markers tracked (of 4)",
                        "3",
                        "0.0456",
                        "0.0400",
                        "0.0512",
                        "0.0500",
                        "0.0300",
                        "0.0200"})
    EXPECT_TRUE(hasText(svg, t)) << t;
  for (const char* m :
       {"vertex 0_3 (id 10)", "vertex 4_3 (id 11)", "vertex 2_2 (id 12)", "vertex 4_1 (id 13)"})
    EXPECT_EQ(count(svg, std::string(">") + m + "<"), m == std::string("vertex 4_1 (id 13)") ? 1u : 2u)
        << m;  // in the table, and as the label in the picture (but for the marker not tracked)
  EXPECT_EQ(count(svg, ">not tracked<"), 1u);
  EXPECT_TRUE(hasText(svg, "alignment, prediction -&gt; tracked (868 observations):"));
  EXPECT_TRUE(hasText(svg, "scale 1.0101, rotation 0.50 deg, shift (20.00, -1.00) mm"));
  EXPECT_TRUE(hasText(svg, "FOUR-BAR   mechanism motion   run 7"));
  EXPECT_TRUE(hasText(svg, "600 push/return samples"));
}

TEST(MotionReport, ARunWithoutTracksSaysSo) {
  auto r = fourBar();
  for (auto& m : r.markers) {
    m.tracked.clear();
    m.observations = 0;
    m.rms_mm = NAN;
  }
  r.alignment = {};
  r.no_tracks = "no marker of the mechanism was tracked in this run";
  const std::string svg = analysis::motionReportSvg(r);
  EXPECT_TRUE(hasText(svg, r.no_tracks));
  EXPECT_NE(svg.find(">no alignment: "), std::string::npos);
  for (const auto& p : curves(svg, Panel::kPaths)) EXPECT_TRUE(p.dashed);  // predicted paths only
  EXPECT_EQ(count(svg, ": not tracked<"), r.markers.size());
  EXPECT_EQ(count(svg, ">not tracked<"), r.markers.size());
  // With tracks the message is absent.
  EXPECT_FALSE(hasText(analysis::motionReportSvg(fourBar()), r.no_tracks));
}

class MotionReportFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = metabench::testing::TestDir(metabench::testing::testDirName("motion-report"));
  }
  metabench::testing::TestDir dir_;  // removed when the test passes
};

TEST_F(MotionReportFiles, PngAndSvgByExtension) {
  const auto r = fourBar();
  const auto png = dir_ / "motion.PNG", svg = dir_ / "motion.svg";
  analysis::writeMotionReport(r, png.string());
  analysis::writeMotionReport(r, svg.string());
  const std::string bytes = readFile(png);
  ASSERT_GT(bytes.size(), 8u);
  EXPECT_EQ(bytes.substr(0, 8), kPngSignature);
  const cv::Mat img = cv::imdecode(std::vector<unsigned char>(bytes.begin(), bytes.end()), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.cols, 1860);  // 1240 × 1.5
  EXPECT_EQ(img.rows, 1230);  // 820 × 1.5
  EXPECT_EQ(readFile(svg), analysis::motionReportSvg(r));
  const auto one = analysis::motionReportPng(r, 1.0);
  const cv::Mat small = cv::imdecode(one, cv::IMREAD_COLOR);
  EXPECT_EQ(small.cols, 1240);
  EXPECT_EQ(small.rows, 820);
  EXPECT_THROW(analysis::writeMotionReport(r, (dir_ / "motion.jpg").string()), std::invalid_argument);
  EXPECT_THROW(analysis::writeMotionReport(r, (dir_ / "missing" / "motion.png").string()),
               std::runtime_error);
}
