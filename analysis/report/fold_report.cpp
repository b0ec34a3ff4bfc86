// Fold-row report picture: the force–compression curve with its folds and a table of them, for a prediction
// alone or for a measured test over its prediction.
#include "analysis/report/fold_report.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "analysis/report/canvas.h"
#include "analysis/report/plot.h"

namespace metabench::analysis {

namespace {

using draw::Anchor;
using draw::Canvas;
using draw::Color;
using draw::Point;
using plot::Frame;

constexpr double kWidth = 1100, kHeight = 640;
const Frame kPlot{84, 84, 680, 460};
constexpr double kTableX = 810;
const Color kInk{33, 37, 41}, kGrey{108, 117, 125}, kCurve{216, 67, 21}, kFold{13, 71, 161};

void drawPredictionPlot(Canvas& c, const FoldReportData& r) {
  std::vector<double> x, f;
  for (const auto& p : r.curve) {
    x.push_back(p.d_mm);
    f.push_back(p.f_n);
  }
  const plot::Axis ax = plot::linearAxis(x, kPlot.x, kPlot.right(), true, 0.02);
  // Head room above the highest fold for the labels.
  plot::Axis ay = plot::linearAxis(f, kPlot.bottom(), kPlot.y, true, 0.04);
  ay.hi += 0.12 * (ay.hi - ay.lo);
  plot::drawGrid(c, kPlot, ax, ay);
  plot::drawAxisTitles(c, kPlot, "compression from contact [mm]", "force F [N]");
  c.clip(kPlot.x, kPlot.y, kPlot.w, kPlot.h);
  std::vector<Point> pts;
  for (const auto& p : r.curve) pts.push_back({ax.map(p.d_mm), ay.map(p.f_n)});
  plot::drawBrokenLine(c, pts, {kCurve, 1.8});
  c.clearClip();
  // Each fold: a marker above its peak and "cell K" over it; a label that would run into the previous one
  // at its height moves up a row.
  constexpr double kSize = 12;
  std::array<double, 4> row_end;
  row_end.fill(-1e9);
  for (const auto& m : r.folds) {
    const double px = ax.map(m.position_mm), py = ay.map(m.force_n);
    plot::drawMarker(c, px, py - 7, kFold);
    const std::string label = "cell " + std::to_string(m.cell);
    const double w = c.textWidth(label, kSize);
    std::size_t level = 0;
    while (level + 1 < row_end.size() && px - w / 2 < row_end[level] + 4) ++level;
    const double ly = std::max(kPlot.y + kSize + 2, py - 16 - level * (kSize + 3));
    c.text(px, ly, label, kSize, kFold, Anchor::kMiddle, true);
    row_end[level] = px + w / 2;
  }
  if (r.curve.empty())
    c.text(kPlot.x + kPlot.w / 2, kPlot.y + kPlot.h / 2, "no curve", 14, kGrey, Anchor::kMiddle);
}

void drawPredictionTable(Canvas& c, const FoldReportData& r) {
  double y = kPlot.y + 4;
  c.text(kTableX, y, "folds in order", 14, kInk, Anchor::kStart, true);
  y += 12;
  constexpr double kRowH = 20;
  if (r.folds.empty()) {
    c.text(kTableX, y + 14, "no folds", 12, kGrey, Anchor::kStart);
    return;
  }
  // As many folds as fit above the plot's bottom edge, under the header row.
  const auto fit = static_cast<std::size_t>(std::max(0.0, (kPlot.bottom() - y) / kRowH - 1));
  std::vector<std::vector<plot::TableCell>> rows;
  for (std::size_t k = 0; k < r.folds.size() && k < fit; ++k) {
    const auto& m = r.folds[k];
    const double hinge = m.cell < r.hinge_thickness_mm.size() ? r.hinge_thickness_mm[m.cell] : NAN;
    rows.push_back({{std::to_string(k + 1)},
                    {std::to_string(m.cell)},
                    {plot::sig3(hinge)},
                    {plot::sig3(m.force_n)},
                    {plot::sig3(m.position_mm)}});
  }
  plot::drawTable(c, kTableX, y,
                  {{"#", 22, Anchor::kEnd},
                   {"cell", 38, Anchor::kEnd},
                   {"hinge [mm]", 84, Anchor::kEnd},
                   {"force [N]", 74, Anchor::kEnd},
                   {"at [mm]", 62, Anchor::kEnd}},
                  rows, kRowH);
}

// The comparison of a measured test with its prediction. The plot narrows so that the wider table fits.
const Frame kComparePlot{84, 84, 600, 460};
constexpr double kCompareTableX = 714, kCompareTableW = 376;
const Color kMeasured{13, 71, 161}, kPredicted{232, 123, 74}, kFrameLine{173, 181, 189},
    kHeadFill{233, 236, 239}, kMismatch{183, 28, 28}, kMismatchFill{255, 226, 222};
constexpr double kMeasuredDotR = 4.5, kPredictedRingR = 6.5;

bool comparing(const FoldReportData& r) {
  return !r.measured.empty() || !r.measured_folds.empty();
}

std::vector<Point> pixels(const std::vector<CurvePoint>& curve, const plot::Axis& ax, const plot::Axis& ay) {
  std::vector<Point> out;
  out.reserve(curve.size());
  for (const auto& p : curve) out.push_back({ax.map(p.d_mm), ay.map(p.f_n)});
  return out;
}

// Where a fold's label may go: above its marker (centred, then to either side), higher and higher, and as a
// last resort below it to the right, where the force has dropped after the fold.
std::vector<plot::LabelSpot> foldLabelSpots(const Point& p) {
  std::vector<plot::LabelSpot> out;
  for (double lift = 0; lift <= 126; lift += 14) {
    out.push_back({p.x, p.y - kPredictedRingR - 5 - lift, Anchor::kMiddle});
    out.push_back({p.x - 5, p.y - kPredictedRingR - 3 - lift, Anchor::kEnd});
    out.push_back({p.x + 5, p.y - kPredictedRingR - 3 - lift, Anchor::kStart});
  }
  for (double drop = 0; drop <= 56; drop += 14) out.push_back({p.x + 9, p.y + 18 + drop, Anchor::kStart});
  return out;
}

void drawComparisonPlot(Canvas& c, const FoldReportData& r) {
  const Frame& f = kComparePlot;
  std::vector<double> x, y;
  for (const auto* curve : {&r.measured, &r.curve}) {
    for (const auto& p : *curve) {
      x.push_back(p.d_mm);
      y.push_back(p.f_n);
    }
  }
  for (const auto* folds : {&r.measured_folds, &r.folds}) {
    for (const auto& m : *folds) {
      if (std::isfinite(m.position_mm)) x.push_back(m.position_mm);
      y.push_back(m.force_n);
    }
  }
  // A measured fold without its compression (a published force alone) is a level, not a point.
  auto located = [](const FoldMark& m) { return std::isfinite(m.position_mm); };
  const bool levels = std::any_of(r.measured_folds.begin(), r.measured_folds.end(),
                                  [&](const FoldMark& m) { return !located(m) && std::isfinite(m.force_n); });
  const plot::Axis ax = plot::linearAxis(x, f.x, f.right(), true, 0.02);
  // Head room above the highest fold for its label.
  plot::Axis ay = plot::linearAxis(y, f.bottom(), f.y, true, 0.04);
  ay.hi += 0.12 * (ay.hi - ay.lo);
  plot::drawGrid(c, f, ax, ay);
  plot::drawAxisTitles(c, f, "compression from contact [mm]", "force F [N]");

  // The prediction under the measurement: dashed and lighter, so the measured curve reads first.
  const std::vector<Point> predicted = pixels(r.curve, ax, ay), measured = pixels(r.measured, ax, ay);
  c.clip(f.x, f.y, f.w, f.h);
  plot::drawBrokenLine(c, predicted, {kPredicted, 1.6, true});
  plot::drawBrokenLine(c, measured, {kMeasured, 2.0});
  c.clearClip();

  plot::LabelLayout layout(c, {f.x + 2, f.y + 2, f.right() - 2, f.bottom() - 2});
  std::vector<plot::LegendEntry> legend;
  if (!r.measured.empty()) legend.push_back({r.measured_label, kMeasured});
  if (!r.curve.empty()) legend.push_back({r.predicted_label, kPredicted, true});
  if (std::any_of(r.measured_folds.begin(), r.measured_folds.end(), located))
    legend.push_back({r.measured_label + " fold", kMeasured, false, plot::LegendSample::kDot});
  if (levels) legend.push_back({r.measured_label + " fold force (no compression)", kMeasured, true});
  if (!r.folds.empty())
    legend.push_back({r.predicted_label + " fold", kPredicted, false, plot::LegendSample::kRing});
  if (!legend.empty()) {
    // Top left: a fold row's force grows with compression, so that corner stays clear of the curves.
    double text_w = 0;
    for (const auto& e : legend) text_w = std::max(text_w, c.textWidth(e.label, 12));
    const double lx = f.x + 10, ly = f.y + 10, lw = 10 + 34 + text_w + 10, lh = 8 + 20.0 * legend.size();
    const Color white{255, 255, 255};
    const draw::Stroke border{kFrameLine, 1};
    c.rect(lx, ly, lw, lh, &white, &border);
    plot::drawLegendColumn(c, lx + 10, ly + 18, legend);
    layout.claim({lx, ly, lx + lw, ly + lh});
  }
  layout.claimLine(measured);
  layout.claimLine(predicted);

  // Markers before labels, so that no label covers a marker: the predicted folds as rings a little larger
  // than the measured dots, which keeps a ring visible round a dot drawn on top of it.
  std::vector<Point> dots;
  for (const auto& m : r.measured_folds) {
    if (located(m) || !std::isfinite(m.force_n)) continue;
    const double py = ay.map(m.force_n);
    const std::vector<Point> level{{f.x, py}, {f.right(), py}};
    plot::drawBrokenLine(c, level, {kMeasured, 1.0, true});
    layout.claimLine(level);
  }
  for (const auto& m : r.folds) {
    const Point p{ax.map(m.position_mm), ay.map(m.force_n)};
    plot::drawDot(c, p.x, p.y, kPredicted, false, kPredictedRingR);
    layout.claim({p.x - kPredictedRingR - 1, p.y - kPredictedRingR - 1, p.x + kPredictedRingR + 1,
                  p.y + kPredictedRingR + 1});
  }
  for (const auto& m : r.measured_folds) {
    if (!located(m)) {
      // Labelled at the plot's right end, just above its level.
      dots.push_back({f.right() - 4, ay.map(m.force_n)});
      continue;
    }
    const Point p{ax.map(m.position_mm), ay.map(m.force_n)};
    plot::drawDot(c, p.x, p.y, kMeasured, true, kMeasuredDotR);
    layout.claim(
        {p.x - kMeasuredDotR - 1, p.y - kMeasuredDotR - 1, p.x + kMeasuredDotR + 1, p.y + kMeasuredDotR + 1});
    dots.push_back(p);
  }
  // Labels in fold order; one pushed away from its dot by a neighbour gets a leader line back to it.
  for (std::size_t k = 0; k < r.measured_folds.size(); ++k) {
    const std::string label = std::to_string(k + 1) + ": cell " + std::to_string(r.measured_folds[k].cell);
    if (!located(r.measured_folds[k])) {
      if (!std::isfinite(r.measured_folds[k].force_n)) continue;
      const Point p = dots[k];
      layout.place(c,
                   {{p.x, p.y - 4, Anchor::kEnd},
                    {p.x, p.y + 14, Anchor::kEnd},
                    {p.x - 120, p.y - 4, Anchor::kEnd},
                    {p.x - 240, p.y - 4, Anchor::kEnd}},
                   label, 12, kMeasured, true);
      continue;
    }
    const plot::Leader leader{dots[k], kPredictedRingR + 2, kPredictedRingR + 10, {kMeasured, 0.8}};
    layout.place(c, foldLabelSpots(dots[k]), label, 12, kMeasured, true, &leader);
  }
  if (r.measured.empty() && r.curve.empty())
    c.text(f.x + f.w / 2, f.y + f.h / 2, "no curve", 14, kGrey, Anchor::kMiddle);
}

void drawComparisonTable(Canvas& c, const FoldReportData& r) {
  const double x = kCompareTableX, w = kCompareTableW;
  double y = kComparePlot.y + 4;
  c.text(x, y, "folds, measured vs predicted", 14, kInk, Anchor::kStart, true);
  y += 14;
  // K, then measured / predicted pairs, the force pair with its error; over them a band naming the groups.
  constexpr double kGroupH = 20, kRowH = 22;
  const std::vector<plot::TableColumn> columns = {{"K", 24, Anchor::kEnd},
                                                  {"meas.", 44, Anchor::kEnd, kMeasured},
                                                  {"pred.", 40, Anchor::kEnd, kPredicted},
                                                  {"meas.", 48, Anchor::kEnd, kMeasured},
                                                  {"pred.", 44, Anchor::kEnd, kPredicted},
                                                  {"error %", 56, Anchor::kEnd, kGrey},
                                                  {"meas.", 58, Anchor::kEnd, kMeasured},
                                                  {"pred.", w - 314, Anchor::kEnd, kPredicted}};
  const draw::Stroke line{kFrameLine, 1};
  c.rect(x, y, w, kGroupH, &kHeadFill, &line);
  auto group = [&](std::size_t from, std::size_t to, const char* name) {
    double left = x, right = x;
    for (std::size_t i = 0; i <= to; ++i) (i < from ? left : right) += columns[i].width;
    right += left - x;
    c.text((left + right) / 2, y + 14, name, 11, kInk, Anchor::kMiddle, true);
  };
  group(1, 2, "cell");
  group(3, 5, "force [N]");
  group(6, 7, "compression [mm]");
  y += kGroupH;

  const std::size_t rows = std::max(r.measured_folds.size(), r.folds.size());
  const double bottom = kComparePlot.bottom() - 60;  // room for the notes under the table
  std::size_t shown = 0, mismatched = 0;
  double abs_err_sum = 0;
  std::size_t err_count = 0;
  std::vector<std::vector<plot::TableCell>> cells;
  for (std::size_t k = 0; k < rows; ++k) {
    const FoldMark* m = k < r.measured_folds.size() ? &r.measured_folds[k] : nullptr;
    const FoldMark* p = k < r.folds.size() ? &r.folds[k] : nullptr;
    const bool differ = m && p && m->cell != p->cell;
    if (differ) ++mismatched;
    if (m && p && std::isfinite(m->force_n) && std::isfinite(p->force_n) && m->force_n != 0) {
      abs_err_sum += std::abs(100 * (p->force_n - m->force_n) / m->force_n);
      ++err_count;
    }
    if (y + kRowH * (cells.size() + 2) > bottom) continue;  // counted above, listed as "more" below
    ++shown;
    auto cell = [&](const FoldMark* f) {
      const std::optional<Color> fill = differ ? std::optional<Color>(kMismatchFill) : std::nullopt;
      return plot::TableCell{f ? std::to_string(f->cell) : std::string("-"), differ ? kMismatch : kInk,
                             differ, fill};
    };
    auto value = [](const FoldMark* f, double FoldMark::*field) {
      return plot::TableCell{f ? plot::sig3(f->*field) : "-"};
    };
    cells.push_back({{std::to_string(k + 1)},
                     cell(m),
                     cell(p),
                     value(m, &FoldMark::force_n),
                     value(p, &FoldMark::force_n),
                     {plot::relativeErrorPct(m ? m->force_n : NAN, p ? p->force_n : NAN), kGrey},
                     value(m, &FoldMark::position_mm),
                     value(p, &FoldMark::position_mm)});
  }
  // 11 px text: eight columns in the width beside the plot.
  plot::Style small;
  small.tick_size = 11;
  y = plot::drawTable(c, x, y, columns, cells, kRowH, small);
  if (rows == 0) {
    c.text(x + 8, y + 16, "no folds", 12, kGrey, Anchor::kStart);
    y += 22;
  } else if (shown < rows) {
    c.text(x + 8, y + 16, std::to_string(rows - shown) + " more not listed", 12, kGrey, Anchor::kStart);
    y += 22;
  }
  // What the numbers say in one line each, then how the error is defined.
  y += 20;
  if (rows > 0) {
    const std::size_t both = std::min(r.measured_folds.size(), r.folds.size());
    std::string order =
        "cell as predicted: " + std::to_string(both - mismatched) + " of " + std::to_string(both) + " folds";
    if (r.measured_folds.size() != r.folds.size()) {
      order += "; " + std::to_string(r.measured_folds.size()) + " measured, " +
               std::to_string(r.folds.size()) + " predicted";
    }
    c.text(x, y, order, 12, mismatched > 0 ? kMismatch : kInk, Anchor::kStart);
    y += 18;
    if (err_count > 0) {
      c.text(x, y, "mean |force error| " + plot::sig3(abs_err_sum / err_count) + " %", 12, kInk,
             Anchor::kStart);
      y += 18;
    }
  }
  c.text(x, y + 4, "error = (predicted - measured) / |measured|", 11, kGrey, Anchor::kStart);
}

void drawReport(Canvas& c, const FoldReportData& r) {
  const Color white{255, 255, 255};
  c.rect(0, 0, kWidth, kHeight, &white, nullptr);
  c.text(kPlot.x - 56, 32, r.title, 18, kInk, Anchor::kStart, true);
  c.text(kPlot.x - 56, 54, r.subtitle, 13, kGrey, Anchor::kStart);
  if (comparing(r)) {
    drawComparisonPlot(c, r);
    drawComparisonTable(c, r);
  } else {
    drawPredictionPlot(c, r);
    drawPredictionTable(c, r);
  }
  c.text(kPlot.x - 56, kHeight - 18, r.note, 12, kGrey, Anchor::kStart);
}

}  // namespace

std::string foldReportSvg(const FoldReportData& report) {
  return draw::svgPicture(kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

std::vector<unsigned char> foldReportPng(const FoldReportData& report, double scale) {
  return draw::pngPicture(
      kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); }, scale);
}

void writeFoldReport(const FoldReportData& report, const std::string& path) {
  draw::writePicture(path, kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

}  // namespace metabench::analysis
