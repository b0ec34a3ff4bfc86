// Marker renderer: area-sampled planar patterns under a homography, then blur, illumination and noise.
#include "sim/camera/marker_renderer.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

namespace metabench::sim {

namespace {

// The homography taking the unit square (0,0),(1,0),(1,1),(0,1) to `q`, solved in double precision
// (cv::getPerspectiveTransform works in float, which costs ~1e-4 px at 1280 px).
cv::Matx33d unitSquareTo(const std::array<cv::Point2d, 4>& q) {
  const double src[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  cv::Matx<double, 8, 8> a = cv::Matx<double, 8, 8>::zeros();
  cv::Matx<double, 8, 1> b;
  for (int i = 0; i < 4; ++i) {
    double u = src[i][0], v = src[i][1], x = q[i].x, y = q[i].y;
    double r0[8] = {u, v, 1, 0, 0, 0, -u * x, -v * x};
    double r1[8] = {0, 0, 0, u, v, 1, -u * y, -v * y};
    for (int k = 0; k < 8; ++k) {
      a(2 * i, k) = r0[k];
      a(2 * i + 1, k) = r1[k];
    }
    b(2 * i) = x;
    b(2 * i + 1) = y;
  }
  cv::Matx<double, 8, 1> h;
  if (!cv::solve(a, b, h, cv::DECOMP_LU))
    throw std::invalid_argument("renderPatterns: degenerate quadrilateral");
  return {h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), 1.0};
}

cv::Point2d apply(const cv::Matx33d& h, double x, double y) {
  double w = h(2, 0) * x + h(2, 1) * y + h(2, 2);
  return {(h(0, 0) * x + h(0, 1) * y + h(0, 2)) / w, (h(1, 0) * x + h(1, 1) * y + h(1, 2)) / w};
}

bool convexQuad(const std::array<cv::Point2d, 4>& q) {
  int sign = 0;
  for (int i = 0; i < 4; ++i) {
    cv::Point2d a = q[(i + 1) % 4] - q[i], b = q[(i + 2) % 4] - q[(i + 1) % 4];
    double cross = a.x * b.y - a.y * b.x;
    if (std::abs(cross) < 1e-9) return false;
    int s = cross > 0 ? 1 : -1;
    if (sign != 0 && s != sign) return false;
    sign = s;
  }
  return true;
}

// Region index of a unit coordinate along one axis: -2 outside before, -1 quiet zone before, 0..n-1 cells,
// n quiet zone after, n + 1 outside after. Every region is an interval, so a 2-D region is a convex set in
// the pattern plane and stays convex in the image: if a pixel's four corners share a region, so does all of
// it.
int axisRegion(double u, int n, double q) {
  if (u < -q) return -2;
  if (u < 0) return -1;
  if (u < 1) return std::min(n - 1, static_cast<int>(u * n));
  if (u < 1 + q) return n;
  return n + 1;
}

// Even-odd rule: whether (x, y) lies inside the polygon.
bool insidePolygon(const std::vector<cv::Point2d>& v, double x, double y) {
  bool inside = false;
  for (std::size_t i = 0, j = v.size() - 1; i < v.size(); j = i++) {
    if ((v[i].y > y) != (v[j].y > y)) {
      const double xc = v[j].x + (y - v[j].y) * (v[i].x - v[j].x) / (v[i].y - v[j].y);
      if (x < xc) inside = !inside;
    }
  }
  return inside;
}

// Clips segment a-b to the box [x0, x1] x [y0, y1] (Liang-Barsky); false when nothing is left.
bool clipSegment(cv::Point2d& a, cv::Point2d& b, double x0, double y0, double x1, double y1) {
  const cv::Point2d d = b - a;
  double t0 = 0, t1 = 1;
  const double p[4] = {-d.x, d.x, -d.y, d.y};
  const double q[4] = {a.x - x0, x1 - a.x, a.y - y0, y1 - a.y};
  for (int i = 0; i < 4; ++i) {
    if (p[i] == 0) {
      if (q[i] < 0) return false;
      continue;
    }
    const double t = q[i] / p[i];
    if (p[i] < 0)
      t0 = std::max(t0, t);
    else
      t1 = std::min(t1, t);
    if (t0 > t1) return false;
  }
  const cv::Point2d a0 = a;
  a = a0 + t0 * d;
  b = a0 + t1 * d;
  return true;
}

struct Region {
  int iu, iv;
  bool operator==(const Region&) const = default;
};

}  // namespace

cv::Point2d diagonalIntersection(const std::array<cv::Point2d, 4>& c) {
  // Solve c0 + s (c2 - c0) = c1 + t (c3 - c1).
  cv::Point2d d1 = c[2] - c[0], d2 = c[3] - c[1], r = c[1] - c[0];
  double den = d1.x * d2.y - d1.y * d2.x;
  if (std::abs(den) < 1e-12) return (c[0] + c[1] + c[2] + c[3]) * 0.25;
  double s = (r.x * d2.y - r.y * d2.x) / den;
  return c[0] + s * d1;
}

RenderedFrame renderPatterns(cv::Size size, const std::vector<PlanarPattern>& patterns,
                             const RenderOptions& opt, const std::vector<FilledPolygon>& polygons) {
  if (size.width <= 0 || size.height <= 0) throw std::invalid_argument("renderPatterns: empty image size");
  if (opt.supersample < 1) throw std::invalid_argument("renderPatterns: supersample must be >= 1");
  const int w = size.width, h = size.height;
  // Scratch images kept per thread and reused frame after frame: a sim camera renders at its frame rate, and
  // fresh multi-megabyte buffers every frame cost more in page faults than the drawing itself.
  thread_local cv::Mat1f scene;
  thread_local cv::Mat1s owner;  // index of the pattern that owns each pixel centre
  scene.create(size);
  scene.setTo(static_cast<float>(opt.background));
  owner.create(size);
  owner.setTo(static_cast<short>(-1));
  RenderedFrame out;
  std::vector<long> drawn(patterns.size(), 0);  // pixel centres inside pattern + quiet zone when drawn
  std::vector<long> area(patterns.size(), 0);   // ... of which it still owns
  std::vector<int> truth_index(patterns.size(), -1);

  for (size_t k = 0; k < patterns.size(); ++k) {
    const PlanarPattern& p = patterns[k];
    if (p.cells.empty() || p.cells.type() != CV_8UC1)
      throw std::invalid_argument("renderPatterns: pattern " + std::to_string(k) +
                                  " has no CV_8UC1 cell grid");
    if (!convexQuad(p.corners_px))
      throw std::invalid_argument("renderPatterns: pattern " + std::to_string(k) +
                                  " is not a convex quadrilateral");
    const int nu = p.cells.cols, nv = p.cells.rows;
    const double qu = p.quiet_zone_cells / nu, qv = p.quiet_zone_cells / nv;
    cv::Matx33d to_image = unitSquareTo(p.corners_px);
    cv::Matx33d to_unit = to_image.inv();

    // Bounding box of the pattern with its quiet zone, in whole pixels.
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    const double ext[4][2] = {{-qu, -qv}, {1 + qu, -qv}, {1 + qu, 1 + qv}, {-qu, 1 + qv}};
    bool inside = true;
    for (auto& e : ext) {
      cv::Point2d c = apply(to_image, e[0], e[1]);
      x0 = std::min(x0, c.x), y0 = std::min(y0, c.y), x1 = std::max(x1, c.x), y1 = std::max(y1, c.y);
      if (c.x < -0.5 || c.y < -0.5 || c.x > w - 0.5 || c.y > h - 0.5) inside = false;
    }
    const int px0 = std::max(0, static_cast<int>(std::floor(x0 + 0.5)));
    const int py0 = std::max(0, static_cast<int>(std::floor(y0 + 0.5)));
    const int px1 = std::min(w - 1, static_cast<int>(std::ceil(x1 - 0.5)));
    const int py1 = std::min(h - 1, static_cast<int>(std::ceil(y1 - 0.5)));

    auto regionAt = [&](double x, double y) {
      cv::Point2d u = apply(to_unit, x, y);
      return Region{axisRegion(u.x, nu, qu), axisRegion(u.y, nv, qv)};
    };
    auto valueOf = [&](Region r, float underneath) -> float {
      if (r.iu < -1 || r.iu > nu || r.iv < -1 || r.iv > nv) return underneath;
      if (r.iu < 0 || r.iu >= nu || r.iv < 0 || r.iv >= nv) return static_cast<float>(p.paper);
      return p.cells.at<uchar>(r.iv, r.iu) >= 128 ? static_cast<float>(p.paper) : static_cast<float>(p.ink);
    };
    auto covered = [&](Region r) { return r.iu >= -1 && r.iu <= nu && r.iv >= -1 && r.iv <= nv; };

    if (px1 >= px0 && py1 >= py0) {
      // Regions at the pixel corners (x - 0.5, y - 0.5) of the box, shared between neighbouring pixels.
      const int cw = px1 - px0 + 2, ch = py1 - py0 + 2;
      std::vector<Region> corner(static_cast<size_t>(cw) * ch);
      for (int j = 0; j < ch; ++j)
        for (int i = 0; i < cw; ++i) corner[j * cw + i] = regionAt(px0 + i - 0.5, py0 + j - 0.5);
      const int s = opt.supersample;
      for (int y = py0; y <= py1; ++y) {
        float* row = scene.ptr<float>(y);
        short* own = owner.ptr<short>(y);
        for (int x = px0; x <= px1; ++x) {
          const int i = x - px0, j = y - py0;
          Region r00 = corner[j * cw + i], r10 = corner[j * cw + i + 1], r01 = corner[(j + 1) * cw + i],
                 r11 = corner[(j + 1) * cw + i + 1];
          if (covered(regionAt(x, y))) {
            if (own[x] >= 0) --area[own[x]];  // the earlier owner loses this pixel
            own[x] = static_cast<short>(k);
            ++area[k];
            ++drawn[k];
          }
          if (r00 == r10 && r00 == r01 && r00 == r11) {
            row[x] = valueOf(r00, row[x]);
            continue;
          }
          double sum = 0;
          for (int b = 0; b < s; ++b) {
            double sy = y - 0.5 + (b + 0.5) / s;
            for (int a = 0; a < s; ++a) sum += valueOf(regionAt(x - 0.5 + (a + 0.5) / s, sy), row[x]);
          }
          row[x] = static_cast<float>(sum / (s * s));
        }
      }
    }

    if (p.id >= 0) {
      MarkerTruth t;
      t.id = p.id;
      t.corners_px = p.corners_px;
      t.centre_px = apply(to_image, 0.5, 0.5);
      t.inside_image = inside;
      truth_index[k] = static_cast<int>(out.truth.size());
      out.truth.push_back(t);
    }
  }

  // The polygons, over everything. A pixel centre inside one is lost to the pattern that owned it.
  constexpr short kPolygonOwner = -2;
  for (std::size_t k = 0; k < polygons.size(); ++k) {
    const std::vector<cv::Point2d>& v = polygons[k].vertices_px;
    if (v.size() < 3)
      throw std::invalid_argument("renderPatterns: polygon " + std::to_string(k) + " has " +
                                  std::to_string(v.size()) + " vertices (needs >= 3)");
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (const auto& c : v) {
      if (!std::isfinite(c.x) || !std::isfinite(c.y))
        throw std::invalid_argument("renderPatterns: polygon " + std::to_string(k) +
                                    " has a non-finite vertex");
      x0 = std::min(x0, c.x), y0 = std::min(y0, c.y), x1 = std::max(x1, c.x), y1 = std::max(y1, c.y);
    }
    const int px0 = std::max(0, static_cast<int>(std::floor(std::max(x0, -1.0) + 0.5)));
    const int py0 = std::max(0, static_cast<int>(std::floor(std::max(y0, -1.0) + 0.5)));
    const int px1 = std::min(w - 1, static_cast<int>(std::ceil(std::min(x1, w + 1.0) - 0.5)));
    const int py1 = std::min(h - 1, static_cast<int>(std::ceil(std::min(y1, h + 1.0) - 0.5)));
    if (px1 < px0 || py1 < py0) continue;
    const float grey = static_cast<float>(polygons[k].grey);

    // Pixels an edge passes through are area-sampled, the others lie wholly inside or outside. An edge is
    // sampled every half pixel and the 3 x 3 pixels around each sample are marked: every pixel the edge
    // crosses holds an edge point within a quarter pixel of a sample, so it is the sample's or a neighbour.
    const int bw = px1 - px0 + 1, bh = py1 - py0 + 1;
    cv::Mat1b edge(bh, bw, static_cast<uchar>(0));
    for (std::size_t i = 0, j = v.size() - 1; i < v.size(); j = i++) {
      cv::Point2d a = v[j], b = v[i];
      if (!clipSegment(a, b, px0 - 1.5, py0 - 1.5, px1 + 1.5, py1 + 1.5)) continue;
      const int n = static_cast<int>(std::ceil(cv::norm(b - a) / 0.5)) + 1;
      for (int t = 0; t <= n; ++t) {
        const cv::Point2d c = a + (b - a) * (static_cast<double>(t) / n);
        const int cx = static_cast<int>(std::lround(c.x)) - px0,
                  cy = static_cast<int>(std::lround(c.y)) - py0;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx)
            if (cx + dx >= 0 && cx + dx < bw && cy + dy >= 0 && cy + dy < bh) edge(cy + dy, cx + dx) = 1;
      }
    }
    const int s = opt.supersample;
    for (int y = py0; y <= py1; ++y) {
      float* row = scene.ptr<float>(y);
      short* own = owner.ptr<short>(y);
      for (int x = px0; x <= px1; ++x) {
        const bool centre_in = insidePolygon(v, x, y);
        if (centre_in) {
          if (own[x] >= 0) --area[own[x]];
          own[x] = kPolygonOwner;
        }
        if (!edge(y - py0, x - px0)) {
          if (centre_in) row[x] = grey;
          continue;
        }
        double sum = 0;
        for (int b = 0; b < s; ++b) {
          const double sy = y - 0.5 + (b + 0.5) / s;
          for (int a = 0; a < s; ++a) sum += insidePolygon(v, x - 0.5 + (a + 0.5) / s, sy) ? grey : row[x];
        }
        row[x] = static_cast<float>(sum / (s * s));
      }
    }
  }

  // Visible fraction: pixel centres a pattern still owns at the end over those it covered when drawn.
  for (size_t k = 0; k < patterns.size(); ++k) {
    if (truth_index[k] < 0) continue;
    out.truth[truth_index[k]].visible_fraction = drawn[k] > 0 ? static_cast<double>(area[k]) / drawn[k] : 0.0;
  }

  // Light, blur, noise, quantise.
  if (opt.gain != 1.0 || opt.gain_x != 0.0 || opt.gain_y != 0.0) {
    for (int y = 0; y < h; ++y) {
      float* row = scene.ptr<float>(y);
      double gy = opt.gain_y * (static_cast<double>(y) / h - 0.5);
      for (int x = 0; x < w; ++x)
        row[x] = static_cast<float>(row[x] * opt.gain *
                                    (1 + opt.gain_x * (static_cast<double>(x) / w - 0.5) + gy));
    }
  }
  if (opt.blur_sigma_px > 0)
    cv::GaussianBlur(scene, scene, cv::Size(0, 0), opt.blur_sigma_px, 0, cv::BORDER_REPLICATE);
  if (opt.noise_sigma > 0) {
    thread_local cv::Mat1f noise;
    noise.create(size);
    cv::RNG rng(opt.seed);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, opt.noise_sigma);
    scene += noise;
  }
  scene.convertTo(out.image, CV_8U);  // rounds to nearest and saturates
  return out;
}

}  // namespace metabench::sim
