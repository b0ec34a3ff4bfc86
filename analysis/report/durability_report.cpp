// Durability report picture: force and energy per cycle on a log cycle axis, raw curves, key figures.
#include "analysis/report/durability_report.h"

#include <algorithm>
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
using draw::Stroke;
using plot::Frame;

constexpr double kNaN = DurabilityCycle::kNone;
constexpr double kWidth = 1100, kHeight = 1180;
constexpr double kLeft = 90;
// The two cycle panels share their x axis; the raw-curve panel leaves the right column to the key figures.
const Frame kForceFrame{kLeft, 124, 840, 270};
const Frame kEnergyFrame{kLeft, 490, 840, 200};
const Frame kRawFrame{kLeft, 788, 520, 300};
constexpr double kTableX = 680, kTableW = 400;
// Cycle 0 cannot sit on a log axis: it gets a slot of its own left of an axis break, and the log axis starts
// at cycle 1 right of it.
constexpr double kZeroSlot = 40, kBreakGap = 16;

const Color kInk{33, 37, 41}, kGrey{108, 117, 125}, kWhite{255, 255, 255};
const Color kCharge{13, 71, 161}, kTrigger{0, 137, 123};
const Color kThreshold{198, 40, 40}, kReference{84, 91, 98};
const Color kEnergyIn{13, 71, 161}, kEnergyOut{46, 125, 50}, kHysteresis{239, 108, 0};
const Color kNoSnap{198, 40, 40}, kResumed{106, 27, 154};
const Color kRawColors[] = {{30, 136, 229}, {245, 124, 0}, {183, 28, 28}, {106, 27, 154}, {0, 121, 107}};
const Color kGood{46, 125, 50}, kBad{198, 40, 40};

std::string format(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

// Pixel x of a cycle number on the shared cycle axis of the force and energy panels.
struct CycleAxis {
  plot::Axis log;  // cycles 1 .. N
  double zero_x;   // where cycle 0 is drawn
  double break_x;  // the axis break between cycle 0 and cycle 1

  explicit CycleAxis(const DurabilityReportData& r) {
    std::int64_t last = 0;
    for (const auto& c : r.cycles) last = std::max(last, c.cycle);
    const Frame& f = kForceFrame;
    log = plot::logAxisFromOne(static_cast<double>(last), f.x + kZeroSlot + kBreakGap, f.right() - 8);
    zero_x = f.x + kZeroSlot / 2;
    break_x = f.x + kZeroSlot;
  }
  double x(std::int64_t cycle) const { return cycle <= 0 ? zero_x : log.map(static_cast<double>(cycle)); }
};

// Grid of a cycle panel: the log axis, then cycle 0 in its slot and the break marks.
void drawCycleGrid(Canvas& c, const Frame& f, const CycleAxis& cx, const plot::Axis& y) {
  plot::drawGrid(c, f, cx.log, y);
  const plot::Style s;
  c.polyline({{cx.zero_x, f.y}, {cx.zero_x, f.bottom()}}, {s.grid, 1});
  c.polyline({{cx.zero_x, f.bottom()}, {cx.zero_x, f.bottom() + 5}}, {s.grey, 1});
  c.text(cx.zero_x, f.bottom() + 8 + s.tick_size, "0", s.tick_size, s.grey, Anchor::kMiddle);
  // The break: the slot is set off by a light line inside the frame and two slashes across each edge.
  c.polyline({{cx.break_x + kBreakGap / 2, f.y}, {cx.break_x + kBreakGap / 2, f.bottom()}},
             {s.frame, 1, true});
  for (double edge : {f.y, f.bottom()}) {
    const double bx = cx.break_x + kBreakGap / 2;
    c.rect(bx - 4, edge - 1.5, 8, 3, &kWhite, nullptr);
    c.polyline({{bx - 6, edge + 5}, {bx - 2, edge - 5}}, {s.grey, 1.2});
    c.polyline({{bx + 2, edge + 5}, {bx + 6, edge - 5}}, {s.grey, 1.2});
  }
}

// A line across a cycle panel at each cycle where the run continued after an interruption (a specimen that
// rested, or a simulated one restarted, may step there); labelled in the force panel.
void drawResumes(Canvas& c, const Frame& f, const CycleAxis& cx, const DurabilityReportData& r, bool label) {
  for (std::int64_t cycle : r.resumed_at) {
    const double x = cx.x(cycle);
    if (!(x >= f.x && x <= f.right())) continue;
    c.polyline({{x, f.y}, {x, f.bottom()}}, {kResumed, 1.2});
    if (label)
      c.text(x + 4, f.y + 14, "resumed", 11, kResumed, x + 60 < f.right() ? Anchor::kStart : Anchor::kEnd);
  }
}

std::vector<Point> cycleSeries(const DurabilityReportData& r, const CycleAxis& cx, const plot::Axis& y,
                               double DurabilityCycle::*field) {
  std::vector<Point> out;
  out.reserve(r.cycles.size());
  for (const auto& row : r.cycles) out.push_back({cx.x(row.cycle), y.map(row.*field)});
  return out;
}

bool any(const DurabilityReportData& r, double DurabilityCycle::*field) {
  return std::any_of(r.cycles.begin(), r.cycles.end(),
                     [&](const DurabilityCycle& c) { return std::isfinite(c.*field); });
}

void emptyNote(Canvas& c, const Frame& f, const std::string& text) {
  c.text(f.x + f.w / 2, f.y + f.h / 2, text, 14, kGrey, Anchor::kMiddle);
}

void heading(Canvas& c, const Frame& f, const std::string& text) {
  c.text(f.x - 56, f.y - 12, text, 15, kInk, Anchor::kStart, true);
}

constexpr const char* kCycleTitle =
    "cycle (log scale from 1; cycle 0, the characterisation cycle, left of the break)";

// Labels of horizontal reference lines in the right margin, at their height, kept apart.
struct MarginLabel {
  double y;
  std::string name, value;
  Color color;
};

void drawMarginLabels(Canvas& c, const Frame& f, std::vector<MarginLabel> labels) {
  constexpr double kGap = 34;
  std::sort(labels.begin(), labels.end(), [](auto& a, auto& b) { return a.y < b.y; });
  // Push apart from the top down, then pull back inside the frame from the bottom up.
  for (std::size_t i = 1; i < labels.size(); ++i) labels[i].y = std::max(labels[i].y, labels[i - 1].y + kGap);
  for (std::size_t i = labels.size(); i-- > 0;) {
    const double limit = i + 1 < labels.size() ? labels[i + 1].y - kGap : f.bottom() - 14;
    labels[i].y = std::max(std::min(labels[i].y, limit), f.y + 10);
  }
  for (const auto& l : labels) {
    c.text(f.right() + 8, l.y, l.name, 12, l.color, Anchor::kStart, true);
    c.text(f.right() + 8, l.y + 14, l.value, 11, kGrey, Anchor::kStart);
  }
}

void drawForcePanel(Canvas& c, const DurabilityReportData& r, const CycleAxis& cx) {
  const Frame& f = kForceFrame;
  std::vector<double> values = {r.reference_charge_force_n, r.stop_threshold_n};
  for (const auto& row : r.cycles) {
    values.push_back(row.charge_force_n);
    values.push_back(row.trigger_force_n);
  }
  const plot::Axis y = plot::linearAxis(values, f.bottom(), f.y, true, 0.08);
  heading(c, f, "Force per cycle");
  drawCycleGrid(c, f, cx, y);
  plot::drawAxisTitles(c, f, kCycleTitle, "force [N]");

  c.clip(f.x, f.y, f.w, f.h);
  std::vector<MarginLabel> labels;
  if (std::isfinite(r.reference_charge_force_n)) {
    const double py = y.map(r.reference_charge_force_n);
    c.polyline({{f.x, py}, {f.right(), py}}, {kReference, 1.4});
    labels.push_back(
        {py, "reference", plot::sig3(r.reference_charge_force_n) + " N charge force", kReference});
  }
  if (std::isfinite(r.stop_threshold_n)) {
    const double py = y.map(r.stop_threshold_n);
    c.polyline({{f.x, py}, {f.right(), py}}, {kThreshold, 1.6, true});
    std::string value = plot::sig3(r.stop_threshold_n) + " N";
    if (std::isfinite(r.stop_drop_pct)) value += format(" (-%g %%)", r.stop_drop_pct);
    labels.push_back({py, "stop threshold", value, kThreshold});
  }
  drawResumes(c, f, cx, r, true);
  plot::drawBrokenLine(c, cycleSeries(r, cx, y, &DurabilityCycle::trigger_force_n), {kTrigger, 1.6});
  plot::drawBrokenLine(c, cycleSeries(r, cx, y, &DurabilityCycle::charge_force_n), {kCharge, 1.8});
  bool no_snap = false;
  for (const auto& row : r.cycles) {
    if (row.snapped && !*row.snapped) {
      plot::drawMarker(c, cx.x(row.cycle), f.bottom() - 8, kNoSnap);
      no_snap = true;
    }
  }
  c.clearClip();
  drawMarginLabels(c, f, labels);

  std::vector<plot::LegendEntry> legend;
  if (any(r, &DurabilityCycle::charge_force_n)) legend.push_back({"charge force (peak push)", kCharge});
  if (any(r, &DurabilityCycle::trigger_force_n)) legend.push_back({"trigger force (pull valley)", kTrigger});
  if (no_snap) legend.push_back({"did not snap", kNoSnap, false, plot::LegendSample::kTriangle});
  plot::drawLegendRow(c, f.x + 150, f.y - 12, legend);
  if (r.cycles.empty()) emptyNote(c, f, "no completed cycles");
}

void drawEnergyPanel(Canvas& c, const DurabilityReportData& r, const CycleAxis& cx) {
  const Frame& f = kEnergyFrame;
  std::vector<double> values;
  for (const auto& row : r.cycles) {
    values.push_back(row.energy_in_mj);
    values.push_back(row.energy_out_mj);
    values.push_back(row.hysteresis_mj);
  }
  const plot::Axis y = plot::linearAxis(values, f.bottom(), f.y, true, 0.08);
  heading(c, f, "Energy per cycle");
  drawCycleGrid(c, f, cx, y);
  plot::drawAxisTitles(c, f, kCycleTitle, "energy [mJ]");
  struct Series {
    double DurabilityCycle::*field;
    const char* label;
    Color color;
  };
  const Series series[] = {{&DurabilityCycle::energy_in_mj, "energy in (push work)", kEnergyIn},
                           {&DurabilityCycle::energy_out_mj, "energy out (returned)", kEnergyOut},
                           {&DurabilityCycle::hysteresis_mj, "hysteresis (lost)", kHysteresis}};
  c.clip(f.x, f.y, f.w, f.h);
  drawResumes(c, f, cx, r, false);
  for (const auto& s : series) plot::drawBrokenLine(c, cycleSeries(r, cx, y, s.field), {s.color, 1.7});
  c.clearClip();
  std::vector<plot::LegendEntry> legend;
  for (const auto& s : series) {
    if (any(r, s.field)) legend.push_back({s.label, s.color});
  }
  plot::drawLegendRow(c, f.x + 150, f.y - 12, legend);
  if (r.cycles.empty()) emptyNote(c, f, "no completed cycles");
}

// A mechanism's force panel: the peak handle force per cycle with its reference and stop threshold.
void drawHandleForcePanel(Canvas& c, const DurabilityReportData& r, const CycleAxis& cx) {
  const Frame& f = kForceFrame;
  std::vector<double> values = {r.reference_charge_force_n, r.stop_threshold_n};
  for (const auto& row : r.cycles) values.push_back(row.handle_force_max_n);
  const plot::Axis y = plot::linearAxis(values, f.bottom(), f.y, true, 0.08);
  heading(c, f, "Peak handle force per cycle");
  drawCycleGrid(c, f, cx, y);
  plot::drawAxisTitles(c, f, kCycleTitle, "force [N]");
  c.clip(f.x, f.y, f.w, f.h);
  std::vector<MarginLabel> labels;
  if (std::isfinite(r.reference_charge_force_n)) {
    const double py = y.map(r.reference_charge_force_n);
    c.polyline({{f.x, py}, {f.right(), py}}, {kReference, 1.4});
    labels.push_back({py, "reference", plot::sig3(r.reference_charge_force_n) + " N peak force", kReference});
  }
  if (std::isfinite(r.stop_threshold_n)) {
    const double py = y.map(r.stop_threshold_n);
    c.polyline({{f.x, py}, {f.right(), py}}, {kThreshold, 1.6, true});
    std::string value = plot::sig3(r.stop_threshold_n) + " N";
    if (std::isfinite(r.stop_drop_pct)) value += format(" (-%g %%)", r.stop_drop_pct);
    labels.push_back({py, "stop threshold", value, kThreshold});
  }
  drawResumes(c, f, cx, r, true);
  plot::drawBrokenLine(c, cycleSeries(r, cx, y, &DurabilityCycle::handle_force_max_n), {kCharge, 1.8});
  c.clearClip();
  drawMarginLabels(c, f, labels);
  std::vector<plot::LegendEntry> legend;
  if (any(r, &DurabilityCycle::handle_force_max_n)) legend.push_back({"peak handle force", kCharge});
  plot::drawLegendRow(c, f.x + 230, f.y - 12, legend);
  if (r.cycles.empty()) emptyNote(c, f, "no completed cycles");
}

// A mechanism's path panel: the path error of the tracked cycles, joined from one to the next (the cycles
// between were not tracked), with the stop threshold and the tracked cycles that saw no marker.
void drawPathPanel(Canvas& c, const DurabilityReportData& r, const CycleAxis& cx) {
  const Frame& f = kEnergyFrame;
  std::vector<double> values = {r.stop_path_rms_mm > 0 ? r.stop_path_rms_mm : kNaN};
  for (const auto& row : r.cycles) {
    values.push_back(row.path_rms_mm);
    values.push_back(row.path_max_mm);
  }
  const plot::Axis y = plot::linearAxis(values, f.bottom(), f.y, true, 0.08);
  heading(c, f, "Path error per tracked cycle");
  drawCycleGrid(c, f, cx, y);
  plot::drawAxisTitles(c, f, kCycleTitle, "path error [mm]");
  c.clip(f.x, f.y, f.w, f.h);
  std::vector<MarginLabel> labels;
  if (r.stop_path_rms_mm > 0) {
    const double py = y.map(r.stop_path_rms_mm);
    c.polyline({{f.x, py}, {f.right(), py}}, {kThreshold, 1.6, true});
    labels.push_back({py, "stop threshold", plot::sig3(r.stop_path_rms_mm) + " mm RMS", kThreshold});
  }
  drawResumes(c, f, cx, r, false);
  auto tracked = [&](double DurabilityCycle::*field) {
    std::vector<Point> out;
    for (const auto& row : r.cycles) {
      if (std::isfinite(row.*field)) out.push_back({cx.x(row.cycle), y.map(row.*field)});
    }
    return out;
  };
  const std::vector<Point> rms = tracked(&DurabilityCycle::path_rms_mm);
  plot::drawBrokenLine(c, tracked(&DurabilityCycle::path_max_mm), {kHysteresis, 1.3});
  plot::drawBrokenLine(c, rms, {kCharge, 1.8});
  if (rms.size() <= 60) {
    for (const auto& p : rms) plot::drawDot(c, p.x, p.y, kCharge, true, 3);
  }
  bool blind = false;
  for (const auto& row : r.cycles) {
    if (row.markers_tracked == 0) {
      plot::drawMarker(c, cx.x(row.cycle), f.bottom() - 8, kNoSnap);
      blind = true;
    }
  }
  c.clearClip();
  drawMarginLabels(c, f, labels);
  std::vector<plot::LegendEntry> legend;
  if (!rms.empty()) legend.push_back({"path error (RMS)", kCharge});
  if (any(r, &DurabilityCycle::path_max_mm)) legend.push_back({"largest", kHysteresis});
  if (blind) legend.push_back({"no marker seen", kNoSnap, false, plot::LegendSample::kTriangle});
  plot::drawLegendRow(c, f.x + 230, f.y - 12, legend);
  if (r.cycles.empty()) {
    emptyNote(c, f, "no completed cycles");
  } else if (rms.empty()) {
    emptyNote(c, f, "no tracked cycle with a path error");
  }
}

std::string cycleName(const DurabilityRawCycle& raw) {
  return "cycle " + plot::grouped(raw.cycle) + (raw.label.empty() ? "" : " (" + raw.label + ")");
}

void drawRawPanel(Canvas& c, const DurabilityReportData& r) {
  const Frame& f = kRawFrame;
  std::vector<double> d, force;
  for (const auto& raw : r.raw) {
    for (const auto& p : raw.points) {
      if (!std::isfinite(p.d_mm) || !std::isfinite(p.f_n)) continue;
      d.push_back(p.d_mm);
      force.push_back(p.f_n);
    }
  }
  const plot::Axis x = plot::linearAxis(d, f.x, f.right(), false, 0.03);
  const plot::Axis y = plot::linearAxis(force, f.bottom(), f.y, true, 0.08);
  heading(c, f, r.mechanism ? "Force over handle travel, raw cycles" : "Force over deflection, raw cycles");
  plot::drawGrid(c, f, x, y);
  plot::drawAxisTitles(c, f, r.mechanism ? "handle travel s [mm]" : "deflection d [mm]",
                       "force F [N]  (push > 0)");
  c.clip(f.x, f.y, f.w, f.h);
  for (std::size_t i = 0; i < r.raw.size(); ++i) {
    std::vector<Point> pts;
    pts.reserve(r.raw[i].points.size());
    for (const auto& p : r.raw[i].points) pts.push_back({x.map(p.d_mm), y.map(p.f_n)});
    plot::drawBrokenLine(c, pts, {kRawColors[i % std::size(kRawColors)], 1.6});
  }
  c.clearClip();
  if (d.empty()) emptyNote(c, f, "no raw samples kept");
}

// The first and the last cycle with a finite value of `field`.
std::pair<const DurabilityCycle*, const DurabilityCycle*> ends(const DurabilityReportData& r,
                                                               double DurabilityCycle::*field) {
  const DurabilityCycle *first = nullptr, *last = nullptr;
  for (const auto& row : r.cycles) {
    if (!std::isfinite(row.*field)) continue;
    if (!first) first = &row;
    last = &row;
  }
  return {first, last};
}

std::string valueAt(const DurabilityCycle* row, double DurabilityCycle::*field, const char* unit) {
  if (!row) return "-";
  return plot::sig3(row->*field) + " " + unit + "  (cycle " + plot::grouped(row->cycle) + ")";
}

// "12 345 of 100 000": test cycles completed of those planned.
std::string cyclesText(const DurabilityReportData& r) {
  return plot::grouped(std::max<std::int64_t>(r.last_cycle, 0)) +
         (r.cycles_total > 0 ? " of " + plot::grouped(r.cycles_total) : std::string());
}

void drawSideColumn(Canvas& c, const DurabilityReportData& r) {
  double y = kRawFrame.y - 12;
  c.text(kTableX, y, "Raw cycles", 15, kInk, Anchor::kStart, true);
  y += 24;
  std::vector<plot::LegendEntry> legend;
  for (std::size_t i = 0; i < r.raw.size(); ++i)
    legend.push_back({cycleName(r.raw[i]), kRawColors[i % std::size(kRawColors)]});
  if (legend.empty()) {
    c.text(kTableX, y, "none kept", 12, kGrey, Anchor::kStart);
    y += 20;
  } else {
    y = plot::drawLegendColumn(c, kTableX, y, legend);
  }

  y += 16;
  c.text(kTableX, y, "Key figures", 15, kInk, Anchor::kStart, true);
  y += 10;
  const auto [charge_first, charge_last] = ends(r, &DurabilityCycle::charge_force_n);
  const auto [hyst_first, hyst_last] = ends(r, &DurabilityCycle::hysteresis_mj);
  std::string change = "-";
  if (charge_last && std::isfinite(r.reference_charge_force_n) && r.reference_charge_force_n != 0) {
    change = format("%+.1f %%", 100 * (charge_last->charge_force_n - r.reference_charge_force_n) /
                                    std::abs(r.reference_charge_force_n));
  }
  std::string threshold = r.stop_drop_pct == 0 ? "off" : "-";
  if (std::isfinite(r.stop_threshold_n)) {
    threshold = plot::sig3(r.stop_threshold_n) + " N";
    if (std::isfinite(r.stop_drop_pct)) threshold += format("  (-%g %% of reference)", r.stop_drop_pct);
  }
  const double last_t = r.cycles.empty() ? kNaN : r.cycles.back().t_s;
  std::vector<std::pair<std::string, std::string>> rows;
  if (r.mechanism) {
    const auto [force_first, force_last] = ends(r, &DurabilityCycle::handle_force_max_n);
    const auto [path_first, path_last] = ends(r, &DurabilityCycle::path_rms_mm);
    std::string drop = "-";
    if (force_last && std::isfinite(r.reference_charge_force_n) && r.reference_charge_force_n != 0) {
      drop = format("%+.1f %%", 100 * (force_last->handle_force_max_n - r.reference_charge_force_n) /
                                    std::abs(r.reference_charge_force_n));
    }
    const long long tracked = std::count_if(r.cycles.begin(), r.cycles.end(),
                                            [](const DurabilityCycle& c) { return c.markers_tracked >= 0; });
    rows = {
        {"cycles completed", cyclesText(r)},
        {"stop reason", r.stop_reason.empty() ? "-" : r.stop_reason},
        {"reference peak force", std::isfinite(r.reference_charge_force_n)
                                     ? plot::sig3(r.reference_charge_force_n) + " N"
                                     : std::string("-")},
        {"force stop threshold", threshold},
        {"peak force, first", valueAt(force_first, &DurabilityCycle::handle_force_max_n, "N")},
        {"peak force, last", valueAt(force_last, &DurabilityCycle::handle_force_max_n, "N")},
        {"last vs reference", drop},
        {"path error, first", valueAt(path_first, &DurabilityCycle::path_rms_mm, "mm")},
        {"path error, last", valueAt(path_last, &DurabilityCycle::path_rms_mm, "mm")},
        {"path stop threshold",
         r.stop_path_rms_mm > 0 ? plot::sig3(r.stop_path_rms_mm) + " mm RMS" : std::string("off")},
        {"tracked cycles drawn", plot::grouped(tracked)},
        {"time at the last cycle", plot::duration(last_t)},
    };
  } else {
    rows = {
        {"cycles completed", cyclesText(r)},
        {"stop reason", r.stop_reason.empty() ? "-" : r.stop_reason},
        {"reference charge force", std::isfinite(r.reference_charge_force_n)
                                       ? plot::sig3(r.reference_charge_force_n) + " N"
                                       : std::string("-")},
        {"stop threshold", threshold},
        {"charge force, first", valueAt(charge_first, &DurabilityCycle::charge_force_n, "N")},
        {"charge force, last", valueAt(charge_last, &DurabilityCycle::charge_force_n, "N")},
        {"last vs reference", change},
        {"hysteresis, first", valueAt(hyst_first, &DurabilityCycle::hysteresis_mj, "mJ")},
        {"hysteresis, last", valueAt(hyst_last, &DurabilityCycle::hysteresis_mj, "mJ")},
        {"time at the last cycle", plot::duration(last_t)},
    };
  }
  if (!r.resumed_at.empty()) {
    // In thinned cycles the first row after a resume may lie a few cycles past it: "~" when the row before
    // it is not the cycle before.
    auto listed = [&](std::int64_t cycle) {
      return std::any_of(r.cycles.begin(), r.cycles.end(), [&](auto& c) { return c.cycle == cycle; });
    };
    std::string at = r.resumed_at.size() == 1 ? "at cycle " : "at cycles ";
    for (std::size_t i = 0; i < std::min<std::size_t>(3, r.resumed_at.size()); ++i) {
      const std::int64_t c = r.resumed_at[i];
      at += (i ? ", " : "") + std::string(!r.resumed_exact && c > 0 && !listed(c - 1) ? "~" : "") +
            plot::grouped(c);
    }
    if (r.resumed_at.size() > 3) at += " and " + std::to_string(r.resumed_at.size() - 3) + " more";
    rows.push_back({"resumed", at});
  }
  // Rows of 20 px under a header: no taller than the 22 px rows without one were.
  std::vector<std::vector<plot::TableCell>> cells;
  for (std::size_t i = 0; i < rows.size(); ++i)
    cells.push_back({{rows[i].first}, {rows[i].second, kInk, i == 1}});
  plot::drawTable(c, kTableX, y, {{"figure", kTableW / 2}, {"value", kTableW / 2, Anchor::kEnd}}, cells, 20);
}

Color stopColor(const std::string& reason) {
  if (reason == "cycles_done" || reason == "completed" || reason == "duration") return kGood;
  if (reason.empty() || reason == "aborted") return kGrey;
  return kBad;
}

void drawReport(Canvas& c, const DurabilityReportData& r) {
  const double x0 = kLeft - 56;
  std::string title = std::string(r.mechanism ? "Durability (mechanism)" : "Durability") + "   run " +
                      std::to_string(r.run_id);
  if (!r.specimen.empty()) title += "   " + r.specimen;
  c.text(x0, 34, title, 20, kInk, Anchor::kStart, true);
  const std::string cycles =
      cyclesText(r) + (r.cycles_total > 0 || r.last_cycle != 1 ? " cycles" : " cycle") + " completed";
  c.text(x0, 58, cycles, 15, kInk, Anchor::kStart, true);
  const double after = x0 + c.textWidth(cycles, 15, true) + 24;
  // The reason in words, with its code where the words differ from it ("aborted" needs no "(aborted)").
  const std::string words = durabilityStopReasonText(r.stop_reason, r.mechanism);
  const std::string stop = r.stop_reason.empty()    ? std::string("not stopped")
                           : words == r.stop_reason ? "stopped: " + words
                                                    : "stopped: " + words + " (" + r.stop_reason + ")";
  c.text(after, 58, stop, 15, stopColor(r.stop_reason), Anchor::kStart, true);
  if (!r.subtitle.empty()) c.text(x0, 78, r.subtitle, 12, kGrey, Anchor::kStart);

  const CycleAxis cx(r);
  if (r.mechanism) {
    drawHandleForcePanel(c, r, cx);
    drawPathPanel(c, r, cx);
  } else {
    drawForcePanel(c, r, cx);
    drawEnergyPanel(c, r, cx);
  }
  drawRawPanel(c, r);
  drawSideColumn(c, r);

  // Cycles 0..last are stored; fewer rows than that were thinned by the daemon.
  const std::int64_t stored = r.cycles.empty() ? 0 : r.cycles.back().cycle + 1;
  std::string foot = "Cycle 0 characterises the specimen; the test cycles 1, 2, ... follow. " +
                     plot::grouped(static_cast<long long>(r.cycles.size())) +
                     (r.cycles.size() == 1 ? " cycle summary drawn" : " cycle summaries drawn");
  if (stored > static_cast<std::int64_t>(r.cycles.size()))
    foot += " of " + plot::grouped(stored) + " (thinned, log-spaced)";
  // A mechanism's key-figure table reaches down to this line: its footer stays short of the table.
  foot += r.mechanism ? "." : ". Energies in mJ = N mm.";
  c.text(x0, kHeight - 34, foot, 11, kGrey, Anchor::kStart);
  if (!r.note.empty()) c.text(x0, kHeight - 18, r.note, 11, kGrey, Anchor::kStart);
}

}  // namespace

std::string durabilityStopReasonText(const std::string& reason, bool mechanism) {
  if (mechanism && reason == "force_drop") return "peak handle force fell below the stop threshold";
  struct Entry {
    const char* code;
    const char* text;
  };
  static const Entry kTexts[] = {
      {"force_drop", "charge force fell below the stop threshold"},
      {"path_error", "the path error stayed above the stop threshold"},
      {"no_markers", "a tracked cycle saw none of the markers"},
      {"no_snap", "the spring no longer snapped through"},
      {"break", "the specimen broke"},
      {"cycles_done", "all planned cycles done"},
      {"duration", "the planned duration ran out"},
      {"aborted", "aborted"},
      {"estop", "emergency stop"},
      {"fault", "device fault"},
      {"storage", "storage fault (database writes failed)"},
      {"limit", "a safety limit tripped"},
      {"completed", "completed"},
  };
  if (reason.empty()) return "not stopped";
  for (const auto& e : kTexts) {
    if (reason == e.code) return e.text;
  }
  return reason;
}

std::string durabilityReportSvg(const DurabilityReportData& report) {
  return draw::svgPicture(kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

std::vector<unsigned char> durabilityReportPng(const DurabilityReportData& report, double scale) {
  return draw::pngPicture(
      kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); }, scale);
}

void writeDurabilityReport(const DurabilityReportData& report, const std::string& path) {
  draw::writePicture(path, kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

}  // namespace metabench::analysis
