// Frame-to-frame marker tracking (see tracker.h).
#include "analysis/tracking/tracker.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

namespace metabench::analysis::tracking {

const char* observationSourceName(ObservationSource s) {
  switch (s) {
    case ObservationSource::kTracked:
      return "tracked";
    case ObservationSource::kRedetected:
      return "redetected";
    case ObservationSource::kAcquired:
      return "acquired";
  }
  return "?";
}

namespace {

DetectorSettings windowDetectorSettings() {
  DetectorSettings s;
  s.min_marker_perimeter_rate = 0.1;  // of the window's larger side: the window is a few marker sides wide
  return s;
}

std::array<cv::Point2d, 4> toDouble(const std::array<cv::Point2f, 4>& c) {
  return {cv::Point2d(c[0]), cv::Point2d(c[1]), cv::Point2d(c[2]), cv::Point2d(c[3])};
}

}  // namespace

MarkerTracker::MarkerTracker(TrackerSettings settings)
    : settings_(std::move(settings)),
      dictionary_(MarkerDictionary::byName(settings_.dictionary)),
      full_detector_(dictionary_, DetectorSettings{}),
      window_detector_(dictionary_, windowDetectorSettings()) {
  if (settings_.full_search_interval < 1) throw std::invalid_argument("full_search_interval must be >= 1");
  if (settings_.max_lost_frames < 0) throw std::invalid_argument("max_lost_frames must be >= 0");
  for (int id : settings_.expected_ids) {
    if (id < 0 || id >= dictionary_.size())
      throw std::invalid_argument("expected marker id " + std::to_string(id) + " is not in dictionary " +
                                  dictionary_.name());
  }
  patterns_.resize(dictionary_.size());
}

void MarkerTracker::reset() {
  tracks_.clear();
  last_full_search_ = -1;
  size_ = {};
}

bool MarkerTracker::wanted(int id) const {
  return id >= 0 && id < dictionary_.size() &&
         (settings_.expected_ids.empty() || settings_.expected_ids.count(id));
}

std::optional<MarkerObservation> MarkerTracker::confirm(const cv::Mat& grey, int id,
                                                        const std::array<cv::Point2d, 4>& start,
                                                        double max_shift_px, Track* track, long long frame) {
  RefineSettings rs = settings_.refine;
  rs.max_shift_px = max_shift_px;
  if (patterns_[id].empty()) patterns_[id] = dictionary_.pattern(id);
  RefinedMarker r = refineMarkerEdges(grey, start, dictionary_.gridCells(), rs, &patterns_[id]);
  if (!r.ok) return std::nullopt;
  if (countCellMismatches(grey, r.corners, patterns_[id], r.ink, r.paper) > settings_.max_cell_mismatches)
    return std::nullopt;
  MarkerObservation obs;
  obs.id = id;
  obs.centre_px = r.centre;
  obs.corners_px = r.corners;
  obs.side_px = r.side_px;
  obs.line_rms_px = r.line_rms_px;
  if (track) {
    double dt = static_cast<double>(std::max<long long>(1, frame - track->last_frame));
    for (int i = 0; i < 4; ++i) track->velocity[i] = (r.corners[i] - track->corners[i]) / dt;
    track->corners = r.corners;
    track->last_frame = frame;
    track->ink = r.ink, track->paper = r.paper;
  } else {
    tracks_.push_back(Track{id, r.corners, {}, frame, r.ink, r.paper});
  }
  return obs;
}

FrameObservations MarkerTracker::process(const cv::Mat& image, long long frame, double t_s) {
  if (image.empty()) throw std::invalid_argument("tracker: empty frame " + std::to_string(frame));
  if (image.type() == CV_8UC3) {
    cv::cvtColor(image, grey_, cv::COLOR_BGR2GRAY);
  } else if (image.type() == CV_8UC1) {
    grey_ = image;
  } else {
    throw std::invalid_argument("tracker: frame " + std::to_string(frame) + " is not 8-bit grey or BGR");
  }
  if (size_.area() == 0) size_ = grey_.size();
  if (grey_.size() != size_)
    throw std::invalid_argument("tracker: frame " + std::to_string(frame) + " changes size from " +
                                std::to_string(size_.width) + "x" + std::to_string(size_.height));
  const cv::Mat& grey = grey_;
  FrameObservations out;
  out.frame = frame;
  out.t_s = t_s;
  std::map<int, MarkerObservation> found;

  // 1. Follow every track from its predicted outline; 2. search a window around the prediction when that
  // fails.
  for (size_t k = 0; k < tracks_.size(); ++k) {
    Track& t = tracks_[k];
    double dt = static_cast<double>(frame - t.last_frame);
    std::array<cv::Point2d, 4> pred;
    for (int i = 0; i < 4; ++i) pred[i] = t.corners[i] + t.velocity[i] * dt;
    if (auto obs = confirm(grey, t.id, pred, settings_.refine.max_shift_px, &tracks_[k], frame)) {
      obs->source = ObservationSource::kTracked;
      found[t.id] = *obs;
      continue;
    }
    // Window: the predicted outline grown by one marker side each way (quiet zone plus prediction error).
    double side = 0, x0 = pred[0].x, y0 = pred[0].y, x1 = x0, y1 = y0;
    for (int i = 0; i < 4; ++i) {
      side += cv::norm(pred[(i + 1) % 4] - pred[i]) / 4;
      x0 = std::min(x0, pred[i].x), y0 = std::min(y0, pred[i].y);
      x1 = std::max(x1, pred[i].x), y1 = std::max(y1, pred[i].y);
    }
    cv::Rect win(
        cv::Point(static_cast<int>(std::floor(x0 - side)), static_cast<int>(std::floor(y0 - side))),
        cv::Point(static_cast<int>(std::ceil(x1 + side)) + 1, static_cast<int>(std::ceil(y1 + side)) + 1));
    win &= cv::Rect(0, 0, grey.cols, grey.rows);
    if (win.width < 16 || win.height < 16) continue;
    for (const auto& det : window_detector_.detect(
             grey(win), cv::Point2f(static_cast<float>(win.x), static_cast<float>(win.y)))) {
      if (det.id != t.id) continue;
      if (auto obs =
              confirm(grey, t.id, toDouble(det.corners), settings_.refine.max_shift_px, &tracks_[k], frame)) {
        obs->source = ObservationSource::kRedetected;
        found[t.id] = *obs;
        break;
      }
    }
  }

  // 3. Full-frame detection to acquire markers, and to notice ids that appear twice.
  if (last_full_search_ < 0 || frame - last_full_search_ >= settings_.full_search_interval) {
    last_full_search_ = frame;
    out.full_search = true;
    std::map<int, std::vector<DetectedMarker>> by_id;
    for (const auto& det : full_detector_.detect(grey)) {
      if (!wanted(det.id)) continue;
      // detectMarkers can report one small marker twice (from two threshold windows): keep one of a pair that
      // overlaps; only instances at different places are duplicates.
      auto& list = by_id[det.id];
      cv::Point2d c = quadCentre(toDouble(det.corners));
      double side = cv::norm(det.corners[1] - det.corners[0]);
      bool same = std::any_of(list.begin(), list.end(), [&](const DetectedMarker& o) {
        return cv::norm(quadCentre(toDouble(o.corners)) - c) < 0.5 * side;
      });
      if (!same) list.push_back(det);
    }
    for (auto& [id, dets] : by_id) {
      if (dets.size() > 1) {
        out.warnings.push_back("duplicate marker id " + std::to_string(id) + ": " +
                               std::to_string(dets.size()) + " instances in frame " + std::to_string(frame) +
                               "; the id is not reported");
        found.erase(id);
        std::erase_if(tracks_, [id](const Track& t) { return t.id == id; });
        continue;
      }
      auto hit = found.find(id);
      if (hit != found.end()) {
        cv::Point2d c = quadCentre(toDouble(dets[0].corners));
        if (cv::norm(c - hit->second.centre_px) > 0.5 * hit->second.side_px) {
          out.warnings.push_back("duplicate marker id " + std::to_string(id) +
                                 ": seen at two places in frame " + std::to_string(frame) +
                                 "; the id is not reported");
          found.erase(hit);
          std::erase_if(tracks_, [id](const Track& t) { return t.id == id; });
        }
        continue;
      }
      auto existing =
          std::find_if(tracks_.begin(), tracks_.end(), [id](const Track& t) { return t.id == id; });
      Track* tp = existing != tracks_.end() ? &*existing : nullptr;
      if (auto obs = confirm(grey, id, toDouble(dets[0].corners), settings_.refine.max_shift_px, tp, frame)) {
        obs->source = ObservationSource::kAcquired;
        found[id] = *obs;
      }
    }
  }

  std::erase_if(tracks_, [&](const Track& t) { return frame - t.last_frame > settings_.max_lost_frames; });
  for (auto& [id, obs] : found) out.markers.push_back(obs);
  return out;
}

}  // namespace metabench::analysis::tracking
