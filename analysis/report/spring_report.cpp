// Force-displacement report pictures and spring-sweep tables and heat maps.
#include "analysis/report/spring_report.h"

#include "analysis/report/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <sstream>
#include <tuple>

#include "analysis/report/canvas.h"

namespace metabench::analysis {

namespace {

using draw::Anchor;
using draw::Canvas;
using draw::Color;
using draw::Point;
using draw::Stroke;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kWidth = 1100, kHeight = 660;
// Plot frame.
constexpr double kPlotX = 84, kPlotY = 78, kPlotW = 620, kPlotH = 470;

const Color kInk{33, 37, 41}, kGrey{108, 117, 125}, kGrid{226, 230, 234}, kFrame{173, 181, 189};
// Measured: blues (push dark, return light); predicted: oranges, dashed.
const Color kMeasPush{13, 71, 161}, kMeasReturn{66, 165, 245};
const Color kPredPush{216, 67, 21}, kPredReturn{255, 152, 0};
const Color kWhite{255, 255, 255};

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

// A value with 3 significant figures, "-" for NaN.
std::string sig3(double v) {
  if (std::isnan(v)) return "-";
  const double a = std::abs(v);
  if (a == 0) return "0";
  if (a >= 100) return fmt("%.0f", v);
  if (a >= 10) return fmt("%.1f", v);
  if (a >= 1) return fmt("%.2f", v);
  return fmt("%.3f", v);
}

struct Axes {
  double x0, x1, y0, y1;  // data ranges
  Point map(double d, double f) const {
    return {kPlotX + (d - x0) / (x1 - x0) * kPlotW, kPlotY + kPlotH - (f - y0) / (y1 - y0) * kPlotH};
  }
};

std::vector<const PlotSeries*> allSeries(const ReportData& r) {
  return {&r.measured_push, &r.measured_return, &r.predicted_push, &r.predicted_return};
}

Axes fitAxes(const ReportData& r) {
  double x0 = 0, x1 = 0, y0 = 0, y1 = 0;
  bool any = false;
  for (const PlotSeries* s : allSeries(r)) {
    for (const auto& p : s->points) {
      if (!std::isfinite(p.d_mm) || !std::isfinite(p.f_n)) continue;
      x0 = std::min(x0, p.d_mm);
      x1 = std::max(x1, p.d_mm);
      y0 = std::min(y0, p.f_n);
      y1 = std::max(y1, p.f_n);
      any = true;
    }
  }
  if (!any || x1 <= x0) x1 = x0 + 1;
  if (y1 <= y0) y1 = y0 + 1;
  const double pad = 0.06 * (y1 - y0);
  return {x0, x1, y0 - pad, y1 + pad};
}

// Limits the force axis to what the key features need when the end of the stroke climbs far above them
// (a spring pushed hard against its second stable state), so the interesting part keeps its resolution.
void focusAxes(Axes& a, const ReportData& r) {
  double peak = 0, valley = 0;
  for (const PlotSeries* s : {&r.measured_push, &r.predicted_push}) {
    // Largest force before the curve first goes below zero, and the most negative one.
    bool crossed = false;
    for (const auto& p : s->points) {
      if (p.f_n < 0) crossed = true;
      if (!crossed) peak = std::max(peak, p.f_n);
      valley = std::min(valley, p.f_n);
    }
  }
  if (peak > 0 && a.y1 > 2.2 * peak) {
    a.y1 = 1.6 * peak;
    a.y0 = valley - 0.08 * (a.y1 - valley);
  }
}

void drawSeries(Canvas& c, const Axes& a, const PlotSeries& s, const Color& color, bool dashed,
                double width) {
  std::vector<Point> pts;
  pts.reserve(s.points.size());
  for (const auto& p : s.points) {
    if (std::isfinite(p.d_mm) && std::isfinite(p.f_n)) pts.push_back(a.map(p.d_mm, p.f_n));
  }
  c.polyline(pts, {color, width, dashed});
}

struct KeyMark {
  Point at;
  std::string label;
  Color color;
  bool above, right;  // preferred side
};

void drawPlot(Canvas& c, const ReportData& r) {
  Axes a = fitAxes(r);
  focusAxes(a, r);
  const double xs = plot::niceStep(a.x1 - a.x0, 8), ys = plot::niceStep(a.y1 - a.y0, 8);
  // Grid and ticks.
  for (double x = std::ceil(a.x0 / xs) * xs; x <= a.x1 + 1e-9; x += xs) {
    const Point p = a.map(x, a.y0);
    c.polyline({{p.x, kPlotY}, {p.x, kPlotY + kPlotH}}, {kGrid, 1});
    c.polyline({{p.x, kPlotY + kPlotH}, {p.x, kPlotY + kPlotH + 5}}, {kGrey, 1});
    c.text(p.x, kPlotY + kPlotH + 20, plot::linearLabel(x, xs), 12, kGrey, Anchor::kMiddle);
  }
  for (double y = std::ceil(a.y0 / ys) * ys; y <= a.y1 + 1e-9; y += ys) {
    const Point p = a.map(a.x0, y);
    c.polyline({{kPlotX, p.y}, {kPlotX + kPlotW, p.y}}, {kGrid, 1});
    c.polyline({{kPlotX - 5, p.y}, {kPlotX, p.y}}, {kGrey, 1});
    c.text(kPlotX - 9, p.y + 4, plot::linearLabel(y, ys), 12, kGrey, Anchor::kEnd);
  }
  // Zero-force line.
  if (a.y0 < 0 && a.y1 > 0) {
    const Point z = a.map(a.x0, 0);
    c.polyline({{kPlotX, z.y}, {kPlotX + kPlotW, z.y}}, {kFrame, 1.2});
  }
  Stroke frame{kFrame, 1};
  c.rect(kPlotX, kPlotY, kPlotW, kPlotH, nullptr, &frame);
  c.text(kPlotX + kPlotW / 2, kPlotY + kPlotH + 44, "displacement d [mm]", 14, kInk, Anchor::kMiddle);
  c.text(kPlotX - 52, kPlotY + kPlotH / 2, "force F [N]  (push > 0)", 14, kInk, Anchor::kMiddle, false, true);

  // Every series is clipped to the plot frame; one that leaves it past the top is marked where it leaves,
  // with its largest force (the force axis may be focused on the spring's features, see focusAxes).
  c.clip(kPlotX, kPlotY, kPlotW, kPlotH);
  drawSeries(c, a, r.predicted_return, kPredReturn, true, 2);
  drawSeries(c, a, r.predicted_push, kPredPush, true, 2);
  drawSeries(c, a, r.measured_return, kMeasReturn, false, 1.8);
  drawSeries(c, a, r.measured_push, kMeasPush, false, 1.8);
  c.clearClip();

  plot::LabelLayout layout(c, {kPlotX + 2, kPlotY + 2, kPlotX + kPlotW - 2, kPlotY + kPlotH - 2});
  // Legend (top right inside the plot).
  struct Entry {
    const PlotSeries* s;
    Color color;
    bool dashed;
  };
  std::vector<Entry> entries;
  for (Entry e : {Entry{&r.measured_push, kMeasPush, false}, Entry{&r.measured_return, kMeasReturn, false},
                  Entry{&r.predicted_push, kPredPush, true}, Entry{&r.predicted_return, kPredReturn, true}}) {
    if (!e.s->points.empty()) entries.push_back(e);
  }
  if (!entries.empty()) {
    const double lw = 190, lh = 10 + 20 * entries.size();
    const double lx = kPlotX + kPlotW - lw - 10, ly = kPlotY + 10;
    Stroke border{kFrame, 1};
    c.rect(lx, ly, lw, lh, &kWhite, &border);
    for (std::size_t i = 0; i < entries.size(); ++i) {
      const double y = ly + 18 + 20 * i;
      c.polyline({{lx + 10, y - 4}, {lx + 42, y - 4}}, {entries[i].color, 2.2, entries[i].dashed});
      c.text(lx + 50, y, entries[i].s->label, 12, kInk, Anchor::kStart);
    }
    layout.claim({lx, ly, lx + lw, ly + lh});
  }

  // Where a series leaves the plot at the top: an arrow at the frame and its peak force.
  for (Entry e : {Entry{&r.predicted_push, kPredPush, true}, Entry{&r.predicted_return, kPredReturn, true},
                  Entry{&r.measured_push, kMeasPush, false}, Entry{&r.measured_return, kMeasReturn, false}}) {
    const auto& pts = e.s->points;
    double peak = -std::numeric_limits<double>::infinity(), exit_d = kNaN;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (!std::isfinite(pts[i].f_n) || !std::isfinite(pts[i].d_mm)) continue;
      peak = std::max(peak, pts[i].f_n);
      if (std::isnan(exit_d) && pts[i].f_n > a.y1 && pts[i].d_mm >= a.x0 && pts[i].d_mm <= a.x1) {
        exit_d = pts[i].d_mm;
        if (i > 0 && pts[i - 1].f_n < a.y1) {
          const double t = (a.y1 - pts[i - 1].f_n) / (pts[i].f_n - pts[i - 1].f_n);
          exit_d = pts[i - 1].d_mm + t * (pts[i].d_mm - pts[i - 1].d_mm);
        }
      }
    }
    if (std::isnan(exit_d)) continue;
    const double x = a.map(exit_d, a.y1).x;
    c.polyline({{x - 5, kPlotY + 8}, {x, kPlotY + 2}, {x + 5, kPlotY + 8}}, {e.color, 1.6});
    layout.claim({x - 6, kPlotY, x + 6, kPlotY + 9});
    std::vector<plot::LabelSpot> spots;
    for (double dy = 14; dy < kPlotH / 2; dy += 16) {
      spots.push_back({x - 8, kPlotY + dy, Anchor::kEnd});
      spots.push_back({x + 8, kPlotY + dy, Anchor::kStart});
    }
    layout.place(c, spots, "off scale: up to " + sig3(peak) + " N", 11, e.color);
  }

  // Key points: markers first (they claim their place), then the stroke dimension lines, then the labels.
  std::vector<KeyMark> marks;
  auto collect = [&](const std::optional<SpringKeyPoints>& k, const Color& color, const std::string& tag,
                     bool pred) {
    if (!k) return;
    auto add = [&](double d, double f, const std::string& label, bool above, bool right) {
      if (!std::isfinite(d) || !std::isfinite(f)) return;
      if (f < a.y0 || f > a.y1 || d < a.x0 || d > a.x1) return;
      marks.push_back({a.map(d, f), label + tag, color, above, right});
    };
    add(k->charge_peak_mm, k->charge_peak_n, "charge peak", true, true);
    add(k->valley_mm, k->valley_n, "valley", false, true);
    add(k->unstable_mm, 0, "unstable", !pred, pred);
    add(k->stable_mm, 0, "stable", true, true);
  };
  collect(r.measured_points, kMeasPush, "", false);
  collect(r.predicted_points, kPredPush, " (pred.)", true);
  Stroke ring{kWhite, 1.5};
  for (const auto& m : marks) {
    c.circle(m.at.x, m.at.y, 4.5, m.color, &ring);
    layout.claim({m.at.x - 5, m.at.y - 5, m.at.x + 5, m.at.y + 5});
  }
  // Stroke: a dimension line under the zero line from the first to the second stable position, measured
  // nearest the zero line, the prediction below it; each label beside its own line.
  struct Dim {
    Point p0, p1;
    double y;
    std::string label;
    Color color;
  };
  std::vector<Dim> dims;
  double next_off = 16;
  for (const auto& [k, color, tag] : {std::tuple{&r.measured_points, kMeasPush, std::string()},
                                      std::tuple{&r.predicted_points, kPredPush, std::string(" (pred.)")}}) {
    if (!*k || !std::isfinite((*k)->start_mm) || !std::isfinite((*k)->stable_mm) || a.y0 >= 0) continue;
    const double y0 = a.map(0, 0).y;
    const double yy = std::min(y0 + next_off, kPlotY + kPlotH - 8);
    next_off += 24;
    const Point p0 = a.map((*k)->start_mm, 0), p1 = a.map((*k)->stable_mm, 0);
    c.polyline({{p0.x, yy}, {p1.x, yy}}, {color, 1.2});
    c.polyline({{p0.x, yy - 5}, {p0.x, yy + 5}}, {color, 1.2});
    c.polyline({{p1.x, yy - 5}, {p1.x, yy + 5}}, {color, 1.2});
    layout.claim({std::min(p0.x, p1.x) - 1, yy - 5, std::max(p0.x, p1.x) + 1, yy + 5});
    dims.push_back({p0, p1, yy, "stroke" + tag, color});
  }
  for (const auto& m : marks)
    layout.place(c, plot::spotsAround(m.at, m.above, m.right), m.label, 12, m.color);
  for (const auto& d : dims) {
    const double mid = (d.p0.x + d.p1.x) / 2, right = std::max(d.p0.x, d.p1.x),
                 left = std::min(d.p0.x, d.p1.x);
    layout.place(c,
                 {{right + 6, d.y + 4, Anchor::kStart},
                  {mid, d.y - 7, Anchor::kMiddle},
                  {mid, d.y + 15, Anchor::kMiddle},
                  {left - 6, d.y + 4, Anchor::kEnd},
                  {mid + 0.25 * (right - left), d.y - 7, Anchor::kMiddle},
                  {mid - 0.25 * (right - left), d.y + 15, Anchor::kMiddle}},
                 d.label, 11, d.color);
  }
}

void drawTable(Canvas& c, const ReportData& r) {
  const double x = 736, w = 340;
  double y = kPlotY;
  c.text(x, y + 4, "Quantities", 15, kInk, Anchor::kStart, true);
  y += 16;
  const std::vector<plot::TableColumn> columns = {{"quantity", 130},
                                                  {"measured", 68, Anchor::kEnd, kMeasPush},
                                                  {"predicted", 72, Anchor::kEnd, kPredPush},
                                                  {"error", w - 270, Anchor::kEnd}};
  std::vector<std::vector<plot::TableCell>> rows;
  for (const QuantityRow& row : r.rows) {
    const bool flag = row.unit == "yes/no";
    auto value = [&](double v) {
      if (flag) return std::isnan(v) ? std::string("-") : std::string(v > 0.5 ? "yes" : "no");
      return sig3(v);
    };
    const std::string unit = flag || row.unit == "-" ? "" : " [" + row.unit + "]";
    std::string err = flag ? "-" : plot::relativeErrorPct(row.measured, row.predicted);
    if (err != "-") err += " %";
    rows.push_back({{row.name + unit + (row.footnote.empty() ? "" : " *")},
                    {value(row.measured)},
                    {value(row.predicted)},
                    {err, kGrey}});
  }
  y = plot::drawTable(c, x, y, columns, rows, 26);
  c.text(x, y + 18, "error = (predicted - measured) / |measured|", 11, kGrey, Anchor::kStart);
  c.text(x, y + 34, "energies in mJ = N mm; stroke between the", 11, kGrey, Anchor::kStart);
  c.text(x, y + 48, "two stable zero-force positions", 11, kGrey, Anchor::kStart);
  // Footnotes, wrapped at word boundaries to the table width.
  double fy = y + 66;
  for (const auto& row : r.rows) {
    if (row.footnote.empty()) continue;
    std::string line = "*", word;
    std::istringstream words(row.footnote);
    while (words >> word) {
      if (c.textWidth(line + " " + word, 11) > w) {
        c.text(x, fy, line, 11, kGrey, Anchor::kStart);
        fy += 14;
        line = " ";
      }
      line += " " + word;
    }
    c.text(x, fy, line, 11, kGrey, Anchor::kStart);
    fy += 16;
  }
}

void drawReport(Canvas& c, const ReportData& r) {
  c.text(kPlotX - 56, 34, r.title, 20, kInk, Anchor::kStart, true);
  if (!r.subtitle.empty()) c.text(kPlotX - 56, 56, r.subtitle, 13, kGrey, Anchor::kStart);
  drawPlot(c, r);
  drawTable(c, r);
  // The footer note, wrapped at word boundaries into at most two lines.
  if (!r.note.empty()) {
    constexpr std::size_t kLine = 165;
    std::string first = r.note, second;
    if (first.size() > kLine) {
      std::size_t cut = first.rfind(' ', kLine);
      if (cut == std::string::npos) cut = kLine;
      second = first.substr(cut + 1);
      first = first.substr(0, cut);
      if (second.size() > kLine) second = second.substr(0, kLine - 3) + "...";
    }
    c.text(kPlotX - 56, kHeight - (second.empty() ? 16 : 30), first, 11, kGrey, Anchor::kStart);
    if (!second.empty()) c.text(kPlotX - 56, kHeight - 14, second, 11, kGrey, Anchor::kStart);
  }
}

}  // namespace

std::vector<QuantityRow> springQuantityRows(const SpringQuantities* m, const SpringQuantities* p) {
  auto get = [](const SpringQuantities* q, double SpringQuantities::*field) { return q ? q->*field : kNaN; };
  std::vector<QuantityRow> rows = {
      {"charge force", "N", get(m, &SpringQuantities::charge_force_n),
       get(p, &SpringQuantities::charge_force_n)},
      {"trigger force", "N", get(m, &SpringQuantities::trigger_force_n),
       get(p, &SpringQuantities::trigger_force_n)},
      {"stroke", "mm", get(m, &SpringQuantities::stroke_mm), get(p, &SpringQuantities::stroke_mm)},
      {"charge energy", "mJ", get(m, &SpringQuantities::charge_energy_mj),
       get(p, &SpringQuantities::charge_energy_mj)},
      {"trigger energy", "mJ", get(m, &SpringQuantities::trigger_energy_mj),
       get(p, &SpringQuantities::trigger_energy_mj)},
      {"output energy", "mJ", get(m, &SpringQuantities::output_energy_mj),
       get(p, &SpringQuantities::output_energy_mj)},
  };
  auto ratio = [](const SpringQuantities* q) {
    return q && q->charge_energy_mj > 0 ? q->output_energy_mj / q->charge_energy_mj : kNaN;
  };
  rows.push_back({"output / charge", "-", ratio(m), ratio(p),
                  "the prediction is elastic (no losses): its output / charge is 1 by construction"});
  // The thesis's fan-out criterion (5.4.4): a cell can trigger as many neighbours as its output energy covers
  // trigger energies; bifurcation needs at least 2.
  auto fan = [](const SpringQuantities* q) {
    return q && q->trigger_energy_mj > 0 ? q->output_energy_mj / q->trigger_energy_mj : kNaN;
  };
  rows.push_back({"output / trigger", "-", fan(m), fan(p)});
  rows.push_back(
      {"bistable", "yes/no", m ? (m->bistable ? 1.0 : 0.0) : kNaN, p ? (p->bistable ? 1.0 : 0.0) : kNaN});
  return rows;
}

ReportData springReport(const std::string& title, const std::string& subtitle,
                        const SpringPrediction* measured, const SpringPrediction* predicted) {
  ReportData r;
  r.title = title;
  r.subtitle = subtitle;
  if (measured) {
    r.measured_push = {"measured push", measured->forward};
    r.measured_return = {"measured return", measured->back};
    r.measured_points = measured->points;
  }
  if (predicted) {
    r.predicted_push = {"predicted push", predicted->forward};
    r.predicted_return = {"predicted return", predicted->back};
    r.predicted_points = predicted->points;
  }
  r.rows = springQuantityRows(measured ? &measured->quantities : nullptr,
                              predicted ? &predicted->quantities : nullptr);
  return r;
}

std::string forceDisplacementSvg(const ReportData& report) {
  return draw::svgPicture(kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

std::vector<unsigned char> forceDisplacementPng(const ReportData& report, double scale) {
  return draw::pngPicture(
      kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); }, scale);
}

void writeForceDisplacementReport(const ReportData& report, const std::string& path) {
  draw::writePicture(path, kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

}  // namespace metabench::analysis
