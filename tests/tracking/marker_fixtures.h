// Helpers for the tracking tests: one rendered ArUco marker at a known pose.
#pragma once

#include <cmath>

#include "analysis/tracking/aruco_backend.h"
#include "sim/camera/marker_renderer.h"

namespace metabench::trackingtest {

inline sim::PlanarPattern arucoAt(const analysis::tracking::MarkerDictionary& dict, int id,
                                  cv::Point2d centre, double side, double angle_rad) {
  sim::PlanarPattern p;
  p.id = id;
  p.cells = dict.pattern(id);
  const double ux[4] = {-0.5, 0.5, 0.5, -0.5}, uy[4] = {-0.5, -0.5, 0.5, 0.5};
  double c = std::cos(angle_rad), s = std::sin(angle_rad);
  for (int i = 0; i < 4; ++i)
    p.corners_px[i] = centre + cv::Point2d(side * (c * ux[i] - s * uy[i]), side * (s * ux[i] + c * uy[i]));
  return p;
}

inline std::array<cv::Point2d, 4> shifted(const std::array<cv::Point2d, 4>& c, cv::Point2d d) {
  return {c[0] + d, c[1] + d, c[2] + d, c[3] + d};
}

}  // namespace metabench::trackingtest
