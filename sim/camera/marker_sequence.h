// Synthetic ground-truth marker sequences for tests and benchmarks: markers moving under a mild perspective
// view, with blur, noise, illumination drift and one marker sliding partly over another.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include <opencv2/core.hpp>

#include "sim/camera/marker_renderer.h"

namespace metabench::sim {

struct MarkerSequenceSpec {
  cv::Size size{1280, 720};
  std::vector<int> ids = {0, 1, 2, 3, 4, 5};
  std::vector<double> sides_px = {56};  // black-square side per marker (cycled when shorter than ids)
  int frames = 150;
  double motion_px = 40;        // amplitude of each marker's Lissajous path
  double max_speed_px = 6;      // cap on per-frame displacement (prediction stays honest but possible)
  double rotation_deg = 25;     // amplitude of each marker's in-plane rotation
  double perspective = 1.5e-4;  // strength of the camera tilt (homography's projective terms, 1/px)
  bool occlusion = true;        // the last marker slides over part of the first one mid-sequence
  RenderOptions render;         // blur, noise, background; seed is varied per frame from render.seed
  double drift = 0.15;          // illumination drift amplitude over the sequence (fraction of the gain)
  std::uint64_t seed = 7;
};

// The pattern grid of marker `id` (CV_8UC1, black border included), e.g. sim::markerPattern
// (marker_patterns.h).
using PatternSource = std::function<cv::Mat(int id)>;

// Renders frame `index` of the sequence. Deterministic in (spec, index). Throws std::invalid_argument when
// the spec does not fit (no ids, a side below 8 px, markers that cannot be laid out in the image).
RenderedFrame renderSequenceFrame(const MarkerSequenceSpec& spec, const PatternSource& patterns, int index);

}  // namespace metabench::sim
