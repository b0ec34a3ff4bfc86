// Track rows: millimetres, CSV and overlay (see track_output.h).
#include "analysis/tracking/track_output.h"

#include <algorithm>
#include <cstdio>

#include <opencv2/imgproc.hpp>

namespace metabench::analysis::tracking {

PlaneScale convertToMm(std::vector<TrackRow>& rows, const std::optional<CameraCalibration>& cal,
                       std::optional<double> marker_size_mm) {
  PlaneScale scale;
  if (rows.empty()) return scale;
  std::vector<cv::Point2d> px;
  for (const auto& r : rows) px.push_back(r.obs.centre_px);
  if (cal) px = undistortPixels(px, *cal);
  if (cal && cal->plane_px_to_mm) {
    scale.method = "plane-homography";
    for (size_t i = 0; i < rows.size(); ++i) rows[i].mm = applyHomography(*cal->plane_px_to_mm, px[i]);
    return scale;
  }
  if (marker_size_mm) {
    std::vector<double> sides;
    for (const auto& r : rows) sides.push_back(r.obs.side_px);
    std::nth_element(sides.begin(), sides.begin() + sides.size() / 2, sides.end());
    double side = sides[sides.size() / 2];
    if (side > 0) {
      scale.method = "marker-size";
      scale.mm_per_px = *marker_size_mm / side;
      for (size_t i = 0; i < rows.size(); ++i) rows[i].mm = px[i] * scale.mm_per_px;
    }
  }
  return scale;
}

void writeTracksCsv(const std::vector<TrackRow>& rows, std::ostream& out) {
  out << "frame,time_s,marker_id,x_px,y_px,x_mm,y_mm,side_px,edge_rms_px,source\n";
  char buf[320];
  for (const auto& r : rows) {
    char mm[96] = ",";
    if (r.mm) std::snprintf(mm, sizeof mm, "%.5f,%.5f", r.mm->x, r.mm->y);
    std::snprintf(buf, sizeof buf, "%lld,%.6f,%d,%.4f,%.4f,%s,%.3f,%.4f,%s\n", r.frame, r.t_s, r.obs.id,
                  r.obs.centre_px.x, r.obs.centre_px.y, mm, r.obs.side_px, r.obs.line_rms_px,
                  observationSourceName(r.obs.source));
    out << buf;
  }
}

cv::Mat drawOverlay(const cv::Mat& image, const std::vector<TrackRow>& rows, long long up_to_frame) {
  cv::Mat out;
  if (image.channels() == 1)
    cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
  else
    out = image.clone();
  const int shift = 4;  // sub-pixel drawing: coordinates in 1/16 px
  auto fix = [&](cv::Point2d p) {
    return cv::Point(cvRound(p.x * (1 << shift)), cvRound(p.y * (1 << shift)));
  };
  std::map<int, std::vector<cv::Point>> paths;
  for (const auto& r : rows) {
    if (r.frame > up_to_frame) continue;
    paths[r.obs.id].push_back(fix(r.obs.centre_px));
  }
  auto colour = [](int id) {
    static const cv::Scalar kColours[] = {{0, 200, 255}, {255, 120, 0}, {0, 220, 0},   {220, 0, 220},
                                          {0, 90, 255},  {255, 255, 0}, {120, 0, 255}, {0, 255, 160}};
    return kColours[id % 8];
  };
  for (const auto& [id, pts] : paths)
    cv::polylines(out, std::vector<std::vector<cv::Point>>{pts}, false, colour(id), 1, cv::LINE_AA, shift);
  for (const auto& r : rows) {
    if (r.frame != up_to_frame) continue;
    std::vector<cv::Point> quad;
    for (const auto& c : r.obs.corners_px) quad.push_back(fix(c));
    cv::polylines(out, std::vector<std::vector<cv::Point>>{quad}, true, colour(r.obs.id), 1, cv::LINE_AA,
                  shift);
    cv::drawMarker(out, cv::Point(cvRound(r.obs.centre_px.x), cvRound(r.obs.centre_px.y)), colour(r.obs.id),
                   cv::MARKER_CROSS, 8, 1);
    cv::putText(out, std::to_string(r.obs.id),
                cv::Point(cvRound(r.obs.corners_px[0].x), cvRound(r.obs.corners_px[0].y) - 4),
                cv::FONT_HERSHEY_SIMPLEX, 0.5, colour(r.obs.id), 1, cv::LINE_AA);
  }
  return out;
}

}  // namespace metabench::analysis::tracking
