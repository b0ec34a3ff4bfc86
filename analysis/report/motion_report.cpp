// Motion report picture: tracked marker paths over the predicted ones on the mechanism's rest outline, the
// handle force over travel, and the table of path errors.
#include "analysis/report/motion_report.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "analysis/report/canvas.h"
#include "analysis/report/plot.h"

namespace metabench::analysis {

namespace {

using draw::Anchor;
using draw::Canvas;
using draw::Color;
using draw::Point;
using plot::Frame;

constexpr double kWidth = 1240, kHeight = 820;
// The paths panel: the largest frame; it shrinks along one side to the data's aspect (equal scale).
constexpr double kPathsX = 76, kPathsY = 104, kPathsMaxW = 650, kPathsMaxH = 440;
// Under it, each marker's distance from its predicted path over the handle travel: as wide as the paths
// panel, at least kErrorMinW.
constexpr double kErrorY = 626, kErrorH = 104, kErrorMinW = 420;
const Frame kForce{862, 104, 354, 214};
constexpr double kTableX = 800, kTableW = 420, kTableY = 416;

const Color kInk{33, 37, 41}, kGrey{108, 117, 125}, kWhite{255, 255, 255};
const Color kRigidFill{221, 228, 238}, kShearFill{253, 236, 204}, kCellLine{150, 160, 172};
const Color kCoverLine{70, 70, 70};
const Color kPush{13, 71, 161}, kReturn{0, 137, 123}, kPredicted{232, 123, 74};
// Marker colours, one per tracked vertex in file order (repeating after eight).
const std::array<Color, 8> kMarkerColors = {{{31, 119, 180},
                                             {214, 39, 40},
                                             {44, 160, 44},
                                             {148, 103, 189},
                                             {255, 127, 14},
                                             {23, 190, 207},
                                             {140, 86, 75},
                                             {227, 119, 194}}};

Color markerColor(std::size_t m) {
  return kMarkerColors[m % kMarkerColors.size()];
}

// The colour darkened towards black by `f` (0..1): the predicted path's dashes, so that they stay visible on
// the tracked path of the same colour under them.
Color darker(const Color& c, double f) {
  auto d = [f](unsigned char v) { return static_cast<unsigned char>(std::lround(v * (1 - f))); };
  return {d(c.r), d(c.g), d(c.b)};
}

std::string markerName(const MotionMarkerPaths& m) {
  return "vertex " + m.vertex + " (id " + std::to_string(m.marker_id) + ")";
}

bool tracked(const MotionMarkerPaths& m) {
  return !m.tracked.empty();
}

// A value for the table: 3 significant figures, or a fixed number of decimals; "-" for NaN.
std::string cellText(double v, int decimals) {
  if (!std::isfinite(v)) return "-";
  if (decimals < 0) return plot::sig3(v);
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// The paths panel's frame and axes: equal scale on x and y, the frame shrunk along one side to the data.
struct PathAxes {
  Frame frame;
  plot::Axis x, y;
  double step = 10;  // grid step on both axes, mm
};

PathAxes pathAxes(const MotionReportData& r) {
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  auto add = [&](double x, double y) {
    if (!std::isfinite(x) || !std::isfinite(y)) return;
    x0 = std::min(x0, x);
    x1 = std::max(x1, x);
    y0 = std::min(y0, y);
    y1 = std::max(y1, y);
  };
  for (const auto& cell : r.outline)
    for (const auto& q : cell.corners) add(q.x_mm, q.y_mm);
  for (const auto& m : r.markers) {
    for (const auto& q : m.predicted) add(q.x_mm, q.y_mm);
    for (const auto& q : m.tracked) add(q.x_mm, q.y_mm);
  }
  add(0, 0);  // the handle at rest
  if (!(x0 <= x1)) x0 = x1 = y0 = y1 = 0;
  // Room round the data for the labels, at least 10 mm on a side.
  const double span = std::max({x1 - x0, y1 - y0, 10.0});
  const double pad = 0.08 * span;
  x0 -= pad;
  x1 += pad;
  y0 -= pad;
  y1 += pad;
  const double dx = x1 - x0, dy = y1 - y0;
  const double px_per_mm = std::min(kPathsMaxW / dx, kPathsMaxH / dy);
  PathAxes a;
  const double w = std::max(260.0, dx * px_per_mm), h = std::max(220.0, dy * px_per_mm);
  a.frame = {kPathsX, kPathsY, w, h};
  const double cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  a.x = {cx - w / (2 * px_per_mm), cx + w / (2 * px_per_mm), a.frame.x, a.frame.right(), false};
  a.y = {cy - h / (2 * px_per_mm), cy + h / (2 * px_per_mm), a.frame.bottom(), a.frame.y, false};
  a.step = plot::niceStep(std::max(a.x.hi - a.x.lo, a.y.hi - a.y.lo), 8);
  return a;
}

// Whether `p` lies inside the polygon (crossings of a ray to the right).
bool inside(const std::vector<Point>& polygon, const Point& p) {
  bool in = false;
  for (std::size_t i = 0, j = polygon.size() - 1; i < polygon.size(); j = i++) {
    const Point &u = polygon[i], &v = polygon[j];
    if ((u.y > p.y) != (v.y > p.y) && p.x < (v.x - u.x) * (p.y - u.y) / (v.y - u.y) + u.x) in = !in;
  }
  return in;
}

std::vector<Point> pixels(const std::vector<MotionPathPoint>& path, const PathAxes& a) {
  std::vector<Point> out;
  out.reserve(path.size());
  for (const auto& q : path) out.push_back({a.x.map(q.x_mm), a.y.map(q.y_mm)});
  return out;
}

void drawPathsLegend(Canvas& c, double x, double y, bool covers) {
  const Color line{90, 98, 108};
  x = plot::drawLegendRow(c, x, y,
                          {{"predicted path", darker(line, 0.2), true}, {"tracked path (aligned)", line}});
  for (const auto& [fill, name] :
       {std::pair{kRigidFill, "rigid cell"}, std::pair{kShearFill, "shear cell"}}) {
    const draw::Stroke edge{kCellLine, 1};
    c.rect(x, y - 10, 24, 12, &fill, &edge);
    c.text(x + 30, y, name, 12, kInk, Anchor::kStart);
    x += 30 + c.textWidth(name, 12) + 20;
  }
  if (covers) {
    const draw::Stroke cover{kCoverLine, 1.5, true};
    c.rect(x, y - 10, 24, 12, nullptr, &cover);
    c.text(x + 30, y, "cover plate (at rest)", 12, kInk, Anchor::kStart);
  }
}

void drawPathsPanel(Canvas& c, const MotionReportData& r) {
  const PathAxes a = pathAxes(r);
  const Frame& f = a.frame;
  const bool covers =
      std::any_of(r.outline.begin(), r.outline.end(), [](const auto& cell) { return cell.type == 'C'; });
  drawPathsLegend(c, f.x, f.y - 14, covers);
  plot::drawGrid(c, f, a.x, a.y, plot::ticksEvery(a.x, a.step), plot::ticksEvery(a.y, a.step));
  plot::drawAxisTitles(c, f, "x along the stage axis [mm]", "y across it [mm]");

  // The rest outline under everything.
  const draw::Stroke edge{kCellLine, 1};
  std::vector<std::vector<Point>> cells;
  for (const auto& cell : r.outline) {
    if (cell.type == 'C') continue;  // covers go over the cells
    std::vector<Point> corners;
    for (const auto& q : cell.corners) corners.push_back({a.x.map(q.x_mm), a.y.map(q.y_mm)});
    c.polygon(corners, cell.type == 'S' ? &kShearFill : &kRigidFill, &edge);
    cells.push_back(std::move(corners));
  }
  // Cover plates at rest: an outline only, so that the paths under them stay visible.
  const draw::Stroke cover{kCoverLine, 1.5, true};
  for (const auto& cell : r.outline) {
    if (cell.type != 'C') continue;
    std::vector<Point> corners;
    for (const auto& q : cell.corners) corners.push_back({a.x.map(q.x_mm), a.y.map(q.y_mm)});
    c.polygon(corners, nullptr, &cover);
  }

  plot::LabelLayout layout(c, {f.x + 2, f.y + 2, f.right() - 2, f.bottom() - 2});
  // The stage axis at the handle's rest: an arrow the way the stage drives it (+x, increasing travel),
  // behind the handle, or past the end of its travel where the mechanism lies behind it.
  {
    double stroke_mm = 0;
    for (const auto& m : r.markers)
      if (!m.predicted.empty()) stroke_mm = std::max(stroke_mm, m.predicted.back().s_mm);
    constexpr double kLen = 30, kGap = 8;
    const double y = a.y.map(0);
    const std::array<double, 2> starts = {a.x.map(0) - kLen - kGap, a.x.map(stroke_mm) + kGap};
    double x0 = starts[0];
    for (double start : starts) {
      bool clear = start >= f.x && start + kLen <= f.right();
      // Clear of every cell by the arrow head's half width: not along a member's edge either.
      for (int k = 0; clear && k <= 8; ++k) {
        for (double dy : {-4.0, 0.0, 4.0}) {
          const Point q{start + kLen * k / 8, y + dy};
          clear = clear &&
                  std::none_of(cells.begin(), cells.end(), [&](const auto& cell) { return inside(cell, q); });
        }
      }
      if (clear) {
        x0 = start;
        break;
      }
    }
    const double x1 = x0 + kLen;
    const Color axis{108, 117, 125};
    c.polyline({{x0, y}, {x1, y}}, {axis, 1.6});
    c.polyline({{x1 - 7, y - 4}, {x1, y}, {x1 - 7, y + 4}}, {axis, 1.6});
    layout.claim({x0, y - 5, x1, y + 5});
    layout.place(c, {{x0 + kLen / 2, y + 16, Anchor::kMiddle}, {x0 + kLen / 2, y - 9, Anchor::kMiddle}},
                 "stage", 11, axis);
  }

  std::vector<std::vector<Point>> predicted, measured;
  for (const auto& m : r.markers) {
    predicted.push_back(pixels(m.predicted, a));
    measured.push_back(pixels(m.tracked, a));
  }
  c.clip(f.x, f.y, f.w, f.h);
  for (std::size_t m = 0; m < r.markers.size(); ++m)
    plot::drawBrokenLine(c, measured[m], {markerColor(m), 2.4});
  for (std::size_t m = 0; m < r.markers.size(); ++m)
    plot::drawBrokenLine(c, predicted[m], {darker(markerColor(m), 0.35), 1.3, true});
  c.clearClip();
  for (std::size_t m = 0; m < r.markers.size(); ++m) {
    layout.claimLine(measured[m]);
    layout.claimLine(predicted[m]);
  }

  // Nothing tracked: said at the top, before the labels (which keep clear of it).
  if (std::none_of(r.markers.begin(), r.markers.end(), tracked)) {
    const double w = c.textWidth(r.no_tracks, 14, true) + 24, x0 = f.x + f.w / 2 - w / 2, y0 = f.y + 12;
    c.rect(x0, y0, w, 26, &kWhite, &edge);
    c.text(f.x + f.w / 2, y0 + 18, r.no_tracks, 14, kGrey, Anchor::kMiddle, true);
    layout.claim({x0, y0, x0 + w, y0 + 26});
  }

  // Each marker at its rest position: a dot (a ring when it was never tracked), then its label.
  constexpr double kDotR = 4.5;
  std::vector<Point> rest(r.markers.size(), Point{NAN, NAN});
  for (std::size_t m = 0; m < r.markers.size(); ++m) {
    const auto& mk = r.markers[m];
    if (mk.predicted.empty()) continue;
    rest[m] = {a.x.map(mk.predicted.front().x_mm), a.y.map(mk.predicted.front().y_mm)};
    plot::drawDot(c, rest[m].x, rest[m].y, markerColor(m), tracked(mk), kDotR);
    layout.claim(
        {rest[m].x - kDotR - 1, rest[m].y - kDotR - 1, rest[m].x + kDotR + 1, rest[m].y + kDotR + 1});
  }
  for (std::size_t m = 0; m < r.markers.size(); ++m) {
    if (!std::isfinite(rest[m].x)) continue;
    const auto& mk = r.markers[m];
    // Away from where the marker moves: the label goes on the side its path does not take.
    const auto& end = mk.predicted.back();
    const bool moves_right = end.x_mm >= mk.predicted.front().x_mm;
    const bool moves_up = end.y_mm >= mk.predicted.front().y_mm;
    const std::string label = markerName(mk) + (tracked(mk) ? "" : ": not tracked");
    const plot::Leader leader{rest[m], kDotR + 2, kDotR + 14, {markerColor(m), 0.8}};
    layout.place(c, plot::spotsAround(rest[m], !moves_up, !moves_right), label, 12,
                 darker(markerColor(m), 0.2), true, &leader);
  }

  if (r.outline.empty() && r.markers.empty())
    c.text(f.x + f.w / 2, f.y + f.h / 2, "no prediction stored with this run", 14, kGrey, Anchor::kMiddle);
}

// Where on its predicted path (s increasing) a marker is at handle travel s, linear between the samples;
// NaN outside them.
std::pair<double, double> predictedAt(const std::vector<MotionPathPoint>& path, double s) {
  if (path.size() < 2 || !(s >= path.front().s_mm && s <= path.back().s_mm)) return {NAN, NAN};
  auto it = std::upper_bound(path.begin(), path.end(), s,
                             [](double v, const MotionPathPoint& q) { return v < q.s_mm; });
  const std::size_t k =
      std::clamp<std::size_t>(static_cast<std::size_t>(it - path.begin()), 1, path.size() - 1);
  const auto &a = path[k - 1], &b = path[k];
  const double w = b.s_mm > a.s_mm ? (s - a.s_mm) / (b.s_mm - a.s_mm) : 0;
  return {a.x_mm + w * (b.x_mm - a.x_mm), a.y_mm + w * (b.y_mm - a.y_mm)};
}

// The distance of each tracked position from the predicted one at its travel, per marker, over the travel:
// at the paths panel's scale the two paths lie on each other, here their difference shows.
void drawErrorPanel(Canvas& c, const MotionReportData& r) {
  const Frame f{kPathsX, kErrorY, std::max(kErrorMinW, pathAxes(r).frame.w), kErrorH};
  std::vector<std::vector<CurvePoint>> error(r.markers.size());
  std::vector<double> s, d;
  for (std::size_t m = 0; m < r.markers.size(); ++m) {
    for (const auto& q : r.markers[m].tracked) {
      const auto [x, y] = predictedAt(r.markers[m].predicted, q.s_mm);
      const double e = std::hypot(q.x_mm - x, q.y_mm - y);
      error[m].push_back({q.s_mm, e});
      s.push_back(q.s_mm);
      d.push_back(e);
    }
  }
  for (const auto& m : r.markers) {
    if (!m.predicted.empty()) {
      s.push_back(m.predicted.front().s_mm);
      s.push_back(m.predicted.back().s_mm);
    }
  }
  const plot::Axis ax = plot::linearAxis(s, f.x, f.right(), true, 0.01);
  const plot::Axis ay = plot::linearAxis(d, f.bottom(), f.y, true, 0.08);
  plot::drawGrid(c, f, ax, ay, plot::ticks(ax), plot::ticks(ay, 3));
  plot::drawAxisTitles(c, f, "handle travel s [mm]", "off path [mm]");
  c.clip(f.x, f.y, f.w, f.h);
  for (std::size_t m = 0; m < r.markers.size(); ++m) {
    std::vector<Point> pts;
    for (const auto& p : error[m]) pts.push_back({ax.map(p.d_mm), ay.map(p.f_n)});
    plot::drawBrokenLine(c, pts, {markerColor(m), 1.2});
  }
  c.clearClip();
  // What it shows, above the frame (where no line can run under it).
  c.text(f.x, f.y - 8,
         d.empty() ? "no tracked positions to compare with the prediction"
                   : "distance of each tracked position from its predicted one (prediction's frame)",
         12, kGrey, Anchor::kStart);
}

void drawForcePanel(Canvas& c, const MotionReportData& r) {
  const Frame& f = kForce;
  std::vector<double> x, y;
  for (const auto* curve : {&r.predicted_force, &r.push, &r.back}) {
    for (const auto& p : *curve) {
      x.push_back(p.d_mm);
      y.push_back(p.f_n);
    }
  }
  const plot::Axis ax = plot::linearAxis(x, f.x, f.right(), true, 0.02);
  const plot::Axis ay = plot::linearAxis(y, f.bottom(), f.y, true, 0.06);
  plot::drawGrid(c, f, ax, ay);
  plot::drawAxisTitles(c, f, "handle travel s [mm]", "handle force [N]");
  auto pixels = [&](const std::vector<CurvePoint>& curve) {
    std::vector<Point> out;
    for (const auto& p : curve) out.push_back({ax.map(p.d_mm), ay.map(p.f_n)});
    return out;
  };
  c.clip(f.x, f.y, f.w, f.h);
  plot::drawBrokenLine(c, pixels(r.back), {kReturn, 1.6});
  plot::drawBrokenLine(c, pixels(r.push), {kPush, 1.8});
  plot::drawBrokenLine(c, pixels(r.predicted_force), {kPredicted, 1.6, true});
  c.clearClip();
  if (x.empty()) c.text(f.x + f.w / 2, f.y + f.h / 2, "no force curve", 14, kGrey, Anchor::kMiddle);
  // The legend under the axis title, where no curve can run.
  plot::drawLegendRow(
      c, kTableX + 6, f.bottom() + 72,
      {{"measured push", kPush}, {"measured return", kReturn}, {"predicted", kPredicted, true}});
}

void drawTable(Canvas& c, const MotionReportData& r) {
  const double x = kTableX, w = kTableW;
  double y = kTableY;
  c.text(x, y, "results, measured vs predicted", 14, kInk, Anchor::kStart, true);
  y += 10;
  // The quantities, then per marker its rms after the alignment beside a sample of its path colour; the
  // value columns of both tables line up.
  constexpr double kRowH = 20, kSwatchW = 26, kValueW = 74;
  const double label_w = w - 3 * kValueW;
  std::vector<std::vector<plot::TableCell>> rows;
  for (const auto& q : r.quantities) {
    const std::string label = q.unit.empty() ? q.label : q.label + " [" + q.unit + "]";
    rows.push_back({{label},
                    {cellText(q.measured, q.decimals)},
                    {cellText(q.predicted, q.decimals)},
                    {cellText(q.truth, q.decimals), kGrey}});
  }
  y = plot::drawTable(c, x, y,
                      {{"quantity", label_w},
                       {"measured", kValueW, Anchor::kEnd, kPush},
                       {"predicted", kValueW, Anchor::kEnd, kPredicted},
                       {"sim truth", kValueW, Anchor::kEnd, kGrey}},
                      rows, kRowH);
  const double bottom = kHeight - 110;  // room for the alignment lines
  std::size_t shown = 0;
  rows.clear();
  for (const auto& mk : r.markers) {
    if (y + kRowH * (rows.size() + 2) > bottom) break;
    const bool tracked = mk.observations > 0;
    rows.push_back({{""},
                    {markerName(mk)},
                    {tracked ? cellText(mk.rms_mm, -1) : "not tracked", tracked ? kInk : kGrey, !tracked},
                    {"-"},
                    {cellText(mk.truth_rms_mm, -1), kGrey}});
    ++shown;
  }
  const double markers_top = y + 8;
  y = plot::drawTable(c, x, markers_top,
                      {{"", kSwatchW},
                       {"marker rms after alignment [mm]", label_w - kSwatchW},
                       {"", kValueW, Anchor::kEnd},
                       {"", kValueW, Anchor::kEnd},
                       {"", kValueW, Anchor::kEnd}},
                      rows, kRowH);
  for (std::size_t m = 0; m < shown; ++m) {
    const double ly = markers_top + kRowH * (m + 1) + kRowH / 2;
    c.polyline({{x + 8, ly}, {x + 8 + 18, ly}}, {markerColor(m), 2.4});
  }
  if (shown < r.markers.size()) {
    c.text(x + 8, y + 16, std::to_string(r.markers.size() - shown) + " more markers not listed", 12, kGrey,
           Anchor::kStart);
    y += 20;
  }
  y += 22;
  const auto& al = r.alignment;
  if (al.valid) {
    c.text(x, y,
           "alignment, prediction -> tracked (" + plot::grouped(static_cast<long long>(al.pairs)) +
               " observations):",
           12, kInk, Anchor::kStart, true);
    char buf[160];
    std::snprintf(buf, sizeof buf, "scale %.4f, rotation %.2f deg, shift (%.2f, %.2f) mm", al.scale,
                  al.rotation_deg, al.tx_mm, al.ty_mm);
    c.text(x, y + 17, buf, 12, kInk, Anchor::kStart);
    c.text(x, y + 34, "the tracked paths are drawn through its inverse", 11, kGrey, Anchor::kStart);
  } else {
    c.text(x, y, "no alignment: fewer than 3 tracked positions", 12, kGrey, Anchor::kStart, true);
    c.text(x, y + 17, "during the stroke", 12, kGrey, Anchor::kStart, true);
  }
}

void drawReport(Canvas& c, const MotionReportData& r) {
  c.rect(0, 0, kWidth, kHeight, &kWhite, nullptr);
  c.text(24, 32, r.title, 18, kInk, Anchor::kStart, true);
  c.text(24, 54, r.subtitle, 13, kGrey, Anchor::kStart);
  drawPathsPanel(c, r);
  drawErrorPanel(c, r);
  drawForcePanel(c, r);
  drawTable(c, r);
  c.text(24, kHeight - 16, r.note, 12, kGrey, Anchor::kStart);
}

}  // namespace

std::string motionReportSvg(const MotionReportData& report) {
  return draw::svgPicture(kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

std::vector<unsigned char> motionReportPng(const MotionReportData& report, double scale) {
  return draw::pngPicture(
      kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); }, scale);
}

void writeMotionReport(const MotionReportData& report, const std::string& path) {
  draw::writePicture(path, kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

}  // namespace metabench::analysis
