// The one place in analysis that calls OpenCV's ArUco module (its API changed in 4.7: the detector moved to
// objdetect as cv::aruco::ArucoDetector and drawMarker became generateImageMarker); the dictionary names and
// marker patterns come from sim/camera/marker_patterns.h, which the simulated camera prints. Everything else
// uses these wrappers.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace metabench::analysis::tracking {

struct DictionaryImpl;

// A predefined marker dictionary. Cheap to copy (shared, immutable).
class MarkerDictionary {
 public:
  // Accepts "4x4_50", "DICT_4X4_50", "aruco_original", "apriltag_36h11" ... (case-insensitive).
  // Throws std::invalid_argument naming the bad name and listing the known ones.
  static MarkerDictionary byName(const std::string& name);
  static std::vector<std::string> knownNames();

  const std::string& name() const;
  int markerBits() const;                             // data cells per side (4 for 4x4)
  int gridCells() const { return markerBits() + 2; }  // with the one-cell black border
  int size() const;                                   // number of ids
  // The marker's cells including its black border: gridCells() x gridCells(), CV_8UC1, 0 black / 255 white,
  // in the marker's own orientation (row 0 at the top edge, first corner top-left): sim::markerPattern.
  // Throws std::invalid_argument on a bad id.
  cv::Mat pattern(int id) const;
  const DictionaryImpl& impl() const { return *impl_; }

 private:
  std::shared_ptr<const DictionaryImpl> impl_;
};

enum class CornerRefine { kNone, kSubpix, kContour, kAprilTag };
const char* cornerRefineName(CornerRefine mode);

struct DetectedMarker {
  int id = -1;
  std::array<cv::Point2f, 4> corners;  // marker order (TL, TR, BR, BL of the marker), OpenCV pixel convention
};

struct DetectorSettings {
  CornerRefine refine = CornerRefine::kNone;
  // Adaptive threshold window sizes tried (OpenCV's defaults: 3, 13, 23).
  int threshold_window_min = 3;
  int threshold_window_max = 23;
  int threshold_window_step = 10;
  double min_marker_perimeter_rate = 0.03;  // of the larger image side; smaller candidates are dropped
};

// OpenCV's detectMarkers with fixed settings. Not thread-safe per instance (use one per thread).
class ArucoDetector {
 public:
  ArucoDetector(MarkerDictionary dictionary, DetectorSettings settings);
  ~ArucoDetector();
  ArucoDetector(ArucoDetector&&) noexcept;
  ArucoDetector& operator=(ArucoDetector&&) noexcept;

  // Markers in `grey` (CV_8UC1; a ROI view is fine). `offset` is added to every corner, so a crop reports
  // positions in the full frame.
  std::vector<DetectedMarker> detect(const cv::Mat& grey, cv::Point2f offset = {0, 0}) const;
  const MarkerDictionary& dictionary() const { return dictionary_; }

 private:
  struct Params;
  MarkerDictionary dictionary_;
  std::unique_ptr<Params> params_;
};

// ChArUco boards (calibration). Layout as OpenCV 4.6 draws it.
struct CharucoBoardSpec {
  int squares_x = 7;
  int squares_y = 5;  // odd: 4.6 changed the layout for even row counts (opencv_contrib#3291)
  double square_mm = 30;
  double marker_mm = 22;
  std::string dictionary = "4x4_50";
};

// The board's picture, `px_per_square` pixels per square, no margin: CV_8UC1.
cv::Mat drawCharucoBoard(const CharucoBoardSpec& spec, int px_per_square);

struct CharucoView {
  std::vector<cv::Point2f> corners_px;  // chessboard corners, converted to detectMarkers' pixel convention
  std::vector<int> ids;                 // chessboard corner ids
};
// Finds the board's chessboard corners in one image (empty when fewer than 4 are seen).
CharucoView detectCharucoCorners(const cv::Mat& grey, const CharucoBoardSpec& spec);
// The chessboard corner positions on the board, in mm, by corner id (z = 0).
std::vector<cv::Point3f> charucoCornerPositionsMm(const CharucoBoardSpec& spec);
// Offset OpenCV 4.6's interpolateCornersCharuco adds after cornerSubPix: (+0.5, +0.5) px against
// detectMarkers.
inline constexpr float kCharucoCornerOffsetPx = 0.5f;

}  // namespace metabench::analysis::tracking
