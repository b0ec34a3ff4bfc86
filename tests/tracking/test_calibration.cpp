// ArUco wrapper, ChArUco corner convention, camera calibration from rendered board views, the plane
// homography and the calibration file (round trip and every kind of bad file).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <opencv2/calib3d.hpp>

#include "analysis/tracking/aruco_backend.h"
#include "analysis/tracking/calibration.h"
#include "sim/camera/marker_renderer.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
namespace at = analysis::tracking;

namespace {

std::string tempPath(const std::string& name) {
  static const metabench::testing::TestDir dir("calib");
  return (dir / name).string();
}

// The board as the camera K [R | t] sees it (board plane z = 0, mm), rendered through its four outer corners.
sim::RenderedFrame renderBoard(const at::CharucoBoardSpec& spec, const cv::Matx33d& k, cv::Vec3d rvec,
                               cv::Vec3d tvec, cv::Size size, std::vector<cv::Point2d>* corner_px = nullptr) {
  double w = spec.squares_x * spec.square_mm, h = spec.squares_y * spec.square_mm;
  std::vector<cv::Point3d> outer = {{0, 0, 0}, {w, 0, 0}, {w, h, 0}, {0, h, 0}};
  std::vector<cv::Point2d> img;
  cv::projectPoints(outer, rvec, tvec, k, cv::noArray(), img);
  sim::PlanarPattern p;
  p.cells = at::drawCharucoBoard(spec, 40);
  p.quiet_zone_cells = 20;
  for (int i = 0; i < 4; ++i) p.corners_px[i] = img[i];
  if (corner_px) {
    std::vector<cv::Point3d> inner;
    for (auto& c : at::charucoCornerPositionsMm(spec)) inner.emplace_back(c.x, c.y, 0);
    cv::projectPoints(inner, rvec, tvec, k, cv::noArray(), *corner_px);
  }
  sim::RenderOptions o;
  o.noise_sigma = 1.0;
  o.background = 90;
  return sim::renderPatterns(size, {p}, o);
}

}  // namespace

TEST(ArucoBackend, DictionaryNamesAndPatterns) {
  auto d = at::MarkerDictionary::byName("DICT_4X4_50");
  EXPECT_EQ(d.name(), "4x4_50");
  EXPECT_EQ(d.markerBits(), 4);
  EXPECT_EQ(d.size(), 50);
  cv::Mat p = d.pattern(0);
  ASSERT_EQ(p.rows, 6);
  ASSERT_EQ(p.cols, 6);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(p.at<uchar>(0, i), 0) << "the border row is black";
  EXPECT_NE(cv::norm(d.pattern(0), d.pattern(1), cv::NORM_L1), 0);
  EXPECT_THROW(d.pattern(50), std::invalid_argument);
  try {
    at::MarkerDictionary::byName("4x4_51");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("4x4_51"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("apriltag_36h11"), std::string::npos);  // lists the known names
  }
  EXPECT_EQ(at::MarkerDictionary::byName("apriltag_36h11").markerBits(), 6);
}

// interpolateCornersCharuco adds +0.5 px; the wrapper removes it, so corners match the rendered truth.
TEST(ArucoBackend, CharucoCornersFollowDetectMarkersConvention) {
  at::CharucoBoardSpec spec;
  cv::Matx33d k(800, 0, 319.5, 0, 800, 239.5, 0, 0, 1);
  std::vector<cv::Point2d> truth;
  auto f = renderBoard(spec, k, {0.05, -0.1, 0.02}, {-100, -70, 600}, {640, 480}, &truth);
  auto view = at::detectCharucoCorners(f.image, spec);
  ASSERT_GE(view.ids.size(), 20u);
  cv::Point2d mean(0, 0);
  for (size_t i = 0; i < view.ids.size(); ++i) mean += (cv::Point2d(view.corners_px[i]) - truth[view.ids[i]]);
  mean *= 1.0 / view.ids.size();
  EXPECT_LT(std::abs(mean.x), 0.1);
  EXPECT_LT(std::abs(mean.y), 0.1);
}

TEST(Calibration, RecoversIntrinsicsFromRenderedBoardViews) {
  at::CharucoBoardSpec spec;
  cv::Matx33d k(900, 0, 330.5, 0, 900, 235.5, 0, 0, 1);
  std::vector<cv::Mat> views;
  const cv::Vec3d rv[] = {{0.5, 0.0, 0.0}, {-0.5, 0.1, 0.05}, {0.0, 0.5, -0.05},  {0.1, -0.5, 0.1},
                          {0.4, 0.4, 0},   {-0.4, -0.4, 0.1}, {0.45, -0.35, 0.2}, {-0.35, 0.45, -0.2}};
  const cv::Vec3d tv[] = {{-105, -75, 700}, {-60, -40, 650},  {-150, -100, 700}, {-80, -110, 720},
                          {-130, -50, 680}, {-100, -75, 640}, {-90, -60, 700},   {-120, -90, 660}};
  for (int i = 0; i < 8; ++i) views.push_back(renderBoard(spec, k, rv[i], tv[i], {640, 480}).image);
  at::CameraCalibration cal = at::calibrateCharuco(views, spec);
  EXPECT_EQ(cal.views, 8);
  EXPECT_LT(cal.reprojection_rms_px, 0.3);
  // Within 1 % and within four standard deviations the fit itself reports (the principal point is the weakly
  // determined part with a bench-sized set of views).
  const double truth[4] = {900, 900, 330.5, 235.5};
  const double got[4] = {cal.camera_matrix(0, 0), cal.camera_matrix(1, 1), cal.camera_matrix(0, 2),
                         cal.camera_matrix(1, 2)};
  for (int i = 0; i < 4; ++i) {
    EXPECT_GT(cal.intrinsics_std_px[i], 0);
    EXPECT_LT(std::abs(got[i] - truth[i]), 9.0) << i;
    EXPECT_LT(std::abs(got[i] - truth[i]), 4 * cal.intrinsics_std_px[i] + 0.5)
        << i << " std " << cal.intrinsics_std_px[i];
  }
  EXPECT_THROW(at::calibrateCharuco({views[0]}, spec), std::runtime_error);
  EXPECT_THROW(at::calibrateCharuco({cv::Mat(480, 640, CV_8UC1, cv::Scalar(100))}, spec), std::runtime_error);
}

TEST(Calibration, PlaneHomographyMapsPixelsToBoardMillimetres) {
  at::CharucoBoardSpec spec;
  cv::Matx33d k(900, 0, 319.5, 0, 900, 239.5, 0, 0, 1);
  std::vector<cv::Point2d> truth;
  auto f = renderBoard(spec, k, {0.1, -0.05, 0.03}, {-105, -75, 600}, {640, 480}, &truth);
  at::CameraCalibration cal;
  cal.image_size = {640, 480};
  cal.camera_matrix = k;
  cv::Matx33d h = at::planeFromCharuco(f.image, spec, cal);
  auto mm = at::charucoCornerPositionsMm(spec);
  double worst = 0, ss = 0;
  for (size_t i = 0; i < mm.size(); ++i) {
    cv::Point2d got = at::applyHomography(h, truth[i]);
    double e = cv::norm(got - cv::Point2d(mm[i].x, mm[i].y));
    worst = std::max(worst, e), ss += e * e;
  }
  // At ~0.67 mm per px; single ChArUco corners carry ~0.15 px of cornerSubPix bias.
  EXPECT_LT(std::sqrt(ss / mm.size()), 0.1);
  EXPECT_LT(worst, 0.2);
}

TEST(CalibrationFile, RoundTripAndBadFiles) {
  at::CameraCalibration cal;
  cal.image_size = {1280, 720};
  cal.camera_matrix = cv::Matx33d(1400, 0, 639.5, 0, 1401, 359.5, 0, 0, 1);
  cal.distortion = {-0.1, 0.02, 0.001, -0.002, 0.0};
  cal.reprojection_rms_px = 0.12;
  cal.views = 9;
  cal.plane_px_to_mm = cv::Matx33d(0.25, 0, -10, 0, 0.25, -5, 0, 0, 1);
  std::string path = tempPath("cal.yml");
  at::saveCalibration(cal, path);
  at::CameraCalibration back = at::loadCalibration(path);
  EXPECT_EQ(back.image_size, cal.image_size);
  EXPECT_EQ(cv::norm(cv::Mat(back.camera_matrix), cv::Mat(cal.camera_matrix)), 0);
  EXPECT_EQ(back.distortion, cal.distortion);
  ASSERT_TRUE(back.plane_px_to_mm.has_value());
  EXPECT_EQ(back.views, 9);

  auto expectError = [](const std::string& p, const std::string& needle) {
    try {
      at::loadCalibration(p);
      ADD_FAILURE() << "no error for " << p;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expectError(tempPath("absent.yml"), "cannot read");
  std::ofstream(tempPath("junk.yml")) << "%YAML:1.0\n: : [\n";
  expectError(tempPath("junk.yml"), "junk.yml");
  std::ofstream(tempPath("other.yml")) << "%YAML:1.0\n---\nformat: something-else\n";
  expectError(tempPath("other.yml"), "format");
  std::ofstream(tempPath("nok.yml"))
      << "%YAML:1.0\n---\nformat: metabench-camera-calibration-1\nimage_width: 10\n"
         "image_height: 10\n";
  expectError(tempPath("nok.yml"), "camera_matrix");
  std::filesystem::remove_all(std::filesystem::path(path).parent_path());
}
