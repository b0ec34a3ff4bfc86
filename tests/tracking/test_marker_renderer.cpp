// The marker renderer's pixel convention and ground truth, checked pixel by pixel and against OpenCV itself.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "analysis/tracking/aruco_backend.h"
#include "analysis/tracking/edge_refine.h"
#include "sim/camera/marker_patterns.h"
#include "sim/camera/marker_renderer.h"

using namespace metabench;

namespace {

sim::RenderOptions clean() {
  sim::RenderOptions o;
  o.blur_sigma_px = 0;
  o.noise_sigma = 0;
  o.background = 100;
  return o;
}

sim::PlanarPattern square(double x0, double y0, double x1, double y1, int cells_value = 0) {
  sim::PlanarPattern p;
  p.id = 1;
  p.cells = cv::Mat(1, 1, CV_8UC1, cv::Scalar(cells_value));
  p.corners_px = {cv::Point2d(x0, y0), cv::Point2d(x1, y0), cv::Point2d(x1, y1), cv::Point2d(x0, y1)};
  p.ink = 20;
  p.paper = 220;
  p.quiet_zone_cells = 0.5;
  return p;
}

}  // namespace

// A square whose edges lie on pixel boundaries (x = 9.5 .. 19.5) covers exactly pixels 10..19.
TEST(MarkerRenderer, PixelCentreOfTopLeftPixelIsOrigin) {
  auto f = sim::renderPatterns({40, 40}, {square(9.5, 9.5, 19.5, 19.5)}, clean());
  for (int x = 0; x < 40; ++x) {
    int expected =
        (x >= 10 && x <= 19) ? 20 : ((x >= 5 && x <= 24) ? 220 : 100);  // quiet zone 5 px each side
    EXPECT_EQ(f.image.at<uchar>(15, x), expected) << "x = " << x;
  }
  EXPECT_EQ(f.image.at<uchar>(9, 15), 220);
  EXPECT_EQ(f.image.at<uchar>(10, 15), 20);
  ASSERT_EQ(f.truth.size(), 1u);
  EXPECT_DOUBLE_EQ(f.truth[0].centre_px.x, 14.5);
  EXPECT_DOUBLE_EQ(f.truth[0].centre_px.y, 14.5);
}

// An edge through a pixel centre splits that pixel half and half; a quarter-pixel offset gives 1/4 : 3/4.
TEST(MarkerRenderer, PartialPixelsAreAreaWeighted) {
  auto f = sim::renderPatterns({40, 40}, {square(10.0, 10.0, 20.25, 20.0)}, clean());
  EXPECT_EQ(f.image.at<uchar>(15, 10), 120);  // (20 + 220) / 2
  EXPECT_EQ(f.image.at<uchar>(15, 20),
            cvRound(0.75 * 20 + 0.25 * 220));  // ink covers [19.5, 20.25] of pixel 20
  EXPECT_EQ(f.image.at<uchar>(15, 11), 20);
  EXPECT_EQ(f.image.at<uchar>(15, 9), 220);
}

TEST(MarkerRenderer, TruthCentreIsTheDiagonalIntersectionUnderPerspective) {
  sim::PlanarPattern p = square(0, 0, 1, 1);
  p.corners_px = {cv::Point2d(20, 22), cv::Point2d(80, 18), cv::Point2d(90, 75), cv::Point2d(15, 60)};
  auto f = sim::renderPatterns({120, 100}, {p}, clean());
  cv::Point2d diag = sim::diagonalIntersection(p.corners_px);
  EXPECT_NEAR(f.truth[0].centre_px.x, diag.x, 1e-9);
  EXPECT_NEAR(f.truth[0].centre_px.y, diag.y, 1e-9);
  cv::Point2d mean = (p.corners_px[0] + p.corners_px[1] + p.corners_px[2] + p.corners_px[3]) * 0.25;
  EXPECT_GT(cv::norm(mean - diag), 0.5);  // the test would not tell the two apart otherwise
}

TEST(MarkerRenderer, LaterPatternsCoverEarlierOnesAndVisibilityIsReported) {
  sim::PlanarPattern a = square(10, 10, 50, 50);
  sim::PlanarPattern b = square(30, 0, 80, 60);
  b.id = 2;
  b.quiet_zone_cells = 0;
  a.quiet_zone_cells = 0;
  auto f = sim::renderPatterns({100, 70}, {a, b}, clean());
  ASSERT_EQ(f.truth.size(), 2u);
  EXPECT_NEAR(f.truth[0].visible_fraction, 0.5, 0.03);
  EXPECT_DOUBLE_EQ(f.truth[1].visible_fraction, 1.0);
  EXPECT_TRUE(f.truth[0].inside_image);
  auto g = sim::renderPatterns({40, 40}, {square(30, 30, 60, 60)}, clean());
  EXPECT_FALSE(g.truth[0].inside_image);
}

// A polygon is drawn over every pattern: an L-shaped (non-convex) one over the right part of a square.
// Pixels wholly inside take its grey, the notch keeps the pattern, an edge through pixel centres splits them
// half and half, and the pattern's visible fraction drops by the share of its pixel centres covered.
TEST(MarkerRenderer, PolygonsCoverPatternsAreaWeighted) {
  sim::PlanarPattern a = square(9.5, 9.5, 49.5, 49.5);  // ink on pixels 10..49, no quiet zone
  a.quiet_zone_cells = 0;
  sim::FilledPolygon l;
  l.grey = 60;
  // x from 30 (through the centres of column 30) to 60 below y = 25, to 45 above it: a notch at x > 45, y
  // < 25.
  l.vertices_px = {{30, 0}, {45, 0}, {45, 25}, {60, 25}, {60, 60}, {30, 60}};
  auto f = sim::renderPatterns({70, 70}, {a}, clean(), {l});
  EXPECT_EQ(f.image.at<uchar>(35, 20), 20);                        // left of the polygon: ink
  EXPECT_EQ(f.image.at<uchar>(35, 40), 60);                        // inside it
  EXPECT_EQ(f.image.at<uchar>(35, 30), cvRound(0.5 * (20 + 60)));  // its left edge through the centre
  EXPECT_EQ(f.image.at<uchar>(15, 40), 60);
  EXPECT_EQ(f.image.at<uchar>(15, 47), 20);   // in the notch: ink again
  EXPECT_EQ(f.image.at<uchar>(65, 40), 100);  // background below the polygon (y > 60)
  ASSERT_EQ(f.truth.size(), 1u);
  // Covered pixel centres of the 40 x 40 square: columns 30..49 of rows 25..49 and columns 30..44 of rows
  // 10..24; a row or column of centres lying on an edge may go either way.
  const double covered = 20.0 * 25 + 15.0 * 15;
  EXPECT_NEAR(f.truth[0].visible_fraction, 1 - covered / 1600, 40.0 / 1600);

  sim::FilledPolygon two;
  two.vertices_px = {{1, 1}, {5, 5}};
  EXPECT_THROW(sim::renderPatterns({20, 20}, {}, clean(), {two}), std::invalid_argument);
  two.vertices_px.push_back({std::nan(""), 3});
  EXPECT_THROW(sim::renderPatterns({20, 20}, {}, clean(), {two}), std::invalid_argument);
}

// The patterns come from OpenCV's dictionaries through sim/camera: the rendered pattern decodes as its id,
// names are accepted in either spelling, and bad names and ids are refused naming what is wrong.
TEST(MarkerPatterns, PatternsDecodeAsTheirIdAndBadNamesAreRefused) {
  namespace at = analysis::tracking;
  at::ArucoDetector det(at::MarkerDictionary::byName("4x4_50"), {});
  for (int id : {0, 17, 49}) {
    sim::PlanarPattern p = square(40, 40, 120, 120);
    p.id = id;
    p.cells = sim::markerPattern("DICT_4X4_50", id);
    p.quiet_zone_cells = 1;
    ASSERT_EQ(p.cells.rows, 6);
    ASSERT_EQ(p.cells.cols, 6);
    for (int i = 0; i < 6; ++i) {  // the black border
      EXPECT_EQ(p.cells.at<uchar>(0, i), 0);
      EXPECT_EQ(p.cells.at<uchar>(5, i), 0);
      EXPECT_EQ(p.cells.at<uchar>(i, 0), 0);
      EXPECT_EQ(p.cells.at<uchar>(i, 5), 0);
    }
    auto found = det.detect(sim::renderPatterns({160, 160}, {p}, clean()).image);
    ASSERT_EQ(found.size(), 1u) << id;
    EXPECT_EQ(found[0].id, id);
  }
  EXPECT_GT(cv::norm(sim::markerPattern("4x4_50", 1), sim::markerPattern("4x4_50", 2), cv::NORM_L1), 0);
  EXPECT_EQ(sim::markerPattern("apriltag_36h11", 5).rows, 8);
  EXPECT_EQ(sim::dictionarySize("4x4_50"), 50);
  EXPECT_EQ(sim::dictionarySize("5x5_1000"), 1000);
  EXPECT_EQ(sim::dictionaryMarkerBits("7x7_250"), 7);
  EXPECT_EQ(sim::canonicalDictionaryName("Dict_6X6_100"), "6x6_100");
  EXPECT_TRUE(sim::knownDictionary("aruco_original"));
  EXPECT_FALSE(sim::knownDictionary("4x4_51"));
  EXPECT_EQ(sim::knownDictionaries().size(), 21u);
  auto message = [](auto&& call) {
    try {
      call();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("(no exception)");
  };
  EXPECT_NE(message([] { sim::markerPattern("4x4_51", 0); }).find("'4x4_51'"), std::string::npos);
  EXPECT_NE(message([] { sim::dictionarySize("nope"); }).find("'nope'"), std::string::npos);
  const std::string bad_id = message([] { sim::markerPattern("4x4_50", 50); });
  EXPECT_NE(bad_id.find("50"), std::string::npos);
  EXPECT_NE(bad_id.find("4x4_50"), std::string::npos);
  EXPECT_THROW(sim::markerPattern("4x4_50", -1), std::invalid_argument);
}

TEST(MarkerRenderer, NoiseIsSeededAndBadInputThrows) {
  sim::RenderOptions o;
  o.noise_sigma = 3;
  auto a = sim::renderPatterns({64, 64}, {square(10, 10, 40, 40)}, o);
  auto b = sim::renderPatterns({64, 64}, {square(10, 10, 40, 40)}, o);
  o.seed = 2;
  auto c = sim::renderPatterns({64, 64}, {square(10, 10, 40, 40)}, o);
  EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_L1), 0);
  EXPECT_GT(cv::norm(a.image, c.image, cv::NORM_L1), 0);
  sim::PlanarPattern bad = square(10, 10, 40, 40);
  bad.corners_px[2] = bad.corners_px[0];
  EXPECT_THROW(sim::renderPatterns({64, 64}, {bad}, o), std::invalid_argument);
  sim::PlanarPattern empty = square(10, 10, 40, 40);
  empty.cells = cv::Mat();
  EXPECT_THROW(sim::renderPatterns({64, 64}, {empty}, o), std::invalid_argument);
  EXPECT_THROW(sim::renderPatterns({0, 64}, {}, o), std::invalid_argument);
}

// OpenCV's own sub-pixel corners agree with the rendered truth: no common shift of the corners and the centre
// within a few hundredths of a pixel. A renderer off by half a pixel would show up here as ~0.5 px (single
// corners of cornerSubPix carry up to ~0.2 px of their own bias, which cancels between opposite corners).
TEST(MarkerRenderer, OpenCvSubpixCornersAgreeWithTruth) {
  namespace at = analysis::tracking;
  auto dict = at::MarkerDictionary::byName("4x4_50");
  at::DetectorSettings s;
  s.refine = at::CornerRefine::kSubpix;
  at::ArucoDetector det(dict, s);
  double worst_centre = 0, worst_shift = 0;
  for (int k = 0; k < 4; ++k) {
    sim::PlanarPattern p;
    p.id = 7;
    p.cells = dict.pattern(7);
    double cx = 100.3 + 0.27 * k, cy = 90.6 - 0.19 * k, h = 40, a = 0.3 + 0.2 * k;
    const double ux[4] = {-1, 1, 1, -1}, uy[4] = {-1, -1, 1, 1};
    for (int i = 0; i < 4; ++i)
      p.corners_px[i] = {cx + h * (std::cos(a) * ux[i] - std::sin(a) * uy[i]),
                         cy + h * (std::sin(a) * ux[i] + std::cos(a) * uy[i])};
    sim::RenderOptions o;
    o.noise_sigma = 0;
    o.blur_sigma_px = 0.7;
    auto f = sim::renderPatterns({200, 180}, {p}, o);
    auto found = det.detect(f.image);
    ASSERT_EQ(found.size(), 1u);
    cv::Point2d shift(0, 0);
    std::array<cv::Point2d, 4> c;
    for (int i = 0; i < 4; ++i) {
      c[i] = cv::Point2d(found[0].corners[i]);
      shift += (c[i] - p.corners_px[i]) * 0.25;
    }
    worst_shift = std::max(worst_shift, cv::norm(shift));
    worst_centre = std::max(worst_centre, cv::norm(at::quadCentre(c) - f.truth[0].centre_px));
  }
  EXPECT_LT(worst_shift, 0.05);
  EXPECT_LT(worst_centre, 0.05);
}
