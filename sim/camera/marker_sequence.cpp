// Synthetic marker sequences (see marker_sequence.h).
#include "sim/camera/marker_sequence.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

namespace metabench::sim {

namespace {

constexpr double kPi = 3.14159265358979323846;

cv::Point2d tilt(const MarkerSequenceSpec& s, cv::Point2d p) {
  // A fixed homography about the image centre: a camera tilted about both axes.
  double cx = s.size.width * 0.5, cy = s.size.height * 0.5;
  double x = p.x - cx, y = p.y - cy;
  double w = 1 + s.perspective * (0.6 * x + 0.4 * y);
  return {cx + x / w, cy + y / w};
}

}  // namespace

RenderedFrame renderSequenceFrame(const MarkerSequenceSpec& s, const PatternSource& patterns, int index) {
  if (s.ids.empty()) throw std::invalid_argument("marker sequence: no marker ids");
  if (s.sides_px.empty()) throw std::invalid_argument("marker sequence: no marker sizes");
  for (double side : s.sides_px)
    if (side < 8) throw std::invalid_argument("marker sequence: marker side below 8 px");
  const int n = static_cast<int>(s.ids.size());
  // Layout: a grid of home positions with room for the motion.
  const int cols =
      static_cast<int>(std::ceil(std::sqrt(n * s.size.width / static_cast<double>(s.size.height))));
  const int rows = (n + cols - 1) / cols;
  const double cell_w = static_cast<double>(s.size.width) / cols,
               cell_h = static_cast<double>(s.size.height) / rows;
  const double max_side = *std::max_element(s.sides_px.begin(), s.sides_px.end());
  if (max_side * 1.5 + 2 * s.motion_px > std::min(cell_w, cell_h))
    throw std::invalid_argument("marker sequence: markers and motion do not fit the image");

  std::mt19937_64 rng(s.seed);
  std::uniform_real_distribution<double> phase(0, 2 * kPi), freq(0.6, 1.4);
  std::vector<PlanarPattern> scene;
  cv::Point2d victim_centre;
  const double t = static_cast<double>(index);
  const double period = std::max(30, s.frames);
  for (int k = 0; k < n; ++k) {
    double side = s.sides_px[k % s.sides_px.size()];
    double px = phase(rng), py = phase(rng), pr = phase(rng), fx = freq(rng), fy = freq(rng), fr = freq(rng);
    // Speed cap: the path's peak speed is motion * 2 pi f / period per frame.
    double amp = std::min(s.motion_px, s.max_speed_px * period / (2 * kPi * 1.4));
    cv::Point2d home((k % cols + 0.5) * cell_w, (k / cols + 0.5) * cell_h);
    cv::Point2d c = home + cv::Point2d(amp * std::sin(2 * kPi * fx * t / period + px),
                                       amp * std::sin(2 * kPi * fy * t / period + py));
    double angle = s.rotation_deg * kPi / 180 * std::sin(2 * kPi * fr * t / period + pr);
    if (s.occlusion && k == n - 1 && n >= 2) {
      // The occluder: in the middle third of the sequence it slides over the first marker's right side,
      // covering up to about a third of it, then leaves. It rides beside the first marker and, in the middle
      // third of the sequence, slides over its right side, covering up to about half of it, then backs off
      // again.
      double u = (t - s.frames / 3.0) / (s.frames / 3.0);
      double reach = u >= 0 && u <= 1 ? std::sin(kPi * u) : 0.0;  // 0 -> 1 -> 0
      double victim_side = s.sides_px[0];
      double gap = 0.5 * victim_side + 0.5 * side + 0.4 * side;  // clear of both quiet zones at rest
      c = victim_centre + cv::Point2d(gap - reach * (0.45 * victim_side + 0.4 * side), 0.15 * victim_side);
      angle = 0.2 + 0.1 * std::sin(2 * kPi * t / period);
    }
    if (k == 0) victim_centre = c;
    PlanarPattern p;
    p.id = s.ids[k];
    p.cells = patterns(s.ids[k]);
    double ca = std::cos(angle), sa = std::sin(angle);
    const double ux[4] = {-0.5, 0.5, 0.5, -0.5}, uy[4] = {-0.5, -0.5, 0.5, 0.5};
    for (int i = 0; i < 4; ++i) {
      cv::Point2d q(side * (ca * ux[i] - sa * uy[i]), side * (sa * ux[i] + ca * uy[i]));
      p.corners_px[i] = tilt(s, c + q);
    }
    scene.push_back(p);
  }
  // The victim (first marker) is drawn first and the occluder last, so the occluder covers it.
  RenderOptions ro = s.render;
  ro.seed = s.render.seed * 1000003ull + static_cast<std::uint64_t>(index);
  ro.gain = s.render.gain * (1 + s.drift * std::sin(2 * kPi * t / period));
  ro.gain_x = s.render.gain_x + 0.5 * s.drift * std::cos(2 * kPi * t / period);
  ro.gain_y = s.render.gain_y + 0.3 * s.drift;
  return renderPatterns(s.size, scene, ro);
}

}  // namespace metabench::sim
