// Sub-pixel marker outline from border-edge samples (see edge_refine.h).
#include "analysis/tracking/edge_refine.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

namespace metabench::analysis::tracking {

namespace {

struct Line {
  cv::Point2d p;  // a point on the line
  cv::Point2d d;  // unit direction
};

bool intersect(const Line& a, const Line& b, cv::Point2d& out) {
  double den = a.d.x * b.d.y - a.d.y * b.d.x;
  if (std::abs(den) < 1e-9) return false;
  cv::Point2d r = b.p - a.p;
  double s = (r.x * b.d.y - r.y * b.d.x) / den;
  out = a.p + s * a.d;
  return true;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

bool insideForSampling(const cv::Mat& g, cv::Point2d p) {
  return p.x >= 0 && p.y >= 0 && p.x <= g.cols - 1 && p.y <= g.rows - 1;
}

// One sample position along an edge and what was measured there.
struct EdgeSample {
  double t = 0;  // px along the edge from its start corner
  bool valid = false;
  double offset = 0;  // step location along the outward normal (px), relative to the current line
  double lo = 0, hi = 0;
  double trapezoid = 0;  // trapezoid sum of the profile over the integration window
  // Extremes of the profile away from the step (|s| >= 2 px): what lies there must be plain ink or paper.
  double in_min = 0, in_max = 0, out_min = 0, out_max = 0;
};

// y = alpha + beta * t through the samples, robust to a minority of outliers: the best of a few two-point
// candidates by inlier count, then least squares on its inliers.
struct LineFit {
  double alpha = 0, beta = 0;
  int inliers = 0;
  double rms = 0;
  double t_first = 0, t_last = 0;  // extent of the inliers along the edge
};

LineFit robustLine(const std::vector<EdgeSample>& s, double tol) {  // tol: starting inlier band (px)
  std::vector<int> idx;
  for (int i = 0; i < static_cast<int>(s.size()); ++i)
    if (s[i].valid) idx.push_back(i);
  LineFit best;
  if (idx.size() < 2) return best;
  const int n = static_cast<int>(idx.size());
  auto countIn = [&](double a, double b) {
    int c = 0;
    for (int i : idx) c += std::abs(s[i].offset - (a + b * s[i].t)) <= tol;
    return c;
  };
  // Candidates: pairs from the first and last thirds (long baselines), plus the flat median line.
  double ba = median([&] {
    std::vector<double> v;
    for (int i : idx) v.push_back(s[i].offset);
    return v;
  }());
  double bestA = ba, bestB = 0;
  int bestCount = countIn(ba, 0);
  const int third = std::max(1, n / 3);
  for (int p = 0; p < 5; ++p) {
    for (int q = 0; q < 5; ++q) {
      int i = idx[std::min(n - 1, p * third / 5)], j = idx[std::max(0, n - 1 - q * third / 5)];
      if (s[j].t - s[i].t < 1e-6) continue;
      double b = (s[j].offset - s[i].offset) / (s[j].t - s[i].t);
      double a = s[i].offset - b * s[i].t;
      int c = countIn(a, b);
      if (c > bestCount) bestCount = c, bestA = a, bestB = b;
    }
  }
  // Least squares on the inliers, twice (the inlier set can grow once the line settles); then twice more with
  // the tolerance narrowed to the samples' own scatter, so that a run of samples biased by something next to
  // the edge (an occluder's corner) cannot tilt the line while staying inside the wide starting tolerance.
  double a = bestA, b = bestB;
  for (int round = 0; round < 4; ++round) {
    if (round == 2) {
      std::vector<double> res;
      for (int i : idx) {
        double r = std::abs(s[i].offset - (a + b * s[i].t));
        if (r <= tol) res.push_back(r);
      }
      if (res.size() >= 5) tol = std::clamp(3.5 * 1.4826 * median(res), 0.4 * tol, tol);
    }
    double sw = 0, st = 0, sy = 0, stt = 0, sty = 0;
    for (int i : idx) {
      double r = s[i].offset - (a + b * s[i].t);
      if (std::abs(r) > tol) continue;
      sw += 1, st += s[i].t, sy += s[i].offset, stt += s[i].t * s[i].t, sty += s[i].t * s[i].offset;
    }
    double den = sw * stt - st * st;
    if (sw < 2 || std::abs(den) < 1e-12) break;
    b = (sw * sty - st * sy) / den;
    a = (sy - b * st) / sw;
  }
  best.alpha = a, best.beta = b;
  double ss = 0;
  for (int i : idx) {
    double r = s[i].offset - (a + b * s[i].t);
    if (std::abs(r) <= tol) ++best.inliers, ss += r * r;
  }
  best.rms = best.inliers > 0 ? std::sqrt(ss / best.inliers) : 0;
  best.t_first = 1e300, best.t_last = -1e300;
  for (int i : idx) {
    if (std::abs(s[i].offset - (a + b * s[i].t)) > tol) continue;
    best.t_first = std::min(best.t_first, s[i].t), best.t_last = std::max(best.t_last, s[i].t);
  }
  return best;
}

}  // namespace

double sampleBilinear(const cv::Mat& g, double x, double y) {
  int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  x0 = std::min(x0, g.cols - 2), y0 = std::min(y0, g.rows - 2);
  double fx = x - x0, fy = y - y0;
  const uchar* r0 = g.ptr<uchar>(y0) + x0;
  const uchar* r1 = r0 + g.step[0];
  double top = r0[0] + fx * (r0[1] - r0[0]);
  double bot = r1[0] + fx * (r1[1] - r1[0]);
  return top + fy * (bot - top);
}

cv::Point2d quadCentre(const std::array<cv::Point2d, 4>& c) {
  Line a{c[0], c[2] - c[0]}, b{c[1], c[3] - c[1]};
  cv::Point2d out;
  if (!intersect(a, b, out)) return (c[0] + c[1] + c[2] + c[3]) * 0.25;
  return out;
}

RefinedMarker refineMarkerEdges(const cv::Mat& grey, const std::array<cv::Point2d, 4>& start, int grid_cells,
                                const RefineSettings& cfg, const cv::Mat* pattern_) {
  RefinedMarker out;
  out.corners = start;
  if (grey.empty() || grey.type() != CV_8UC1 || grey.cols < 2 || grey.rows < 2 || grid_cells < 3) {
    out.reject_reason = "bad input (need a CV_8UC1 image and >= 3 cells)";
    return out;
  }
  std::array<cv::Point2d, 4> c = start;
  double side = 0;
  for (int i = 0; i < 4; ++i) side += cv::norm(c[(i + 1) % 4] - c[i]) / 4;
  const double cell = side / grid_cells;
  // Levels are read half a cell either side of the edge (the black border cell and the white quiet zone);
  // the step is located by integrating the profile between them.
  const double level_s = std::clamp(0.5 * cell, 1.5, 4.0);
  const double h = 0.5;
  const int half = static_cast<int>(std::round((level_s + 0.5) / h));
  const int nprof = 2 * half + 1;
  const double coarse_r = std::clamp(1.2 * cell, 2.0, std::max(2.0, cfg.max_shift_px));

  std::array<Line, 4> lines;
  std::vector<double> prof(static_cast<size_t>(std::max(nprof, 2 * static_cast<int>(coarse_r / h) + 3)));
  double worst_support = 1, worst_rms = 0;
  std::vector<double> all_lo, all_hi;

  for (int pass = 0; pass <= cfg.iterations; ++pass) {
    const bool coarse = pass == 0;
    cv::Point2d centroid = (c[0] + c[1] + c[2] + c[3]) * 0.25;
    worst_support = 1, worst_rms = 0;
    all_lo.clear(), all_hi.clear();
    for (int e = 0; e < 4; ++e) {
      cv::Point2d a = c[e], b = c[(e + 1) % 4];
      double len = cv::norm(b - a);
      if (len < 4) {
        out.reject_reason = "edge " + std::to_string(e) + " shorter than 4 px";
        return out;
      }
      cv::Point2d d = (b - a) / len;
      cv::Point2d n(-d.y, d.x);
      if (n.dot((a + b) * 0.5 - centroid) < 0) n = -n;
      const double margin = level_s + 2.0;
      // One sample per pixel of edge, at most kMaxSamples (beyond that the line is noise-limited by the
      // profile, not by the count, and time grows with the marker).
      constexpr int kMaxSamples = 48;
      const double usable = len - 2 * margin;
      const int count = std::min(kMaxSamples, static_cast<int>(std::floor(usable)) + 1);
      if (count < 5) {
        out.reject_reason = "marker too small for edge sampling";
        return out;
      }
      const double stride = count > 1 ? std::max(1.0, usable / (count - 1)) : 1.0;
      const double t0 = 0.5 * (len - (count - 1) * stride);
      std::vector<EdgeSample> samples(count);
      const int j0 = half - static_cast<int>(std::round(level_s / h)), j1 = 2 * half - j0;
      for (int k = 0; k < count; ++k) {
        EdgeSample& s = samples[k];
        s.t = t0 + k * stride;
        cv::Point2d base = a + s.t * d;
        if (coarse) {
          // Strongest dark-to-light step along the outward normal.
          const int m = static_cast<int>(coarse_r / h) + 1;
          cv::Point2d p0 = base - (m * h) * n, p1 = base + (m * h) * n;
          if (!insideForSampling(grey, p0) || !insideForSampling(grey, p1)) continue;
          for (int j = 0; j <= 2 * m; ++j) {
            cv::Point2d p = base + ((j - m) * h) * n;
            prof[j] = sampleBilinear(grey, p.x, p.y);
          }
          int best = -1;
          double best_g = cfg.min_contrast / 3;
          for (int j = 1; j < 2 * m; ++j) {
            // Central difference over one pixel (two half-pixel steps).
            double gval = j >= 1 && j + 1 <= 2 * m ? prof[j + 1] - prof[j - 1] : 0;
            if (gval > best_g) best_g = gval, best = j;
          }
          if (best < 2 || best > 2 * m - 2) continue;
          double gm = prof[best] - prof[best - 2], g0 = best_g, gp = prof[best + 2] - prof[best];
          double den = gm - 2 * g0 + gp;
          double frac = std::abs(den) > 1e-9 ? 0.5 * (gm - gp) / den : 0;
          s.offset = ((best - m) + std::clamp(frac, -1.0, 1.0)) * h;
          s.valid = true;
        } else {
          cv::Point2d p0 = base - (half * h) * n, p1 = base + (half * h) * n;
          if (!insideForSampling(grey, p0) || !insideForSampling(grey, p1)) continue;
          for (int j = 0; j < nprof; ++j) {
            cv::Point2d p = base + ((j - half) * h) * n;
            prof[j] = sampleBilinear(grey, p.x, p.y);
          }
          s.trapezoid = 0;
          for (int j = j0; j <= j1; ++j) s.trapezoid += (j == j0 || j == j1) ? 0.5 * prof[j] : prof[j];
          s.in_min = s.out_min = 1e9, s.in_max = s.out_max = -1e9;
          const int flat = static_cast<int>(std::ceil(2.0 / h));
          for (int j = 0; j <= half - flat; ++j)
            s.in_min = std::min(s.in_min, prof[j]), s.in_max = std::max(s.in_max, prof[j]);
          for (int j = half + flat; j < nprof; ++j)
            s.out_min = std::min(s.out_min, prof[j]), s.out_max = std::max(s.out_max, prof[j]);
          s.lo = (prof[0] + prof[1] + prof[2]) / 3;
          s.hi = (prof[nprof - 1] + prof[nprof - 2] + prof[nprof - 3]) / 3;
          s.valid = s.hi - s.lo >= cfg.min_contrast;
        }
      }

      if (!coarse) {
        // Edge levels: a straight-line fit along the edge through the samples with typical levels
        // (illumination varies smoothly; an occluder changes the levels abruptly and is left out).
        std::vector<double> los, his;
        for (auto& s : samples)
          if (s.valid) los.push_back(s.lo), his.push_back(s.hi);
        if (los.size() < 5) {
          out.reject_reason = "edge " + std::to_string(e) + " has no contrast";
          return out;
        }
        double lo_med = median(los), hi_med = median(his), dmed = hi_med - lo_med;
        double sw = 0, st = 0, stt = 0, sl = 0, stl = 0, sh = 0, sth = 0;
        for (auto& s : samples) {
          if (!s.valid) continue;
          if (std::abs(s.lo - lo_med) > 0.2 * dmed || std::abs(s.hi - hi_med) > 0.2 * dmed) {
            s.valid = false;
            continue;
          }
          sw += 1, st += s.t, stt += s.t * s.t, sl += s.lo, stl += s.t * s.lo, sh += s.hi, sth += s.t * s.hi;
        }
        double den = sw * stt - st * st;
        double lb = 0, la = lo_med, hb = 0, ha = hi_med;
        if (sw >= 5 && std::abs(den) > 1e-9) {
          lb = (sw * stl - st * sl) / den, la = (sl - lb * st) / sw;
          hb = (sw * sth - st * sh) / den, ha = (sh - hb * st) / sw;
        }
        all_lo.push_back(lo_med), all_hi.push_back(hi_med);
        for (auto& s : samples) {
          if (!s.valid) continue;
          double lo = la + lb * s.t, hi = ha + hb * s.t, dl = hi - lo;
          // Something that is neither ink nor paper within the window (an occluder's edge next to the
          // marker's) would bias the integral: such samples are left out.
          const double flat_tol = 0.15 * dl;
          if (s.in_max > lo + flat_tol || s.in_min < lo - flat_tol || s.out_min < hi - flat_tol ||
              s.out_max > hi + flat_tol) {
            s.valid = false;
            continue;
          }
          // Integrate the normalised profile over [-level_s, +level_s]: for a step at e it is level_s - e.
          double area = (s.trapezoid - lo * (j1 - j0)) / dl;
          area *= h;
          double extent = (j1 - half) * h;
          s.offset = extent - area;
          if (std::abs(s.offset) > extent - 0.25) s.valid = false;
        }
      }

      const double tol = coarse ? 0.75 : 0.35;
      LineFit fit = robustLine(samples, tol);
      double support = static_cast<double>(fit.inliers) / count;
      if (!coarse) {
        worst_support = std::min(worst_support, support);
        worst_rms = std::max(worst_rms, fit.rms);
      }
      // Both ends of every edge must be seen: a corner under an occluder would only be extrapolated.
      const double span = samples.back().t - samples.front().t;
      if (!coarse && fit.inliers > 0 &&
          (fit.t_first - samples.front().t > 0.12 * span || samples.back().t - fit.t_last > 0.12 * span)) {
        out.reject_reason = "edge " + std::to_string(e) + ": one end is not seen (corner covered?)";
        return out;
      }
      if (support < cfg.min_edge_support) {
        out.reject_reason = "edge " + std::to_string(e) + ": only " +
                            std::to_string(static_cast<int>(support * 100)) +
                            " % of samples agree (occluded or out of view)";
        return out;
      }
      cv::Point2d pa = a + fit.alpha * n;
      cv::Point2d pb = a + len * d + (fit.alpha + fit.beta * len) * n;
      cv::Point2d dir = pb - pa;
      lines[e] = Line{pa, dir / cv::norm(dir)};
    }
    std::array<cv::Point2d, 4> next;
    for (int i = 0; i < 4; ++i) {
      if (!intersect(lines[(i + 3) % 4], lines[i], next[i])) {
        out.reject_reason = "adjacent edges are parallel";
        return out;
      }
    }
    c = next;
  }

  for (int i = 0; i < 4; ++i) {
    if (cv::norm(c[i] - start[i]) > cfg.max_shift_px + 1.5 * cell) {
      out.reject_reason = "corner " + std::to_string(i) + " moved too far from its start";
      return out;
    }
  }
  // The black border must be one cell wide wherever a white data cell adjoins it. An occluder's white margin
  // lying over the border makes a straight, well-contrasted step of its own, but one that is too close to the
  // inner cells; this is what tells the two apart.
  {
    const int g = grid_cells;
    std::vector<double> lo_v = all_lo, hi_v = all_hi;
    const double ink = median(lo_v), paper = median(hi_v);
    const double cell_now = [&] {
      double sd = 0;
      for (int i = 0; i < 4; ++i) sd += cv::norm(c[(i + 1) % 4] - c[i]) / 4;
      return sd / g;
    }();
    const double ext = std::clamp(0.45 * cell_now, 1.0, 4.0);
    const int hs = static_cast<int>(std::round(ext / h));
    cv::Point2d centroid = (c[0] + c[1] + c[2] + c[3]) * 0.25;
    for (int e = 0; e < 4 && pattern_ != nullptr; ++e) {
      cv::Point2d a = c[e], b = c[(e + 1) % 4];
      double len = cv::norm(b - a);
      cv::Point2d d = (b - a) / len, n(-d.y, d.x);
      if (n.dot((a + b) * 0.5 - centroid) < 0) n = -n;
      std::vector<double> dev;
      for (int k = 1; k <= g - 2; ++k) {
        int row, col;
        switch (e) {
          case 0:
            row = 1, col = k;
            break;
          case 1:
            row = k, col = g - 2;
            break;
          case 2:
            row = g - 2, col = g - 1 - k;
            break;
          default:
            row = g - 1 - k, col = 1;
            break;
        }
        if (pattern_->at<uchar>(row, col) < 128) continue;
        for (double f = 0.3; f <= 0.71; f += 0.1) {
          cv::Point2d base = a + ((k + f) / g * len) * d - cell_now * n;  // on the expected inner boundary
          cv::Point2d p0 = base - ((hs + 1) * h) * n, p1 = base + ((hs + 1) * h) * n;
          if (!insideForSampling(grey, p0) || !insideForSampling(grey, p1)) continue;
          // Walking inward (-n) from the border into the white cell is a dark-to-light step.
          double area = 0;
          for (int j = -hs; j <= hs; ++j) {
            cv::Point2d p = base - (j * h) * n;
            double v = (sampleBilinear(grey, p.x, p.y) - ink) / (paper - ink);
            area += (j == -hs || j == hs) ? 0.5 * v : v;
          }
          dev.push_back(hs * h - area * h);  // > 0: the border looks thinner than one cell
        }
      }
      if (dev.size() < 3) continue;
      double md = median(dev);
      if (std::abs(md) > std::max(0.35, 0.06 * cell_now)) {
        out.reject_reason = "edge " + std::to_string(e) + ": border is " + std::to_string(md) +
                            " px off one cell wide (covered by something light?)";
        return out;
      }
    }
  }
  // Every boundary between two cells of different colour must lie where the outline's homography puts it. An
  // outline with one edge pulled onto an occluder's margin maps the inner grid up to a cell off on that side.
  if (pattern_ != nullptr) {
    const int g = grid_cells;
    std::vector<double> lo_v = all_lo, hi_v = all_hi;
    const double ink = median(lo_v), paper = median(hi_v);
    std::array<cv::Point2f, 4> src = {cv::Point2f(0, 0), cv::Point2f(1, 0), cv::Point2f(1, 1),
                                      cv::Point2f(0, 1)};
    std::array<cv::Point2f, 4> dst;
    for (int i = 0; i < 4; ++i) dst[i] = cv::Point2f(static_cast<float>(c[i].x), static_cast<float>(c[i].y));
    const cv::Matx33d hm = cv::getPerspectiveTransform(src.data(), dst.data());
    auto map = [&](double u, double v) {
      double w = hm(2, 0) * u + hm(2, 1) * v + hm(2, 2);
      return cv::Point2d((hm(0, 0) * u + hm(0, 1) * v + hm(0, 2)) / w,
                         (hm(1, 0) * u + hm(1, 1) * v + hm(1, 2)) / w);
    };
    double side_now = 0;
    for (int i = 0; i < 4; ++i) side_now += cv::norm(c[(i + 1) % 4] - c[i]) / 4;
    const double cell_now = side_now / g;
    const double ext = std::clamp(0.4 * cell_now, 1.0, 4.0);
    const int hs = static_cast<int>(std::round(ext / h));
    const double tol = std::max(0.3, 0.08 * cell_now);
    int checked = 0, agree = 0;
    auto check = [&](cv::Point2d base,
                     cv::Point2d dir) {  // dir: unit, pointing from the dark cell to the light one
      cv::Point2d p0 = base - ((hs + 1) * h) * dir, p1 = base + ((hs + 1) * h) * dir;
      if (!insideForSampling(grey, p0) || !insideForSampling(grey, p1)) return;
      double area = 0;
      for (int j = -hs; j <= hs; ++j) {
        cv::Point2d p = base + (j * h) * dir;
        double v = (sampleBilinear(grey, p.x, p.y) - ink) / (paper - ink);
        area += (j == -hs || j == hs) ? 0.5 * v : v;
      }
      double dev = hs * h - area * h;
      ++checked;
      agree += std::abs(dev) <= tol;
    };
    for (int r = 0; r < g; ++r) {
      for (int q = 0; q + 1 < g; ++q) {
        // Vertical boundary between (r, q) and (r, q + 1); horizontal one between (q, r) and (q + 1, r).
        for (int orient = 0; orient < 2; ++orient) {
          bool a_white = (orient == 0 ? pattern_->at<uchar>(r, q) : pattern_->at<uchar>(q, r)) >= 128;
          bool b_white = (orient == 0 ? pattern_->at<uchar>(r, q + 1) : pattern_->at<uchar>(q + 1, r)) >= 128;
          if (a_white == b_white) continue;
          for (double f = 0.3; f <= 0.71; f += 0.2) {
            double bu = orient == 0 ? (q + 1.0) / g : (r + f) / g;
            double bv = orient == 0 ? (r + f) / g : (q + 1.0) / g;
            cv::Point2d base = map(bu, bv);
            double eps = 0.25 / g;
            cv::Point2d step =
                orient == 0 ? map(bu + eps, bv) - map(bu - eps, bv) : map(bu, bv + eps) - map(bu, bv - eps);
            step *= 1.0 / cv::norm(step);
            check(base, a_white ? -step : step);
          }
        }
      }
    }
    if (checked >= 6 && agree < 0.8 * checked) {
      out.reject_reason = "inner cell boundaries off the outline's grid (" + std::to_string(checked - agree) +
                          " of " + std::to_string(checked) + "): partly covered?";
      return out;
    }
  }
  if (worst_rms > cfg.max_line_rms_px) {
    out.reject_reason = "edge samples scatter " + std::to_string(worst_rms) + " px about their line";
    return out;
  }
  out.ok = true;
  out.corners = c;
  out.centre = quadCentre(c);
  out.ink = median(all_lo);
  out.paper = median(all_hi);
  out.min_support = worst_support;
  out.line_rms_px = worst_rms;
  out.side_px = 0;
  for (int i = 0; i < 4; ++i) out.side_px += cv::norm(c[(i + 1) % 4] - c[i]) / 4;
  return out;
}

int countCellMismatches(const cv::Mat& grey, const std::array<cv::Point2d, 4>& corners,
                        const cv::Mat& pattern, double ink, double paper) {
  const int g = pattern.rows;
  std::array<cv::Point2f, 4> src = {cv::Point2f(0, 0), cv::Point2f(1, 0), cv::Point2f(1, 1),
                                    cv::Point2f(0, 1)};
  std::array<cv::Point2f, 4> dst;
  for (int i = 0; i < 4; ++i)
    dst[i] = cv::Point2f(static_cast<float>(corners[i].x), static_cast<float>(corners[i].y));
  cv::Matx33d hm = cv::getPerspectiveTransform(src.data(), dst.data());
  const double mid = 0.5 * (ink + paper);
  int mismatches = 0;
  for (int r = 0; r < g; ++r) {
    for (int q = 0; q < g; ++q) {
      double sum = 0;
      int n = 0;
      bool outside = false;
      for (int a = 0; a < 3 && !outside; ++a) {
        for (int b = 0; b < 3; ++b) {
          double u = (q + 0.3 + 0.2 * b) / g, v = (r + 0.3 + 0.2 * a) / g;
          double w = hm(2, 0) * u + hm(2, 1) * v + hm(2, 2);
          double x = (hm(0, 0) * u + hm(0, 1) * v + hm(0, 2)) / w,
                 y = (hm(1, 0) * u + hm(1, 1) * v + hm(1, 2)) / w;
          if (x < 0 || y < 0 || x > grey.cols - 1 || y > grey.rows - 1) {
            outside = true;
            break;
          }
          sum += sampleBilinear(grey, x, y), ++n;
        }
      }
      bool white = !outside && sum / n > mid;
      if (outside || white != (pattern.at<uchar>(r, q) >= 128)) ++mismatches;
    }
  }
  return mismatches;
}

}  // namespace metabench::analysis::tracking
