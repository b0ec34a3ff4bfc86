// Tracks as data: rows of observations, millimetre conversion, the CSV file and the overlay picture.
//
// CSV columns (header line first): frame,time_s,marker_id,x_px,y_px,x_mm,y_mm,side_px,edge_rms_px,source.
// frame counts from 0; pixels follow OpenCV's convention (centre of the top-left pixel at (0, 0)); x_mm /
// y_mm are empty when no scale is known.
#pragma once

#include <map>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "analysis/tracking/calibration.h"
#include "analysis/tracking/tracker.h"

namespace metabench::analysis::tracking {

struct TrackRow {
  long long frame = 0;
  double t_s = 0;
  MarkerObservation obs;
  std::optional<cv::Point2d> mm;
};

// How pixels become millimetres: the calibration's plane homography (after undistortion), else a uniform
// scale from the known marker size (undistorted when a calibration is given), else none.
struct PlaneScale {
  std::string method = "none";  // "plane-homography", "marker-size", "none"
  double mm_per_px = 0;         // for "marker-size"
};

// Fills TrackRow::mm. With marker_size_mm the scale is marker_size_mm over the median side of all rows.
PlaneScale convertToMm(std::vector<TrackRow>& rows, const std::optional<CameraCalibration>& cal,
                       std::optional<double> marker_size_mm);

void writeTracksCsv(const std::vector<TrackRow>& rows, std::ostream& out);

// Draws every marker's path (all rows up to `up_to_frame`) and the outlines seen in that frame over `image`.
cv::Mat drawOverlay(const cv::Mat& image, const std::vector<TrackRow>& rows, long long up_to_frame);

}  // namespace metabench::analysis::tracking
