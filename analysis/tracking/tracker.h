// Frame-to-frame marker tracking: the library API the CLI and the daemon share.
//
// Per frame: every tracked marker is refined from its predicted outline (constant velocity) with the edge fit
// of edge_refine.h and its cells are checked against the dictionary; a marker that fails is searched for by
// the ArUco detector in a window around its prediction; a full-frame detection runs on the first frame and
// then every `full_search_interval` frames to acquire markers entering the view. A marker whose outline lacks
// consistent support on all four edges (e.g. partly covered by another marker) is reported missing, never at
// a position pulled away by the occluder.
#pragma once

#include <array>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "analysis/tracking/aruco_backend.h"
#include "analysis/tracking/edge_refine.h"

namespace metabench::analysis::tracking {

struct TrackerSettings {
  std::string dictionary = "4x4_50";
  std::set<int> expected_ids;     // accept only these ids (empty: every id of the dictionary)
  int full_search_interval = 15;  // frames between full-frame detections (>= 1; 1 = every frame)
  int max_lost_frames = 30;       // a lost marker is searched for near its last position this long
  int max_cell_mismatches = 1;    // cells that may disagree with the dictionary pattern when tracking
  RefineSettings refine;
};

enum class ObservationSource { kTracked, kRedetected, kAcquired };
const char* observationSourceName(ObservationSource s);

struct MarkerObservation {
  int id = -1;
  cv::Point2d centre_px;                  // intersection of the diagonals (OpenCV pixel convention)
  std::array<cv::Point2d, 4> corners_px;  // marker order
  double side_px = 0;
  double line_rms_px = 0;  // worst edge's sample scatter: a quality figure
  ObservationSource source = ObservationSource::kTracked;
};

struct FrameObservations {
  long long frame = 0;
  double t_s = 0;
  std::vector<MarkerObservation> markers;  // sorted by id
  std::vector<std::string> warnings;       // e.g. duplicate ids; the frame is still valid
  bool full_search = false;                // a full-frame detection ran on this frame
};

// Threads: one thread at a time per instance. Errors: the constructor throws std::invalid_argument on bad
// settings (unknown dictionary, interval < 1); process() throws std::invalid_argument on an empty image or
// one whose size differs from the first frame's.
class MarkerTracker {
 public:
  explicit MarkerTracker(TrackerSettings settings);

  // Accepts CV_8UC1 or CV_8UC3 (BGR). `frame` numbers must increase.
  FrameObservations process(const cv::Mat& image, long long frame, double t_s);
  void reset();
  const MarkerDictionary& dictionary() const { return dictionary_; }
  const TrackerSettings& settings() const { return settings_; }

 private:
  struct Track {
    int id;
    std::array<cv::Point2d, 4> corners;
    std::array<cv::Point2d, 4> velocity{};  // px per frame
    long long last_frame;
    double ink, paper;
  };
  std::optional<MarkerObservation> confirm(const cv::Mat& grey, int id,
                                           const std::array<cv::Point2d, 4>& start, double max_shift_px,
                                           Track* track, long long frame);
  bool wanted(int id) const;

  TrackerSettings settings_;
  MarkerDictionary dictionary_;
  ArucoDetector full_detector_;
  ArucoDetector window_detector_;
  std::vector<cv::Mat> patterns_;
  std::vector<Track> tracks_;
  long long last_full_search_ = -1;
  cv::Size size_;
  cv::Mat grey_;
};

}  // namespace metabench::analysis::tracking
