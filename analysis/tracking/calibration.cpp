// ChArUco calibration, plane homography and the calibration file (see calibration.h).
#include "analysis/tracking/calibration.h"

#include <stdexcept>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace metabench::analysis::tracking {

cv::Point2d applyHomography(const cv::Matx33d& h, cv::Point2d p) {
  cv::Vec3d v = h * cv::Vec3d(p.x, p.y, 1.0);
  return {v[0] / v[2], v[1] / v[2]};
}

CameraCalibration calibrateCharuco(const std::vector<cv::Mat>& images, const CharucoBoardSpec& board) {
  const auto corners_mm = charucoCornerPositionsMm(board);
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  cv::Size size;
  for (size_t i = 0; i < images.size(); ++i) {
    const cv::Mat& img = images[i];
    if (img.empty()) throw std::runtime_error("calibration image " + std::to_string(i) + " is empty");
    if (size.area() == 0) size = img.size();
    if (img.size() != size)
      throw std::runtime_error("calibration image " + std::to_string(i) + " has another size");
    cv::Mat grey = img;
    if (img.channels() == 3) cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
    CharucoView view = detectCharucoCorners(grey, board);
    if (view.ids.size() < 6) continue;
    std::vector<cv::Point3f> obj;
    for (int id : view.ids) obj.push_back(corners_mm.at(id));
    object.push_back(obj);
    image.push_back(view.corners_px);
  }
  if (object.size() < 3)
    throw std::runtime_error("calibration: the board was found in " + std::to_string(object.size()) + " of " +
                             std::to_string(images.size()) + " images; need at least 3");
  CameraCalibration cal;
  cal.image_size = size;
  cv::Mat k, dist;
  std::vector<cv::Mat> rvecs, tvecs;
  // Corners are in detectMarkers' convention already; calibrateCamera is convention-neutral (the principal
  // point simply comes out in the same convention).
  // k1 k2 p1 p2 (k3 fixed at 0): higher orders are rarely determined by a bench-sized set of board views.
  cv::Mat std_intr, std_extr, per_view;
  cal.reprojection_rms_px = cv::calibrateCamera(object, image, size, k, dist, rvecs, tvecs, std_intr,
                                                std_extr, per_view, cv::CALIB_FIX_K3);
  for (int i = 0; i < 4 && i < std_intr.rows; ++i) cal.intrinsics_std_px[i] = std_intr.at<double>(i);
  cal.camera_matrix = cv::Matx33d(k);
  dist = dist.reshape(1, 1);
  cal.distortion.assign(dist.begin<double>(), dist.end<double>());
  cal.views = static_cast<int>(object.size());
  return cal;
}

std::vector<cv::Point2d> undistortPixels(const std::vector<cv::Point2d>& px, const CameraCalibration& cal) {
  if (px.empty()) return {};
  bool none = true;
  for (double d : cal.distortion) none = none && d == 0.0;
  if (none) return px;
  std::vector<cv::Point2d> out;
  cv::Mat k(cal.camera_matrix);
  cv::undistortPoints(px, out, k, cal.distortion, cv::noArray(), k);
  return out;
}

cv::Matx33d planeFromCharuco(const cv::Mat& img, const CharucoBoardSpec& board,
                             const CameraCalibration& cal) {
  cv::Mat grey = img;
  if (img.channels() == 3) cv::cvtColor(img, grey, cv::COLOR_BGR2GRAY);
  CharucoView view = detectCharucoCorners(grey, board);
  if (view.ids.size() < 6)
    throw std::runtime_error("plane: only " + std::to_string(view.ids.size()) +
                             " board corners found (need 6)");
  const auto corners_mm = charucoCornerPositionsMm(board);
  std::vector<cv::Point2d> px, mm;
  for (size_t i = 0; i < view.ids.size(); ++i) {
    px.emplace_back(view.corners_px[i]);
    mm.emplace_back(corners_mm.at(view.ids[i]).x, corners_mm.at(view.ids[i]).y);
  }
  px = undistortPixels(px, cal);
  cv::Mat h = cv::findHomography(px, mm, 0);
  if (h.empty()) throw std::runtime_error("plane: homography fit failed");
  return cv::Matx33d(h);
}

void saveCalibration(const CameraCalibration& cal, const std::string& path) {
  cv::FileStorage fs(path, cv::FileStorage::WRITE);
  if (!fs.isOpened()) throw std::runtime_error("cannot write calibration file '" + path + "'");
  fs << "format"
     << "metabench-camera-calibration-1";
  fs << "image_width" << cal.image_size.width << "image_height" << cal.image_size.height;
  fs << "camera_matrix" << cv::Mat(cal.camera_matrix);
  fs << "distortion_coefficients" << cv::Mat(cal.distortion, true).reshape(1, 1);
  fs << "reprojection_rms_px" << cal.reprojection_rms_px << "views" << cal.views;
  if (cal.plane_px_to_mm) fs << "plane_px_to_mm" << cv::Mat(*cal.plane_px_to_mm);
}

CameraCalibration loadCalibration(const std::string& path) {
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ))
      throw std::runtime_error("cannot read calibration file '" + path + "'");
  } catch (const cv::Exception& e) {
    throw std::runtime_error("calibration file '" + path +
                             "' is not a valid YAML/JSON FileStorage: " + e.err);
  }
  auto fail = [&](const std::string& what) {
    return std::runtime_error("calibration file '" + path + "': " + what);
  };
  if (static_cast<std::string>(fs["format"]) != "metabench-camera-calibration-1")
    throw fail("missing or unknown 'format' (expected metabench-camera-calibration-1)");
  CameraCalibration cal;
  try {
    cal.image_size = {static_cast<int>(fs["image_width"]), static_cast<int>(fs["image_height"])};
    cv::Mat k, d, h;
    fs["camera_matrix"] >> k;
    fs["distortion_coefficients"] >> d;
    if (k.rows != 3 || k.cols != 3 || k.type() != CV_64F)
      throw fail("'camera_matrix' must be a 3x3 double matrix");
    if (!d.empty() && d.type() != CV_64F) throw fail("'distortion_coefficients' must be doubles");
    cal.camera_matrix = cv::Matx33d(k);
    if (!d.empty()) {
      d = d.reshape(1, 1);
      cal.distortion.assign(d.begin<double>(), d.end<double>());
    }
    if (!(cal.distortion.empty() || cal.distortion.size() == 4 || cal.distortion.size() == 5 ||
          cal.distortion.size() == 8 || cal.distortion.size() == 12 || cal.distortion.size() == 14))
      throw fail("'distortion_coefficients' must have 4, 5, 8, 12 or 14 entries");
    cal.reprojection_rms_px = static_cast<double>(fs["reprojection_rms_px"]);
    cal.views = static_cast<int>(fs["views"]);
    if (!fs["plane_px_to_mm"].empty()) {
      fs["plane_px_to_mm"] >> h;
      if (h.rows != 3 || h.cols != 3 || h.type() != CV_64F)
        throw fail("'plane_px_to_mm' must be a 3x3 double matrix");
      cal.plane_px_to_mm = cv::Matx33d(h);
    }
  } catch (const cv::Exception& e) {
    throw fail(std::string("malformed: ") + e.err);
  }
  if (cal.image_size.width <= 0 || cal.image_size.height <= 0)
    throw fail("missing image_width / image_height");
  if (cal.camera_matrix(0, 0) <= 0 || cal.camera_matrix(1, 1) <= 0)
    throw fail("focal lengths must be positive");
  return cal;
}

}  // namespace metabench::analysis::tracking
