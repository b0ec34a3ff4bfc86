// Calibration report picture: runs measured against the nominal and the calibrated prediction, the parameter
// table and the per-quantity error tables.
#include "analysis/report/calibration_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "analysis/report/canvas.h"
#include "analysis/report/plot.h"

namespace metabench::analysis {

namespace {

using draw::Anchor;
using draw::Canvas;
using draw::Color;
using draw::Point;
using plot::Frame;

constexpr double kWidth = 1100, kMargin = 28;
const Color kInk{33, 37, 41}, kGrey{108, 117, 125}, kMeasured{13, 71, 161}, kMeasuredReturn{66, 165, 245},
    kNominal{230, 81, 0}, kCalibrated{46, 125, 50}, kHeld{183, 28, 28}, kValidationShade{243, 236, 250},
    kValidation{106, 27, 154}, kWindow{150, 155, 160};
const std::vector<Color> kRunColors = {{13, 71, 161}, {66, 165, 245}, {0, 131, 143}, {92, 107, 192}};

std::string format(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

// An error in % with two decimals, "-" for NaN.
std::string pct(double v) {
  return std::isfinite(v) ? format("%.2f %%", v) : "-";
}

// A value in `unit` with three significant figures ("0.540 mm"), "-" for NaN.
std::string inUnit(double v, const std::string& unit) {
  return std::isfinite(v) ? plot::sig3(v) + " " + unit : "-";
}

// A parameter value with enough digits to tell a calibration from the identity (1.0234, 0.00351).
std::string value5(double v) {
  return std::isfinite(v) ? format("%.5g", v) : "-";
}

std::vector<Point> pixels(const std::vector<CurvePoint>& curve, const plot::Axis& ax, const plot::Axis& ay) {
  std::vector<Point> out;
  out.reserve(curve.size());
  for (const auto& p : curve) out.push_back({ax.map(p.d_mm), ay.map(p.f_n)});
  return out;
}

// Words of `text` wrapped into lines no wider than `width` at `size` px.
std::vector<std::string> wrap(const Canvas& c, const std::string& text, double width, double size) {
  std::vector<std::string> lines;
  std::istringstream words(text);
  std::string word, line;
  while (words >> word) {
    const std::string longer = line.empty() ? word : line + " " + word;
    if (!line.empty() && c.textWidth(longer, size) > width) {
      lines.push_back(line);
      line = word;
    } else {
      line = longer;
    }
  }
  if (!line.empty()) lines.push_back(line);
  return lines;
}

void drawLegend(Canvas& c, const CalibrationReportData& r, double y) {
  std::vector<plot::LegendEntry> entries;
  switch (r.kind) {
    case CalibrationReportKind::kSpring:
    case CalibrationReportKind::kMechanism:
      entries = {{"measured push", kMeasured},
                 {"measured return", kMeasuredReturn},
                 {"before: " + r.nominal_label, kNominal, true},
                 {"after: " + r.calibrated_label, kCalibrated}};
      break;
    case CalibrationReportKind::kFold:
      entries = {{"measured", kMeasured, false, plot::LegendSample::kDot},
                 {"before: " + r.nominal_label, kNominal, false, plot::LegendSample::kRing},
                 {"after: " + r.calibrated_label, kCalibrated, false, plot::LegendSample::kTriangle}};
      break;
    case CalibrationReportKind::kFrame: {
      for (std::size_t i = 0; i < r.frame_runs.size(); ++i)
        entries.push_back({r.frame_runs[i].label, kRunColors[i % kRunColors.size()]});
      entries.push_back({"after: " + r.calibrated_label, kCalibrated});
      if (std::isfinite(r.previous_compliance_mm_per_n))
        entries.push_back({"before: in use when measured", kNominal, true});
      entries.push_back({"fit window", kWindow, true});
      break;
    }
  }
  const double end = plot::drawLegendRow(c, kMargin, y, entries);
  if (r.kind != CalibrationReportKind::kFrame) {
    // The mark of the runs the calibration was not fitted to.
    const bool fold = r.kind == CalibrationReportKind::kFold;
    const double x = end + 4;
    if (fold) {
      c.rect(x, y - 11, 26, 14, &kValidationShade, nullptr);
    } else {
      c.text(x + 13, y, "[v]", 12, kValidation, Anchor::kMiddle, true);
    }
    c.text(x + 34, y, fold ? "runs not fitted (validation)" : "run not fitted (validation)", 12, kInk,
           Anchor::kStart);
  }
}

// One run's measured push and return (broad, underneath) beside the nominal (dashed) and the calibrated
// (thin) prediction, in frame `f`, its title above it.
void drawCurvePanel(Canvas& c, const Frame& f, const CalibrationCurvePanel& p, const std::string& x_title,
                    const std::string& y_title) {
  std::vector<double> xs, ys;
  for (const auto* curve : {&p.measured_push, &p.measured_return, &p.nominal_push, &p.nominal_return,
                            &p.calibrated_push, &p.calibrated_return}) {
    for (const auto& q : *curve) {
      xs.push_back(q.d_mm);
      ys.push_back(q.f_n);
    }
  }
  const plot::Axis ax = plot::linearAxis(xs, f.x, f.right(), true, 0.02);
  const plot::Axis ay = plot::linearAxis(ys, f.bottom(), f.y, true, 0.05);
  plot::drawGrid(c, f, ax, ay, plot::ticks(ax, 5), plot::ticks(ay, 5));
  plot::drawAxisTitles(c, f, x_title, y_title);
  c.text(f.x, f.y - 8, p.title, 13, kInk, Anchor::kStart, true);
  if (p.validation) c.text(f.right(), f.y - 8, "[v] not fitted", 12, kValidation, Anchor::kEnd, true);
  c.clip(f.x, f.y, f.w, f.h);
  // The measurement broad underneath, the predictions thin over it: a calibration that fits leaves its
  // line inside the measured one.
  plot::drawBrokenLine(c, pixels(p.measured_return, ax, ay), {kMeasuredReturn, 3.2});
  plot::drawBrokenLine(c, pixels(p.measured_push, ax, ay), {kMeasured, 3.2});
  for (const auto* curve : {&p.nominal_push, &p.nominal_return})
    plot::drawBrokenLine(c, pixels(*curve, ax, ay), {kNominal, 2, true});
  for (const auto* curve : {&p.calibrated_push, &p.calibrated_return})
    plot::drawBrokenLine(c, pixels(*curve, ax, ay), {kCalibrated, 1.3});
  c.clearClip();
  if (p.measured_push.empty()) c.text(f.x + f.w / 2, f.y + f.h / 2, "no samples", 13, kGrey, Anchor::kMiddle);
}

// The width of one of three panel columns.
double columnWidth() {
  return (kWidth - 2 * kMargin) / 3;
}

// A spring calibration: one panel per run, three across.
double drawSpringPanels(Canvas& c, const CalibrationReportData& r, double top) {
  const std::size_t n = std::min(r.panels.size(), kMaxCalibrationPanels);
  const double column = columnWidth();
  constexpr double kPanelH = 190, kBlock = 22 + kPanelH + 64;
  for (std::size_t i = 0; i < n; ++i) {
    const double x0 = kMargin + column * static_cast<double>(i % 3);
    const double y0 = top + kBlock * static_cast<double>(i / 3);
    drawCurvePanel(c, {x0 + 66, y0 + 22, column - 66 - 18, kPanelH}, r.panels[i], "deflection d [mm]",
                   "force F [N]");
  }
  if (n == 0) {
    c.text(kMargin, top + 20, "no runs to draw", 13, kGrey, Anchor::kStart);
    return top + 40;
  }
  return top + kBlock * static_cast<double>((n + 2) / 3);
}

// A mechanism run's rigid path error over stage deflection: per marker, in the order recorded (the push out,
// the return back), the distance of the aligned nominal (dashed) and calibrated prediction from the tracked
// position.
void drawPathErrorPanel(Canvas& c, const Frame& f, const CalibrationMechanismPanel& p) {
  std::vector<int> markers;
  for (const auto& q : p.paths)
    if (std::find(markers.begin(), markers.end(), q.marker) == markers.end()) markers.push_back(q.marker);
  auto nominalError = [](const CalibrationPathPoint& q) {
    return std::hypot(q.nominal_x_mm - q.x_mm, q.nominal_y_mm - q.y_mm);
  };
  auto calibratedError = [](const CalibrationPathPoint& q) {
    return std::hypot(q.calibrated_x_mm - q.x_mm, q.calibrated_y_mm - q.y_mm);
  };
  std::vector<double> xs, ys;
  for (const auto& q : p.paths) {
    xs.push_back(q.d_mm);
    ys.push_back(nominalError(q));
    ys.push_back(calibratedError(q));
  }
  const plot::Axis ax = plot::linearAxis(xs, f.x, f.right(), true, 0.02);
  const plot::Axis ay = plot::linearAxis(ys, f.bottom(), f.y, true, 0.05);
  plot::drawGrid(c, f, ax, ay, plot::ticks(ax, 5), plot::ticks(ay, 4));
  plot::drawAxisTitles(c, f, "stage deflection d [mm]", "path error [mm]");
  c.text(f.x, f.y - 8, "rigid path error", 12, kInk, Anchor::kStart, true);
  if (std::isfinite(p.nominal_path_rigid_rms_mm) || std::isfinite(p.calibrated_path_rigid_rms_mm))
    c.text(f.right(), f.y - 8,
           "RMS " + plot::sig3(p.nominal_path_rigid_rms_mm) + " -> " +
               plot::sig3(p.calibrated_path_rigid_rms_mm) + " mm",
           11, kGrey, Anchor::kEnd);
  c.clip(f.x, f.y, f.w, f.h);
  for (int marker : markers) {
    std::vector<Point> before, after;
    for (const auto& q : p.paths) {
      if (q.marker != marker) continue;
      before.push_back({ax.map(q.d_mm), ay.map(nominalError(q))});
      after.push_back({ax.map(q.d_mm), ay.map(calibratedError(q))});
    }
    plot::drawBrokenLine(c, before, {kNominal, 1.6, true});
    plot::drawBrokenLine(c, after, {kCalibrated, 1.3});
  }
  c.clearClip();
  if (p.paths.empty())
    c.text(f.x + f.w / 2, f.y + f.h / 2, "no tracked positions", 13, kGrey, Anchor::kMiddle);
}

// A mechanism calibration: per run (three across) its handle force over stage deflection, and under it its
// rigid path error.
double drawMechanismPanels(Canvas& c, const CalibrationReportData& r, double top) {
  const std::size_t n = std::min(r.mechanism_runs.size(), kMaxCalibrationPanels);
  const double column = columnWidth();
  // The force panel, its tick labels and axis title, the path panel's title, the path panel, its own.
  constexpr double kForceH = 170, kGap = 80, kPathH = 110, kBlock = 22 + kForceH + kGap + kPathH + 64;
  for (std::size_t i = 0; i < n; ++i) {
    const auto& p = r.mechanism_runs[i];
    const double x0 = kMargin + column * static_cast<double>(i % 3);
    const double y0 = top + kBlock * static_cast<double>(i / 3);
    const Frame force{x0 + 66, y0 + 22, column - 66 - 18, kForceH};
    drawCurvePanel(c, force, p.force, "stage deflection d [mm]", "handle force F [N]");
    drawPathErrorPanel(c, {force.x, force.bottom() + kGap, force.w, kPathH}, p);
  }
  if (n == 0) {
    c.text(kMargin, top + 20, "no runs to draw", 13, kGrey, Anchor::kStart);
    return top + 40;
  }
  return top + kBlock * static_cast<double>((n + 2) / 3);
}

// A fold-row calibration: per fold, the measured value beside the two predictions, the folds of each run
// together and the runs not fitted shaded.
double drawFoldPanels(Canvas& c, const CalibrationReportData& r, double top) {
  if (r.folds.empty()) {
    c.text(kMargin, top + 20, "no folds to draw", 13, kGrey, Anchor::kStart);
    return top + 40;
  }
  // The x of each fold: one unit per fold, a gap between runs.
  std::vector<double> at;
  struct Group {
    std::string run;
    bool validation;
    double from, to;
  };
  std::vector<Group> groups;
  double x = 0;
  for (std::size_t i = 0; i < r.folds.size(); ++i) {
    if (i > 0 && r.folds[i].run != r.folds[i - 1].run) x += 0.8;
    if (groups.empty() || groups.back().run != r.folds[i].run)
      groups.push_back({r.folds[i].run, r.folds[i].validation, x, x});
    groups.back().to = x;
    at.push_back(x);
    x += 1;
  }
  bool any_compression = false;
  for (const auto& f : r.folds) any_compression = any_compression || std::isfinite(f.measured_position_mm);

  auto panel = [&](const Frame& f, const std::string& title, const std::string& y_title,
                   double CalibrationFold::*measured, double CalibrationFold::*nominal,
                   double CalibrationFold::*calibrated) {
    plot::Axis ax{at.front() - 0.7, at.back() + 0.7, f.x, f.right(), false};
    std::vector<double> ys;
    for (const auto& fold : r.folds)
      for (auto field : {measured, nominal, calibrated}) ys.push_back(fold.*field);
    const plot::Axis ay = plot::linearAxis(ys, f.bottom(), f.y, true, 0.08);
    for (const auto& g : groups) {
      if (!g.validation) continue;
      const double x0 = std::max(f.x, ax.map(g.from - 0.5)), x1 = std::min(f.right(), ax.map(g.to + 0.5));
      c.rect(x0, f.y, x1 - x0, f.h, &kValidationShade, nullptr);
    }
    std::vector<plot::Tick> x_ticks;
    for (std::size_t i = 0; i < r.folds.size(); ++i)
      x_ticks.push_back({at[i], std::to_string(r.folds[i].fold)});
    plot::drawGrid(c, f, ax, ay, x_ticks, plot::ticks(ay, 5));
    plot::drawAxisTitles(c, f, "", y_title);
    c.text(f.x, f.y - 8, title, 13, kInk, Anchor::kStart, true);
    // Under the fold numbers: which run they are.
    for (const auto& g : groups) {
      const double mid = ax.map((g.from + g.to) / 2);
      c.text(mid, f.bottom() + 38, g.run, 11, g.validation ? kValidation : kInk, Anchor::kMiddle);
    }
    for (std::size_t i = 0; i < r.folds.size(); ++i) {
      const auto& fold = r.folds[i];
      const double px = ax.map(at[i]);
      const double step = std::min(6.0, 0.22 * (ax.map(1) - ax.map(0)));
      if (std::isfinite(fold.*nominal))
        plot::drawDot(c, px - step, ay.map(fold.*nominal), kNominal, false, 4);
      if (std::isfinite(fold.*calibrated))
        plot::drawMarker(c, px + step, ay.map(fold.*calibrated), kCalibrated);
      if (std::isfinite(fold.*measured)) plot::drawDot(c, px, ay.map(fold.*measured), kMeasured, true, 4);
    }
  };
  const Frame force{84, top + 22, kWidth - 84 - kMargin, 230};
  panel(force, "fold force (x: the folds of each run in the order measured)", "fold force [N]",
        &CalibrationFold::measured_force_n, &CalibrationFold::nominal_force_n,
        &CalibrationFold::calibrated_force_n);
  double bottom = force.bottom() + 48;
  if (any_compression) {
    const Frame comp{84, bottom + 34, force.w, 170};
    panel(comp, "compression of the row at each fold", "compression [mm]",
          &CalibrationFold::measured_position_mm, &CalibrationFold::nominal_position_mm,
          &CalibrationFold::calibrated_position_mm);
    bottom = comp.bottom() + 48;
  } else {
    c.text(kMargin, bottom + 20, "no compressions measured: the forces alone were fitted", 12, kGrey,
           Anchor::kStart);
    bottom += 30;
  }
  return bottom;
}

// A frame calibration: frame deflection over force for each run, the fitted line and the one used before.
double drawFramePlot(Canvas& c, const CalibrationReportData& r, double top) {
  const Frame f{84, top + 22, kWidth - 84 - kMargin, 330};
  std::vector<double> xs, ys;
  double top_force = 0;
  for (const auto& run : r.frame_runs) {
    for (const auto& p : run.points) {
      xs.push_back(p.d_mm);
      ys.push_back(p.f_n);
      if (std::isfinite(p.f_n)) top_force = std::max(top_force, p.f_n);
    }
  }
  xs.push_back(r.compliance_mm_per_n * top_force);
  if (std::isfinite(r.previous_compliance_mm_per_n)) xs.push_back(r.previous_compliance_mm_per_n * top_force);
  const plot::Axis ax = plot::linearAxis(xs, f.x, f.right(), true, 0.03);
  const plot::Axis ay = plot::linearAxis(ys, f.bottom(), f.y, true, 0.05);
  plot::drawGrid(c, f, ax, ay);
  plot::drawAxisTitles(c, f, "frame deflection [mm] (stage travel from contact - the stop's own F/k)",
                       "force F [N]");
  c.text(f.x, f.y - 8, "load frame: force over the frame's own deflection", 13, kInk, Anchor::kStart, true);
  c.clip(f.x, f.y, f.w, f.h);
  for (std::size_t i = 0; i < r.frame_runs.size(); ++i) {
    const auto& run = r.frame_runs[i];
    for (double level : {run.fit_from_n, run.fit_to_n})
      if (level > 0) c.polyline({{f.x, ay.map(level)}, {f.right(), ay.map(level)}}, {kWindow, 1, true});
    plot::drawBrokenLine(c, pixels(run.points, ax, ay), {kRunColors[i % kRunColors.size()], 3.2});
  }
  auto line = [&](double compliance, const draw::Stroke& stroke) {
    if (!std::isfinite(compliance) || !(top_force > 0)) return;
    c.polyline({{ax.map(0), ay.map(0)}, {ax.map(compliance * top_force), ay.map(top_force)}}, stroke);
  };
  line(r.previous_compliance_mm_per_n, {kNominal, 1.8, true});
  line(r.compliance_mm_per_n, {kCalibrated, 1.4});
  c.clearClip();
  if (r.frame_runs.empty()) c.text(f.x + f.w / 2, f.y + f.h / 2, "no runs", 13, kGrey, Anchor::kMiddle);
  // The fitted value with its standard error, in the bottom right corner: the lines through the origin rise
  // away from it.
  const std::string label =
      "fitted " + value5(r.compliance_mm_per_n) + " +/- " + value5(r.compliance_sigma_mm_per_n) + " mm/N";
  const double lw = c.textWidth(label, 13, true);
  const draw::Color white{255, 255, 255};
  c.rect(f.right() - lw - 20, f.bottom() - 32, lw + 12, 22, &white, nullptr);
  c.text(f.right() - 14, f.bottom() - 16, label, 13, kCalibrated, Anchor::kEnd, true);
  return f.bottom() + 48;
}

double drawParamTable(Canvas& c, const CalibrationReportData& r, double y) {
  c.text(kMargin, y, "Parameters", 15, kInk, Anchor::kStart, true);
  const std::vector<plot::TableColumn> columns = {{"parameter", 230},
                                                  {"value", 100, Anchor::kEnd},
                                                  {"+/- sigma", 100, Anchor::kEnd},
                                                  {"unit", 70},
                                                  {"status", 210}};
  std::vector<std::vector<plot::TableCell>> rows;
  bool any_held = false;
  for (const auto& p : r.params) {
    const bool held = p.status.find("held") != std::string::npos;
    any_held = any_held || held;
    const std::optional<Color> mark = held ? std::optional<Color>(kHeld) : std::nullopt;
    rows.push_back({{p.name + (held ? " *" : ""), mark, held},
                    {value5(p.value), held ? std::optional<Color>(kGrey) : std::nullopt},
                    {std::isfinite(p.sigma) ? value5(p.sigma) : "-"},
                    {p.unit.empty() ? "-" : p.unit},
                    {p.status, mark, held}});
  }
  double bottom = plot::drawTable(c, kMargin, y + 10, columns, rows);
  if (any_held) {
    bottom += 18;
    c.text(kMargin, bottom,
           "* not identified by these runs: held at its default (the value shown), not fitted; no sigma", 11,
           kHeld, Anchor::kStart);
  }
  return bottom;
}

double drawErrorTables(Canvas& c, const CalibrationReportData& r, double y) {
  // Two tables side by side, the next two under them.
  const double table_w = (kWidth - 2 * kMargin - 24) / 2, num = 88;
  double row_top = y, bottom = y;
  for (std::size_t t = 0; t < r.errors.size(); ++t) {
    if (t % 2 == 0) row_top = bottom;
    const auto& table = r.errors[t];
    const double x = kMargin + static_cast<double>(t % 2) * (table_w + 24);
    c.text(x, row_top, table.title, 14, kInk, Anchor::kStart, true);
    const std::vector<plot::TableColumn> columns = {{"quantity", table_w - 4 * num},
                                                    {"before: mean", num, Anchor::kEnd},
                                                    {"max", num, Anchor::kEnd},
                                                    {"after: mean", num, Anchor::kEnd},
                                                    {"max", num, Anchor::kEnd}};
    std::vector<std::vector<plot::TableCell>> rows;
    for (const auto& e : table.rows) {
      auto cell = [&](double v) { return e.unit == "%" ? pct(v) : inUnit(v, e.unit); };
      rows.push_back({{e.quantity},
                      {cell(e.before_mean), kNominal},
                      {cell(e.before_max), kNominal},
                      {cell(e.after_mean), kCalibrated, true},
                      {cell(e.after_max), kCalibrated}});
    }
    if (rows.empty()) rows.push_back({{"no quantities compared", kGrey}});
    bottom = std::max(bottom, plot::drawTable(c, x, row_top + 10, columns, rows, 20) + 26);
  }
  return bottom;
}

double paint(Canvas& c, const CalibrationReportData& r) {
  c.text(kMargin, 34, r.title, 20, kInk, Anchor::kStart, true);
  if (!r.subtitle.empty()) c.text(kMargin, 56, r.subtitle, 13, kGrey, Anchor::kStart);
  drawLegend(c, r, 86);
  double y = 104;
  switch (r.kind) {
    case CalibrationReportKind::kSpring: y = drawSpringPanels(c, r, y); break;
    case CalibrationReportKind::kFold: y = drawFoldPanels(c, r, y); break;
    case CalibrationReportKind::kFrame: y = drawFramePlot(c, r, y); break;
    case CalibrationReportKind::kMechanism: y = drawMechanismPanels(c, r, y); break;
  }
  y = drawParamTable(c, r, y + 12) + 34;
  if (!r.errors.empty()) {
    bool in_units = false;
    for (const auto& t : r.errors)
      for (const auto& e : t.rows) in_units = in_units || e.unit != "%";
    c.text(kMargin, y,
           in_units
               ? "Errors of the predictions: in %, |predicted - measured| / |measured|; in mm and N, the "
                 "RMS over each run's own data"
               : "Errors of the predictions, |predicted - measured| / |measured|",
           15, kInk, Anchor::kStart, true);
    y = drawErrorTables(c, r, y + 26);
  }
  y += 4;
  for (const auto& note : r.notes) {
    for (const auto& line : wrap(c, note, kWidth - 2 * kMargin, 11)) {
      c.text(kMargin, y, line, 11, kGrey, Anchor::kStart);
      y += 15;
    }
  }
  return y + 10;
}

double heightOf(const CalibrationReportData& r) {
  auto measure = draw::makeSvgCanvas(kWidth, 100);
  return std::ceil(paint(*measure, r));
}

}  // namespace

std::string calibrationReportSvg(const CalibrationReportData& report) {
  return draw::svgPicture(kWidth, heightOf(report), [&](Canvas& c) { paint(c, report); });
}

std::vector<unsigned char> calibrationReportPng(const CalibrationReportData& report, double scale) {
  return draw::pngPicture(
      kWidth, heightOf(report), [&](Canvas& c) { paint(c, report); }, scale);
}

void writeCalibrationReport(const CalibrationReportData& report, const std::string& path) {
  draw::writePicture(path, kWidth, heightOf(report), [&](Canvas& c) { paint(c, report); });
}

}  // namespace metabench::analysis
