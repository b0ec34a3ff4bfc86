// Plot building blocks for report pictures: linear and logarithmic axes with their ticks, grids, axis titles,
// lines broken at missing values, legends, labels laid out without overlaps and number formats, drawn on a
// draw::Canvas.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "analysis/report/canvas.h"

namespace metabench::analysis::plot {

// A plot frame in logical pixels (y down).
struct Frame {
  double x, y, w, h;
  double right() const { return x + w; }
  double bottom() const { return y + h; }
};

// A data interval [lo, hi] mapped onto the pixel interval [px_lo, px_hi] (px_hi < px_lo for a y axis that
// grows upwards). A logarithmic axis (base 10) needs 0 < lo < hi.
struct Axis {
  double lo = 0, hi = 1;
  double px_lo = 0, px_hi = 1;
  bool log = false;
  // The pixel of `v`; NaN for a non-finite value and, on a log axis, for v <= 0. Values outside [lo, hi]
  // map outside the pixel interval (clip the drawing).
  double map(double v) const;
};

// A linear axis over the finite values of `values`, padded by `pad` of the range on both
// sides; `from_zero` keeps 0 inside it. An empty or constant set gives a unit range around its value.
Axis linearAxis(const std::vector<double>& values, double px_lo, double px_hi, bool from_zero, double pad);
// A log axis from 1 to the smallest 1, 2 or 5 × 10^k that is at least max(`max_value`, 10).
Axis logAxisFromOne(double max_value, double px_lo, double px_hi);

struct Tick {
  double value;
  std::string label;  // empty for an unlabelled (minor) tick
};
// Linear: steps of 1, 2 or 5 × 10^k, about `target` intervals. Log: every decade labelled ("1", "10", "100",
// "1k", ...), minor ticks at 2..9 × 10^k, of which 2 and 5 are labelled when the axis spans at most two
// decades.
std::vector<Tick> ticks(const Axis& axis, int target = 8);

struct Style {
  draw::Color ink{33, 37, 41}, grey{108, 117, 125}, grid{226, 230, 234}, minor_grid{241, 243, 245},
      frame{173, 181, 189};
  double tick_size = 12, title_size = 14;
};

// Linear ticks every `step` over the axis (a non-positive or non-finite step gives none), labelled with as
// many decimals as the step needs: for two axes drawn at one scale (an equal-aspect plot), whose grid should
// be square.
std::vector<Tick> ticksEvery(const Axis& axis, double step);

// Grid lines, tick marks and tick labels of both axes (x below the frame, y left of it), then the frame.
void drawGrid(draw::Canvas& c, const Frame& f, const Axis& x, const Axis& y, const Style& s = {});
// The same with the ticks given.
void drawGrid(draw::Canvas& c, const Frame& f, const Axis& x, const Axis& y, const std::vector<Tick>& x_ticks,
              const std::vector<Tick>& y_ticks, const Style& s = {});
// Axis titles: `x_title` centred under the tick labels, `y_title` upright left of them.
void drawAxisTitles(draw::Canvas& c, const Frame& f, const std::string& x_title, const std::string& y_title,
                    const Style& s = {});

// Points in pixels; a point with a NaN coordinate ends one piece of the line and starts the next (a
// missing value is a gap, not a jump). A single point between gaps is drawn as a dot.
void drawBrokenLine(draw::Canvas& c, const std::vector<draw::Point>& points, const draw::Stroke& stroke);

// What a legend entry shows before its label: a short line, or one of the point markers below.
enum class LegendSample { kLine, kTriangle, kDot, kRing };
// One legend entry: its sample and its label.
struct LegendEntry {
  std::string label;
  draw::Color color;
  bool dashed = false;  // of a line sample
  LegendSample sample = LegendSample::kLine;
};
// Entries side by side from (x, baseline y); returns the x where the row ends.
double drawLegendRow(draw::Canvas& c, double x, double y, const std::vector<LegendEntry>& entries,
                     const Style& s = {});
// Entries one under the other from (x, baseline y), `line_h` apart; returns the y below the last one.
double drawLegendColumn(draw::Canvas& c, double x, double y, const std::vector<LegendEntry>& entries,
                        double line_h = 20, const Style& s = {});
// A downward triangle marker centred on (x, y).
void drawMarker(draw::Canvas& c, double x, double y, const draw::Color& color);
// A round point marker of radius `r` centred on (x, y): filled (with a white ring that keeps it apart from a
// line under it), or hollow (a ring on white) for a point that should read as secondary beside a filled one.
void drawDot(draw::Canvas& c, double x, double y, const draw::Color& color, bool filled, double r = 4.5);

// A table column: its header, its width in px and how its cells align (numbers: kEnd); the header in the
// style's ink unless `header_color` is given (the colour of the curve the column is about).
struct TableColumn {
  std::string header;
  double width;
  draw::Anchor anchor = draw::Anchor::kStart;
  std::optional<draw::Color> header_color = std::nullopt;
};
// One cell: its text, drawn in the style's ink unless `color` is given, on `fill` where given (a cell to
// point out).
struct TableCell {
  std::string text;
  std::optional<draw::Color> color = std::nullopt;
  bool bold = false;
  std::optional<draw::Color> fill = std::nullopt;
};
// A table with its top left corner at (x, y): a shaded header row, the rows (every second one shaded; a row
// shorter than the columns leaves the rest empty), a frame around it. Returns the y of its bottom edge.
double drawTable(draw::Canvas& c, double x, double y, const std::vector<TableColumn>& columns,
                 const std::vector<std::vector<TableCell>>& rows, double row_h = 22, const Style& s = {});

// A rectangle in logical pixels (x0 < x1, y0 < y1; y down).
struct Box {
  double x0, y0, x1, y1;
  bool overlaps(const Box& o, double pad) const;
  double overlapArea(const Box& o) const;
};

// Where a label may go: its anchor point on the baseline and how it is anchored there.
struct LabelSpot {
  double x, y;
  draw::Anchor anchor;
};

// A thin line from a label back to the point it names, for a label that had to move away from it.
struct Leader {
  draw::Point from;     // the point labelled
  double gap = 0;       // the line starts this far from `from` (outside the point's marker)
  double min_len = 12;  // a label nearer than this to `from` needs no line
  draw::Stroke stroke{{108, 117, 125}, 0.8};
};

// Labels without overlaps: every label, marker and line drawn claims a box; a label takes the first of its
// candidate spots that stays inside `bounds` and clear of every box claimed before it, else the least crowded
// one. Labels placed earlier win, so place the important ones first.
class LabelLayout {
 public:
  LabelLayout(const draw::Canvas& c, const Box& bounds) : c_(c), bounds_(bounds) {}
  void claim(const Box& b) { taken_.push_back(b); }
  // Claims small boxes along a line (points in pixels, NaN breaks it) so that labels keep off it.
  void claimLine(const std::vector<draw::Point>& points);
  const std::vector<Box>& taken() const { return taken_; }
  // The box of `label` drawn at `k` (cap height above the baseline, descenders below).
  Box boxOf(const LabelSpot& k, const std::string& label, double size, bool bold = false) const;
  // Draws `label` at the best of `candidates`, claims its box and returns the spot taken (none without
  // candidates). With a `leader`, a spot whose line back to the point would cross a claimed box counts as
  // crowded too, and the line is drawn (and claimed) when the label ends up away from the point.
  std::optional<LabelSpot> place(draw::Canvas& c, const std::vector<LabelSpot>& candidates,
                                 const std::string& label, double size, const draw::Color& color,
                                 bool bold = false, const Leader* leader = nullptr);

 private:
  const draw::Canvas& c_;
  Box bounds_;
  std::vector<Box> taken_;
};

// Candidate spots around a point: the preferred side first, then the others, then further out.
std::vector<LabelSpot> spotsAround(const draw::Point& p, bool above_first, bool right_first);

// 3 significant figures, "-" for NaN ("1.23", "12.3", "123", "0.900", "0.0123").
// Tick step: 1, 2 or 5 × 10^k giving about `target` intervals over `range`.
double niceStep(double range, int target);
// A tick value with as many decimals as the step needs.
std::string linearLabel(double v, double step);
std::string sig3(double v);
// The error of a prediction in % of the measurement, (predicted - measured) / |measured|, with its sign and
// one decimal ("+3.3", "-1.6"); "-" when either value is not finite or the measured one is 0. Every report's
// "error" column uses it, so they all mean the same thing.
std::string relativeErrorPct(double measured, double predicted);
// A count grouped in threes with spaces: 1234567 -> "1 234 567".
std::string grouped(long long n);
// A duration for people: "45 s", "12 min 05 s", "3 h 07 min", "2 d 04 h"; "-" for NaN or negative.
std::string duration(double seconds);

}  // namespace metabench::analysis::plot
