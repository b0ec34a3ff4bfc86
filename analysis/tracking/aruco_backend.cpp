// OpenCV 4.6 ArUco calls (contrib module `aruco`), behind the wrappers of aruco_backend.h.
#include "analysis/tracking/aruco_backend.h"

#include <algorithm>
#include <cctype>
#include <stdexcept>
#include <utility>

#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>

namespace metabench::analysis::tracking {

struct DictionaryImpl {
  std::string name;
  cv::Ptr<cv::aruco::Dictionary> dict;
};

namespace {

struct NamedDictionary {
  const char* name;
  cv::aruco::PREDEFINED_DICTIONARY_NAME value;
};

const std::vector<NamedDictionary>& dictionaryTable() {
  using namespace cv::aruco;
  static const std::vector<NamedDictionary> table = {
      {"4x4_50", DICT_4X4_50},
      {"4x4_100", DICT_4X4_100},
      {"4x4_250", DICT_4X4_250},
      {"4x4_1000", DICT_4X4_1000},
      {"5x5_50", DICT_5X5_50},
      {"5x5_100", DICT_5X5_100},
      {"5x5_250", DICT_5X5_250},
      {"5x5_1000", DICT_5X5_1000},
      {"6x6_50", DICT_6X6_50},
      {"6x6_100", DICT_6X6_100},
      {"6x6_250", DICT_6X6_250},
      {"6x6_1000", DICT_6X6_1000},
      {"7x7_50", DICT_7X7_50},
      {"7x7_100", DICT_7X7_100},
      {"7x7_250", DICT_7X7_250},
      {"7x7_1000", DICT_7X7_1000},
      {"aruco_original", DICT_ARUCO_ORIGINAL},
      {"apriltag_16h5", DICT_APRILTAG_16h5},
      {"apriltag_25h9", DICT_APRILTAG_25h9},
      {"apriltag_36h10", DICT_APRILTAG_36h10},
      {"apriltag_36h11", DICT_APRILTAG_36h11},
  };
  return table;
}

int toOpenCv(CornerRefine mode) {
  switch (mode) {
    case CornerRefine::kNone:
      return cv::aruco::CORNER_REFINE_NONE;
    case CornerRefine::kSubpix:
      return cv::aruco::CORNER_REFINE_SUBPIX;
    case CornerRefine::kContour:
      return cv::aruco::CORNER_REFINE_CONTOUR;
    case CornerRefine::kAprilTag:
      return cv::aruco::CORNER_REFINE_APRILTAG;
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

MarkerDictionary MarkerDictionary::byName(const std::string& raw) {
  std::string name = raw;
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  if (name.rfind("dict_", 0) == 0) name = name.substr(5);
  for (const auto& entry : dictionaryTable()) {
    if (name == entry.name) {
      MarkerDictionary d;
      d.impl_ = std::make_shared<DictionaryImpl>(
          DictionaryImpl{entry.name, cv::aruco::getPredefinedDictionary(entry.value)});
      return d;
    }
  }
  std::string known;
  for (const auto& n : knownNames()) known += (known.empty() ? "" : ", ") + n;
  throw std::invalid_argument("unknown marker dictionary '" + raw + "' (known: " + known + ")");
}

std::vector<std::string> MarkerDictionary::knownNames() {
  std::vector<std::string> names;
  for (const auto& entry : dictionaryTable()) names.emplace_back(entry.name);
  return names;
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
  if (id < 0 || id >= size())
    throw std::invalid_argument("marker id " + std::to_string(id) + " is not in dictionary " + name() +
                                " (0.." + std::to_string(size() - 1) + ")");
  cv::Mat img;
  impl_->dict->drawMarker(id, gridCells(), img, 1);  // one pixel per cell
  return img;
}

const char* cornerRefineName(CornerRefine mode) {
  switch (mode) {
    case CornerRefine::kNone:
      return "none";
    case CornerRefine::kSubpix:
      return "subpix";
    case CornerRefine::kContour:
      return "contour";
    case CornerRefine::kAprilTag:
      return "apriltag";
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
