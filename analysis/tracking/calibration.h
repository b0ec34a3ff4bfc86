// Camera calibration (ChArUco board: intrinsics and distortion) and the specimen-plane scale that turns
// tracked pixels into millimetres. Stored as an OpenCV FileStorage file (YAML or JSON by extension).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "analysis/tracking/aruco_backend.h"

namespace metabench::analysis::tracking {

struct CameraCalibration {
  cv::Size image_size;
  cv::Matx33d camera_matrix = cv::Matx33d::eye();
  std::vector<double> distortion;  // OpenCV order k1 k2 p1 p2 [k3 ...]; empty = none
  double reprojection_rms_px = 0;  // of the calibration fit
  int views = 0;
  cv::Vec4d intrinsics_std_px;  // standard deviations of fx, fy, cx, cy from the fit (0 when not estimated)
  // Specimen plane: homography from undistorted pixels to plane millimetres, when known.
  std::optional<cv::Matx33d> plane_px_to_mm;
};

// Calibrates from images of a ChArUco board. Throws std::runtime_error naming the problem: fewer than 3
// usable views, images of different sizes, a board that is never found.
CameraCalibration calibrateCharuco(const std::vector<cv::Mat>& images, const CharucoBoardSpec& board);

// The plane homography from one image of the board lying on the specimen plane: undistorted pixels -> board
// mm. Throws std::runtime_error when fewer than 6 board corners are seen.
cv::Matx33d planeFromCharuco(const cv::Mat& image, const CharucoBoardSpec& board,
                             const CameraCalibration& cal);

// Writes / reads the file. load throws std::runtime_error naming the file and what is missing or malformed.
void saveCalibration(const CameraCalibration& cal, const std::string& path);
CameraCalibration loadCalibration(const std::string& path);

// Pixel positions as an ideal (distortion-free) camera with the same camera matrix would see them.
std::vector<cv::Point2d> undistortPixels(const std::vector<cv::Point2d>& px, const CameraCalibration& cal);

cv::Point2d applyHomography(const cv::Matx33d& h, cv::Point2d p);

}  // namespace metabench::analysis::tracking
