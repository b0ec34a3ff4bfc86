// Axes, ticks, grids, broken lines, legends, label layout and number formats of report pictures.
#include "analysis/report/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace metabench::analysis::plot {

namespace {

using draw::Anchor;
using draw::Point;
using draw::Stroke;

std::string format(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

// 1, 20, 500, 1k, 20k, 1M, ... for the values of a log axis (whole numbers from 1 up, or decimals below).
std::string logLabel(double v) {
  if (v < 1) return format("%g", v);
  if (v < 1e3) return format("%.0f", v);
  if (v < 1e6) return format("%gk", v / 1e3);
  if (v < 1e9) return format("%gM", v / 1e6);
  return format("%gG", v / 1e9);
}

}  // namespace

// Tick step: 1, 2 or 5 × 10^k giving about `target` intervals.
double niceStep(double range, int target) {
  if (!(range > 0)) return 1;
  const double raw = range / target;
  const double mag = std::pow(10, std::floor(std::log10(raw)));
  const double f = raw / mag;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * mag;
}

std::string linearLabel(double v, double step) {
  if (std::abs(v) < step * 1e-6) v = 0;
  const int decimals = std::max(0, static_cast<int>(-std::floor(std::log10(step) + 1e-9)));
  return format(("%." + std::to_string(decimals) + "f").c_str(), v);
}

double Axis::map(double v) const {
  if (!std::isfinite(v)) return NAN;
  if (log) {
    if (v <= 0) return NAN;
    return px_lo + (std::log10(v) - std::log10(lo)) / (std::log10(hi) - std::log10(lo)) * (px_hi - px_lo);
  }
  return px_lo + (v - lo) / (hi - lo) * (px_hi - px_lo);
}

Axis linearAxis(const std::vector<double>& values, double px_lo, double px_hi, bool from_zero, double pad) {
  double lo = INFINITY, hi = -INFINITY;
  for (double v : values) {
    if (!std::isfinite(v)) continue;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  if (!(lo <= hi)) lo = hi = 0;
  if (from_zero) {
    lo = std::min(lo, 0.0);
    hi = std::max(hi, 0.0);
  }
  if (hi - lo <= 0) {
    // One value (or none; with `from_zero`, only zeros): a unit range on the positive side of zero, or half
    // the value's size around it.
    const double half = lo != 0 ? 0.5 * std::abs(lo) : 0.5;
    if (from_zero) {
      hi = 1;
    } else {
      lo -= half;
      hi += half;
    }
  }
  const double r = hi - lo;
  // A bound at zero stays there: a quantity that is never negative starts at the axis.
  if (!(from_zero && lo == 0)) lo -= pad * r;
  if (!(from_zero && hi == 0)) hi += pad * r;
  return {lo, hi, px_lo, px_hi, false};
}

Axis logAxisFromOne(double max_value, double px_lo, double px_hi) {
  double hi = 10;
  if (std::isfinite(max_value) && max_value > 10) {
    const double mag = std::pow(10, std::floor(std::log10(max_value)));
    hi = mag;
    for (double f : {1.0, 2.0, 5.0, 10.0}) {
      if (f * mag >= max_value * (1 - 1e-12)) {
        hi = f * mag;
        break;
      }
    }
  }
  return {1, hi, px_lo, px_hi, true};
}

std::vector<Tick> ticks(const Axis& a, int target) {
  std::vector<Tick> out;
  if (!a.log) return ticksEvery(a, niceStep(a.hi - a.lo, target));
  const bool fine = std::log10(a.hi / a.lo) <= 2 + 1e-9;
  for (double decade = std::pow(10, std::floor(std::log10(a.lo) + 1e-9)); decade <= a.hi * (1 + 1e-9);
       decade *= 10) {
    for (int k = 1; k <= 9; ++k) {
      const double v = decade * k;
      if (v < a.lo * (1 - 1e-9) || v > a.hi * (1 + 1e-9)) continue;
      const bool labelled = k == 1 || (fine && (k == 2 || k == 5));
      out.push_back({v, labelled ? logLabel(v) : std::string()});
    }
  }
  return out;
}

std::vector<Tick> ticksEvery(const Axis& a, double step) {
  std::vector<Tick> out;
  if (!(step > 0) || !std::isfinite(step) || a.log) return out;
  for (double v = std::ceil(a.lo / step - 1e-9) * step; v <= a.hi + 1e-9 * step; v += step)
    out.push_back({v, linearLabel(v, step)});
  return out;
}

void drawGrid(draw::Canvas& c, const Frame& f, const Axis& x, const Axis& y, const Style& s) {
  drawGrid(c, f, x, y, ticks(x), ticks(y, std::max(3, static_cast<int>(f.h / 40))), s);
}

void drawGrid(draw::Canvas& c, const Frame& f, const Axis& x, const Axis& y, const std::vector<Tick>& x_ticks,
              const std::vector<Tick>& y_ticks, const Style& s) {
  for (const Tick& t : x_ticks) {
    const double px = x.map(t.value);
    if (!(px >= f.x - 0.5 && px <= f.right() + 0.5)) continue;
    const bool major = !t.label.empty();
    c.polyline({{px, f.y}, {px, f.bottom()}}, {major ? s.grid : s.minor_grid, 1});
    c.polyline({{px, f.bottom()}, {px, f.bottom() + (major ? 5 : 3)}}, {s.grey, 1});
    if (major) c.text(px, f.bottom() + 8 + s.tick_size, t.label, s.tick_size, s.grey, Anchor::kMiddle);
  }
  for (const Tick& t : y_ticks) {
    const double py = y.map(t.value);
    if (!(py >= f.y - 0.5 && py <= f.bottom() + 0.5)) continue;
    const bool major = !t.label.empty();
    c.polyline({{f.x, py}, {f.right(), py}}, {major ? s.grid : s.minor_grid, 1});
    c.polyline({{f.x - (major ? 5 : 3), py}, {f.x, py}}, {s.grey, 1});
    if (major) c.text(f.x - 9, py + 4, t.label, s.tick_size, s.grey, Anchor::kEnd);
  }
  if (!y.log && y.lo < 0 && y.hi > 0) {
    const double zero = y.map(0);
    c.polyline({{f.x, zero}, {f.right(), zero}}, {s.frame, 1.2});
  }
  const Stroke frame{s.frame, 1};
  c.rect(f.x, f.y, f.w, f.h, nullptr, &frame);
}

void drawAxisTitles(draw::Canvas& c, const Frame& f, const std::string& x_title, const std::string& y_title,
                    const Style& s) {
  if (!x_title.empty())
    c.text(f.x + f.w / 2, f.bottom() + 2 * s.tick_size + 20, x_title, s.title_size, s.ink, Anchor::kMiddle);
  if (!y_title.empty())
    c.text(f.x - 54, f.y + f.h / 2, y_title, s.title_size, s.ink, Anchor::kMiddle, false, true);
}

void drawBrokenLine(draw::Canvas& c, const std::vector<Point>& points, const Stroke& stroke) {
  std::vector<Point> piece;
  auto flush = [&] {
    if (piece.size() == 1)
      c.circle(piece[0].x, piece[0].y, std::max(3.0, 1.6 * stroke.width), stroke.color, nullptr);
    if (piece.size() >= 2) c.polyline(piece, stroke);
    piece.clear();
  };
  for (const Point& p : points) {
    if (std::isfinite(p.x) && std::isfinite(p.y)) {
      piece.push_back(p);
    } else {
      flush();
    }
  }
  flush();
}

void drawMarker(draw::Canvas& c, double x, double y, const draw::Color& color) {
  c.polyline({{x - 4, y - 3.5}, {x + 4, y - 3.5}, {x, y + 3.5}, {x - 4, y - 3.5}}, {color, 1.6});
}

void drawDot(draw::Canvas& c, double x, double y, const draw::Color& color, bool filled, double r) {
  const draw::Color white{255, 255, 255};
  if (filled) {
    const Stroke ring{white, 1.5};
    c.circle(x, y, r, color, &ring);
  } else {
    const Stroke ring{color, 1.8};
    c.circle(x, y, r, white, &ring);
  }
}

namespace {

void drawSample(draw::Canvas& c, double x, double y, const LegendEntry& e) {
  switch (e.sample) {
    case LegendSample::kLine: c.polyline({{x, y - 4}, {x + 28, y - 4}}, {e.color, 2.2, e.dashed}); break;
    case LegendSample::kTriangle: drawMarker(c, x + 14, y - 4, e.color); break;
    case LegendSample::kDot: drawDot(c, x + 14, y - 4, e.color, true); break;
    case LegendSample::kRing: drawDot(c, x + 14, y - 4, e.color, false); break;
  }
}

}  // namespace

double drawLegendRow(draw::Canvas& c, double x, double y, const std::vector<LegendEntry>& entries,
                     const Style& s) {
  for (const auto& e : entries) {
    drawSample(c, x, y, e);
    c.text(x + 34, y, e.label, s.tick_size, s.ink, Anchor::kStart);
    x += 34 + c.textWidth(e.label, s.tick_size) + 20;
  }
  return x;
}

double drawLegendColumn(draw::Canvas& c, double x, double y, const std::vector<LegendEntry>& entries,
                        double line_h, const Style& s) {
  for (const auto& e : entries) {
    drawSample(c, x, y, e);
    c.text(x + 34, y, e.label, s.tick_size, s.ink, Anchor::kStart);
    y += line_h;
  }
  return y;
}

double drawTable(draw::Canvas& c, double x, double y, const std::vector<TableColumn>& columns,
                 const std::vector<std::vector<TableCell>>& rows, double row_h, const Style& s) {
  const draw::Color head{233, 236, 239}, shade{246, 248, 250};
  double width = 0;
  for (const auto& col : columns) width += col.width;
  // The x where a cell's text is anchored in column `i`.
  auto at = [&](std::size_t i) {
    double left = x;
    for (std::size_t j = 0; j < i; ++j) left += columns[j].width;
    const auto& col = columns[i];
    return col.anchor == Anchor::kStart ? left + 8
           : col.anchor == Anchor::kEnd ? left + col.width - 8
                                        : left + col.width / 2;
  };
  const double baseline = row_h / 2 + 0.35 * s.tick_size;
  c.rect(x, y, width, row_h, &head, nullptr);
  for (std::size_t i = 0; i < columns.size(); ++i)
    c.text(at(i), y + baseline, columns[i].header, s.tick_size, columns[i].header_color.value_or(s.ink),
           columns[i].anchor, true);
  double row_y = y + row_h;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (r % 2 == 1) c.rect(x, row_y, width, row_h, &shade, nullptr);
    for (std::size_t i = 0; i < columns.size() && i < rows[r].size(); ++i) {
      const TableCell& cell = rows[r][i];
      if (cell.fill) {
        double left = x;
        for (std::size_t j = 0; j < i; ++j) left += columns[j].width;
        c.rect(left + 2, row_y + 2, columns[i].width - 4, row_h - 4, &*cell.fill, nullptr);
      }
      c.text(at(i), row_y + baseline, cell.text, s.tick_size, cell.color.value_or(s.ink), columns[i].anchor,
             cell.bold);
    }
    row_y += row_h;
  }
  const Stroke border{s.frame, 1};
  c.rect(x, y, width, row_y - y, nullptr, &border);
  return row_y;
}

bool Box::overlaps(const Box& o, double pad) const {
  return x0 < o.x1 + pad && o.x0 < x1 + pad && y0 < o.y1 + pad && o.y0 < y1 + pad;
}

double Box::overlapArea(const Box& o) const {
  return std::max(0.0, std::min(x1, o.x1) - std::max(x0, o.x0)) *
         std::max(0.0, std::min(y1, o.y1) - std::max(y0, o.y0));
}

Box LabelLayout::boxOf(const LabelSpot& k, const std::string& label, double size, bool bold) const {
  const double w = c_.textWidth(label, size, bold);
  const double x0 = k.anchor == Anchor::kStart ? k.x : k.anchor == Anchor::kMiddle ? k.x - w / 2 : k.x - w;
  return {x0, k.y - 0.8 * size, x0 + w, k.y + 0.25 * size};
}

namespace {

// The nearest point of `b` to `p` (`p` itself when inside).
Point nearestOn(const Box& b, const Point& p) {
  return {std::clamp(p.x, b.x0, b.x1), std::clamp(p.y, b.y0, b.y1)};
}

// Points every `step` px along a segment, from `gap` after its start to its end.
std::vector<Point> along(const Point& a, const Point& b, double gap, double step) {
  std::vector<Point> out;
  const double len = std::hypot(b.x - a.x, b.y - a.y);
  for (double t = gap; t <= len; t += step)
    out.push_back({a.x + (b.x - a.x) * t / len, a.y + (b.y - a.y) * t / len});
  return out;
}

}  // namespace

void LabelLayout::claimLine(const std::vector<Point>& points) {
  constexpr double kStep = 4, kHalf = 1.5;
  auto finite = [](const Point& p) { return std::isfinite(p.x) && std::isfinite(p.y); };
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!finite(points[i])) continue;
    // The point itself, and on a long segment from the one before, points between the two.
    std::vector<Point> dots = {points[i]};
    if (i > 0 && finite(points[i - 1])) {
      for (const Point& d : along(points[i - 1], points[i], kStep, kStep)) dots.push_back(d);
    }
    for (const Point& d : dots) claim({d.x - kHalf, d.y - kHalf, d.x + kHalf, d.y + kHalf});
  }
}

std::optional<LabelSpot> LabelLayout::place(draw::Canvas& c, const std::vector<LabelSpot>& candidates,
                                            const std::string& label, double size, const draw::Color& color,
                                            bool bold, const Leader* leader) {
  auto needsLine = [&](const Box& b) {
    return leader && std::hypot(nearestOn(b, leader->from).x - leader->from.x,
                                nearestOn(b, leader->from).y - leader->from.y) > leader->min_len;
  };
  const LabelSpot* best = nullptr;
  double best_cost = INFINITY;
  for (const auto& k : candidates) {
    const Box b = boxOf(k, label, size, bold);
    double cost = 0;
    if (b.x0 < bounds_.x0 || b.x1 > bounds_.x1 || b.y0 < bounds_.y0 || b.y1 > bounds_.y1) cost += 1e6;
    for (const auto& t : taken_) {
      if (b.overlaps(t, 2)) cost += 1 + t.overlapArea(b);
    }
    if (needsLine(b)) {
      for (const Point& q : along(leader->from, nearestOn(b, leader->from), leader->gap, 3)) {
        for (const auto& t : taken_) {
          if (t.overlaps({q.x, q.y, q.x, q.y}, 0)) cost += 1;
        }
      }
    }
    if (cost < best_cost) {
      best_cost = cost;
      best = &k;
    }
    if (cost == 0) break;
  }
  if (!best) return std::nullopt;
  const Box b = boxOf(*best, label, size, bold);
  c.text(best->x, best->y, label, size, color, best->anchor, bold);
  claim(b);
  if (needsLine(b)) {
    const Point end = nearestOn(b, leader->from);
    const std::vector<Point> line = along(leader->from, end, leader->gap, 3);
    if (!line.empty()) {
      c.polyline({line.front(), end}, leader->stroke);
      claimLine({line.front(), end});
    }
  }
  return *best;
}

std::vector<LabelSpot> spotsAround(const Point& p, bool above_first, bool right_first) {
  std::vector<LabelSpot> out;
  for (double lift : {0.0, 16.0, 32.0, 48.0}) {
    for (int i = 0; i < 4; ++i) {
      const bool above = (i < 2) == above_first;
      const bool right = (i % 2 == 0) == right_first;
      const double y = above ? p.y - 8 - lift : p.y + 16 + lift;
      out.push_back({right ? p.x + 7 : p.x - 7, y, right ? Anchor::kStart : Anchor::kEnd});
    }
  }
  return out;
}

std::string sig3(double v) {
  if (std::isnan(v)) return "-";
  const double a = std::abs(v);
  if (a == 0) return "0";
  if (a >= 100) return format("%.0f", v);
  if (a >= 10) return format("%.1f", v);
  if (a >= 1) return format("%.2f", v);
  return format("%#.3g", v);
}

std::string relativeErrorPct(double measured, double predicted) {
  if (!std::isfinite(measured) || !std::isfinite(predicted) || measured == 0) return "-";
  return format("%+.1f", 100 * (predicted - measured) / std::abs(measured));
}

std::string grouped(long long n) {
  std::string digits = std::to_string(n < 0 ? -n : n), out;
  for (std::size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && (digits.size() - i) % 3 == 0) out += ' ';
    out += digits[i];
  }
  return n < 0 ? "-" + out : out;
}

std::string duration(double seconds) {
  if (!(seconds >= 0) || !std::isfinite(seconds)) return "-";
  char buf[48];
  const long long s = std::llround(seconds);
  if (s < 60) {
    std::snprintf(buf, sizeof buf, "%lld s", s);
  } else if (s < 3600) {
    std::snprintf(buf, sizeof buf, "%lld min %02lld s", s / 60, s % 60);
  } else if (s < 86400) {
    std::snprintf(buf, sizeof buf, "%lld h %02lld min", s / 3600, s % 3600 / 60);
  } else {
    std::snprintf(buf, sizeof buf, "%lld d %02lld h", s / 86400, s % 86400 / 3600);
  }
  return buf;
}

}  // namespace metabench::analysis::plot
