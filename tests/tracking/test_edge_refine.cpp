// Sub-pixel outline refinement: accuracy by marker size, and refusal when an edge is covered or out of view.
#include <gtest/gtest.h>

#include <random>

#include "analysis/tracking/edge_refine.h"
#include "tests/tracking/marker_fixtures.h"

using namespace metabench;
namespace at = analysis::tracking;

namespace {

struct SizeCase {
  double side_px;
  double noise;
  double max_rms_px;  // the accuracy the tracker claims in its README for this size
};

class RefineBySize : public ::testing::TestWithParam<SizeCase> {};

}  // namespace

// Random sub-pixel poses; the refinement starts 1.5 px off in a random direction (a poor prediction).
TEST_P(RefineBySize, CentreErrorWithinClaim) {
  const SizeCase sc = GetParam();
  auto dict = at::MarkerDictionary::byName("4x4_50");
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> frac(0, 1), ang(-0.6, 0.6);
  double ss = 0, worst = 0;
  const int trials = 24;
  for (int k = 0; k < trials; ++k) {
    cv::Point2d c(100 + frac(rng), 100 + frac(rng));
    sim::PlanarPattern p = trackingtest::arucoAt(dict, k % 50, c, sc.side_px, ang(rng));
    sim::RenderOptions o;
    o.noise_sigma = sc.noise;
    o.seed = 100 + k;
    auto f = sim::renderPatterns({200, 200}, {p}, o);
    double a = 2 * 3.14159 * frac(rng);
    auto start = trackingtest::shifted(p.corners_px, cv::Point2d(1.5 * std::cos(a), 1.5 * std::sin(a)));
    cv::Mat pat = dict.pattern(k % 50);
    at::RefinedMarker r = at::refineMarkerEdges(f.image, start, dict.gridCells(), {}, &pat);
    ASSERT_TRUE(r.ok) << "side " << sc.side_px << " trial " << k << ": " << r.reject_reason;
    double e = cv::norm(r.centre - f.truth[0].centre_px);
    ss += e * e;
    worst = std::max(worst, e);
    EXPECT_EQ(at::countCellMismatches(f.image, r.corners, pat, r.ink, r.paper), 0);
  }
  EXPECT_LT(std::sqrt(ss / trials), sc.max_rms_px) << "side " << sc.side_px;
  EXPECT_LT(worst, 3 * sc.max_rms_px) << "side " << sc.side_px;
}

INSTANTIATE_TEST_SUITE_P(Sizes, RefineBySize,
                         ::testing::Values(SizeCase{24, 2.5, 0.05}, SizeCase{32, 2.5, 0.04},
                                           SizeCase{56, 2.5, 0.03}, SizeCase{96, 2.5, 0.03},
                                           SizeCase{56, 6.0, 0.06}));

// A light patch (another marker's white margin) lying over part of the border is not an edge of this marker.
TEST(RefineMarkerEdges, LightOccluderOverTheBorderIsRejected) {
  auto dict = at::MarkerDictionary::byName("4x4_50");
  sim::PlanarPattern p = trackingtest::arucoAt(dict, 3, {100, 100}, 56, 0.1);
  // The patch covers the right 4 px of the black border along most of the edge.
  sim::PlanarPattern patch;
  patch.cells = cv::Mat(1, 1, CV_8UC1, cv::Scalar(255));
  patch.quiet_zone_cells = 0;
  patch.paper = p.paper;
  patch.corners_px = {cv::Point2d(123, 60), cv::Point2d(160, 60), cv::Point2d(160, 140),
                      cv::Point2d(123, 140)};
  sim::RenderOptions o;
  auto f = sim::renderPatterns({200, 200}, {p, patch}, o);
  cv::Mat pat = dict.pattern(3);
  at::RefinedMarker r = at::refineMarkerEdges(f.image, p.corners_px, dict.gridCells(), {}, &pat);
  if (r.ok) {
    EXPECT_LT(cv::norm(r.centre - f.truth[0].centre_px), 0.3) << "reported, but at a wrong place";
  } else {
    EXPECT_NE(r.reject_reason.find("edge"), std::string::npos) << r.reject_reason;
  }
  EXPECT_FALSE(r.ok) << "a covered border must not pass as a marker outline";
}

TEST(RefineMarkerEdges, MarkerHalfOutOfViewIsRejected) {
  auto dict = at::MarkerDictionary::byName("4x4_50");
  sim::PlanarPattern p = trackingtest::arucoAt(dict, 5, {10, 100}, 56, 0.0);
  auto f = sim::renderPatterns({200, 200}, {p}, {});
  at::RefinedMarker r = at::refineMarkerEdges(f.image, p.corners_px, dict.gridCells());
  EXPECT_FALSE(r.ok);
}

TEST(RefineMarkerEdges, UniformImageAndBadInputAreRejected) {
  cv::Mat flat(200, 200, CV_8UC1, cv::Scalar(128));
  std::array<cv::Point2d, 4> q = {cv::Point2d(70, 70), cv::Point2d(130, 70), cv::Point2d(130, 130),
                                  cv::Point2d(70, 130)};
  EXPECT_FALSE(at::refineMarkerEdges(flat, q, 6).ok);
  cv::Mat colour(200, 200, CV_8UC3);
  EXPECT_FALSE(at::refineMarkerEdges(colour, q, 6).ok);
  EXPECT_FALSE(at::refineMarkerEdges(flat, q, 2).ok);
}

TEST(RefineMarkerEdges, CellCheckTellsIdsApart) {
  auto dict = at::MarkerDictionary::byName("4x4_50");
  sim::PlanarPattern p = trackingtest::arucoAt(dict, 9, {100, 100}, 56, 0.2);
  auto f = sim::renderPatterns({200, 200}, {p}, {});
  at::RefinedMarker r = at::refineMarkerEdges(f.image, p.corners_px, dict.gridCells());
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(at::countCellMismatches(f.image, r.corners, dict.pattern(9), r.ink, r.paper), 0);
  EXPECT_GE(at::countCellMismatches(f.image, r.corners, dict.pattern(10), r.ink, r.paper), 3);
  // Rotated by one corner, the same marker no longer matches its pattern.
  std::array<cv::Point2d, 4> rot = {r.corners[1], r.corners[2], r.corners[3], r.corners[0]};
  EXPECT_GE(at::countCellMismatches(f.image, rot, dict.pattern(9), r.ink, r.paper), 3);
}
