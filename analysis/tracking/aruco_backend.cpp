// OpenCV 4.6 ArUco calls (contrib module `aruco`), behind the wrappers of aruco_backend.h.
#include "analysis/tracking/aruco_backend.h"

#include <stdexcept>
#include <utility>

#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>

#include "sim/camera/marker_patterns.h"

namespace metabench::analysis::tracking {

struct DictionaryImpl {
  std::string name;
  cv::Ptr<cv::aruco::Dictionary> dict;
};

namespace {

int toOpenCv(CornerRefine mode) {
  switch (mode) {
    case CornerRefine::kNone: return cv::aruco::CORNER_REFINE_NONE;
    case CornerRefine::kSubpix: return cv::aruco::CORNER_REFINE_SUBPIX;
    case CornerRefine::kContour: return cv::aruco::CORNER_REFINE_CONTOUR;
    case CornerRefine::kAprilTag: return cv::aruco::CORNER_REFINE_APRILTAG;
  }
  return cv::aruco::CORNER_REFINE_NONE;
}

cv::Ptr<cv::aruco::CharucoBoard> makeBoard(const CharucoBoardSpec& spec) {
  if (spec.squares_x < 2 || spec.squares_y < 2 || spec.square_mm <= 0 || spec.marker_mm <= 0 ||
      spec.marker_mm >= spec.square_mm)
    throw std::invalid_argument("ChArUco board: need >= 2 x 2 squares and 0 < marker_mm < square_mm");
  MarkerDictionary dict = MarkerDictionary::byName(spec.dictionary);
  return cv::aruco::CharucoBoard::create(spec.squares_x, spec.squares_y, static_cast<float>(spec.square_mm),
                                         static_cast<float>(spec.marker_mm), dict.impl().dict);
}

}  // namespace

// The name table and the patterns are sim/camera's (the simulated camera prints the same markers); the
// detector needs OpenCV's dictionary object as well.
MarkerDictionary MarkerDictionary::byName(const std::string& raw) {
  const std::string name = sim::canonicalDictionaryName(raw);  // throws naming the bad name
  MarkerDictionary d;
  d.impl_ = std::make_shared<DictionaryImpl>(DictionaryImpl{
      name, cv::aruco::getPredefinedDictionary(
                static_cast<cv::aruco::PREDEFINED_DICTIONARY_NAME>(sim::openCvDictionaryId(name)))});
  return d;
}

std::vector<std::string> MarkerDictionary::knownNames() {
  return sim::knownDictionaries();
}

const std::string& MarkerDictionary::name() const {
  return impl_->name;
}
int MarkerDictionary::markerBits() const {
  return impl_->dict->markerSize;
}
int MarkerDictionary::size() const {
  return impl_->dict->bytesList.rows;
}

cv::Mat MarkerDictionary::pattern(int id) const {
  return sim::markerPattern(name(), id);  // throws on a bad id
}

const char* cornerRefineName(CornerRefine mode) {
  switch (mode) {
    case CornerRefine::kNone: return "none";
    case CornerRefine::kSubpix: return "subpix";
    case CornerRefine::kContour: return "contour";
    case CornerRefine::kAprilTag: return "apriltag";
  }
  return "?";
}

struct ArucoDetector::Params {
  cv::Ptr<cv::aruco::DetectorParameters> p;
};

ArucoDetector::ArucoDetector(MarkerDictionary dictionary, DetectorSettings s)
    : dictionary_(std::move(dictionary)), params_(std::make_unique<Params>()) {
  params_->p = cv::aruco::DetectorParameters::create();
  params_->p->cornerRefinementMethod = toOpenCv(s.refine);
  params_->p->adaptiveThreshWinSizeMin = s.threshold_window_min;
  params_->p->adaptiveThreshWinSizeMax = s.threshold_window_max;
  params_->p->adaptiveThreshWinSizeStep = s.threshold_window_step;
  params_->p->minMarkerPerimeterRate = s.min_marker_perimeter_rate;
}

ArucoDetector::~ArucoDetector() = default;
ArucoDetector::ArucoDetector(ArucoDetector&&) noexcept = default;
ArucoDetector& ArucoDetector::operator=(ArucoDetector&&) noexcept = default;

std::vector<DetectedMarker> ArucoDetector::detect(const cv::Mat& grey, cv::Point2f offset) const {
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(grey, dictionary_.impl().dict, corners, ids, params_->p);
  std::vector<DetectedMarker> out;
  out.reserve(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    if (corners[i].size() != 4) continue;
    DetectedMarker m;
    m.id = ids[i];
    for (int k = 0; k < 4; ++k) m.corners[k] = corners[i][k] + offset;
    out.push_back(m);
  }
  return out;
}

cv::Mat drawCharucoBoard(const CharucoBoardSpec& spec, int px_per_square) {
  auto board = makeBoard(spec);
  cv::Mat img;
  board->draw(cv::Size(spec.squares_x * px_per_square, spec.squares_y * px_per_square), img, 0, 1);
  return img;
}

CharucoView detectCharucoCorners(const cv::Mat& grey, const CharucoBoardSpec& spec) {
  auto board = makeBoard(spec);
  std::vector<std::vector<cv::Point2f>> marker_corners;
  std::vector<int> marker_ids;
  auto params = cv::aruco::DetectorParameters::create();
  cv::aruco::detectMarkers(grey, board->dictionary, marker_corners, marker_ids, params);
  CharucoView view;
  if (marker_ids.empty()) return view;
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, grey, board, corners, ids);
  if (ids.size() < 4) return view;
  for (auto& c : corners) c -= cv::Point2f(kCharucoCornerOffsetPx, kCharucoCornerOffsetPx);
  view.corners_px = std::move(corners);
  view.ids = std::move(ids);
  return view;
}

std::vector<cv::Point3f> charucoCornerPositionsMm(const CharucoBoardSpec& spec) {
  return makeBoard(spec)->chessboardCorners;
}

}  // namespace metabench::analysis::tracking
