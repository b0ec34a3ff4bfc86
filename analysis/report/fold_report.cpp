// Fold-row report picture: the force–compression curve with its folds and a table of them.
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

void drawPlot(Canvas& c, const FoldReportData& r) {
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

void drawTable(Canvas& c, const FoldReportData& r) {
  double y = kPlot.y + 4;
  c.text(kTableX, y, "folds in order", 14, kInk, Anchor::kStart, true);
  y += 24;
  const std::array<double, 5> col = {kTableX, kTableX + 30, kTableX + 72, kTableX + 140, kTableX + 208};
  const std::array<const char*, 5> head = {"#", "cell", "hinge", "force", "at"};
  const std::array<const char*, 5> unit = {"", "", "[mm]", "[N]", "[mm]"};
  for (std::size_t i = 0; i < col.size(); ++i) {
    c.text(col[i], y, head[i], 12, kGrey, Anchor::kStart, true);
    c.text(col[i], y + 15, unit[i], 12, kGrey, Anchor::kStart);
  }
  y += 36;
  for (std::size_t k = 0; k < r.folds.size(); ++k) {
    const auto& m = r.folds[k];
    const double hinge = m.cell < r.hinge_thickness_mm.size() ? r.hinge_thickness_mm[m.cell] : NAN;
    const std::array<std::string, 5> cells = {std::to_string(k + 1), std::to_string(m.cell),
                                              plot::sig3(hinge), plot::sig3(m.force_n),
                                              plot::sig3(m.position_mm)};
    for (std::size_t i = 0; i < col.size(); ++i) c.text(col[i], y, cells[i], 12, kInk, Anchor::kStart);
    y += 18;
    if (y > kPlot.bottom()) break;
  }
  if (r.folds.empty()) c.text(kTableX, y, "no folds", 12, kGrey, Anchor::kStart);
}

void drawReport(Canvas& c, const FoldReportData& r) {
  const Color white{255, 255, 255};
  c.rect(0, 0, kWidth, kHeight, &white, nullptr);
  c.text(kPlot.x - 56, 32, r.title, 18, kInk, Anchor::kStart, true);
  c.text(kPlot.x - 56, 54, r.subtitle, 13, kGrey, Anchor::kStart);
  drawPlot(c, r);
  drawTable(c, r);
  c.text(kPlot.x - 56, kHeight - 18, r.note, 12, kGrey, Anchor::kStart);
}

}  // namespace

std::string foldReportSvg(const FoldReportData& report) {
  return draw::svgPicture(kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

void writeFoldReport(const FoldReportData& report, const std::string& path) {
  draw::writePicture(path, kWidth, kHeight, [&](Canvas& c) { drawReport(c, report); });
}

}  // namespace metabench::analysis
