// Fold-row batch table and picture.
#include "analysis/report/fold_batch.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "analysis/report/canvas.h"
#include "analysis/report/plot.h"

namespace metabench::analysis {

namespace {

std::string num(double v, int precision = 4) {
  if (!std::isfinite(v)) return "";
  std::ostringstream out;
  out.precision(precision);
  out << v;
  return out.str();
}

std::string cellText(int cell) {
  return cell >= 0 ? std::to_string(cell) : "";
}

std::string hinges(const std::vector<double>& h) {
  std::string out;
  for (double t : h) out += (out.empty() ? "" : ",") + num(t, 3);
  return out;
}

// The project's error convention (the spring table, the fold report): (predicted − measured) / |measured|.
double errorPct(double measured, double predicted) {
  if (!std::isfinite(measured) || !std::isfinite(predicted) || measured == 0)
    return std::numeric_limits<double>::quiet_NaN();
  return 100 * (predicted - measured) / std::abs(measured);
}

FoldBatchFold missing() {
  return {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN(), -1};
}

// CSV cell: quoted when it holds a separator or a quote.
std::string csvCell(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

}  // namespace

std::string foldBatchMarkdown(const std::vector<FoldBatchEntry>& entries) {
  std::ostringstream out;
  out << "| specimen | label | run | state | hinges (mm) | folds measured | folds predicted | order matches "
         "| "
         "worst force error (%) | stiffness measured (N/mm) | stiffness predicted (N/mm) |\n";
  out << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& e : entries) {
    double worst = std::numeric_limits<double>::quiet_NaN();
    for (std::size_t k = 0; k < std::min(e.measured.size(), e.predicted.size()); ++k) {
      double err = errorPct(e.measured[k].force_n, e.predicted[k].force_n);
      if (std::isfinite(err) && (!std::isfinite(worst) || std::abs(err) > std::abs(worst))) worst = err;
    }
    out << "| " << e.specimen_id << " | " << e.label << " | " << (e.run_id ? std::to_string(e.run_id) : "")
        << " | " << e.state << " | " << hinges(e.hinge_thickness_mm) << " | "
        << (e.run_id && e.state == "completed" ? std::to_string(e.measured.size()) : "") << " | "
        << e.predicted.size() << " | "
        << (e.order_matches < 0 ? ""
            : e.order_matches   ? "yes"
                                : "no")
        << " | " << num(worst, 3) << " | " << num(e.stiffness_measured_n_per_mm) << " | "
        << num(e.stiffness_predicted_n_per_mm) << " |\n";
  }
  out << "\n| specimen | fold | cell measured | cell predicted | force measured (N) | force predicted (N) | "
         "error (%) | compression measured (mm) | compression predicted (mm) |\n";
  out << "|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& e : entries) {
    const std::size_t n = std::max(e.measured.size(), e.predicted.size());
    for (std::size_t k = 0; k < n; ++k) {
      const FoldBatchFold m = k < e.measured.size() ? e.measured[k] : missing();
      const FoldBatchFold p = k < e.predicted.size() ? e.predicted[k] : missing();
      out << "| " << e.specimen_id << " | " << k + 1 << " | " << cellText(m.cell) << " | " << cellText(p.cell)
          << " | " << num(m.force_n) << " | " << num(p.force_n) << " | "
          << num(errorPct(m.force_n, p.force_n), 3) << " | " << num(m.position_mm) << " | "
          << num(p.position_mm) << " |\n";
    }
  }
  return out.str();
}

std::string foldBatchCsv(const std::vector<FoldBatchEntry>& entries) {
  std::ostringstream out;
  out << "specimen,label,run,state,hinge_thickness_mm,fold,cell_measured,cell_predicted,force_measured_n,"
         "force_predicted_n,force_error_pct,position_measured_mm,position_predicted_mm,order_matches\n";
  for (const auto& e : entries) {
    const std::size_t n = std::max<std::size_t>(std::max(e.measured.size(), e.predicted.size()), 1);
    for (std::size_t k = 0; k < n; ++k) {
      const bool any = k < e.measured.size() || k < e.predicted.size();
      const FoldBatchFold m = k < e.measured.size() ? e.measured[k] : missing();
      const FoldBatchFold p = k < e.predicted.size() ? e.predicted[k] : missing();
      out << e.specimen_id << "," << csvCell(e.label) << "," << (e.run_id ? std::to_string(e.run_id) : "")
          << "," << e.state << "," << csvCell(hinges(e.hinge_thickness_mm)) << ","
          << (any ? std::to_string(k + 1) : "") << "," << cellText(m.cell) << "," << cellText(p.cell) << ","
          << num(m.force_n, 6) << "," << num(p.force_n, 6) << "," << num(errorPct(m.force_n, p.force_n), 4)
          << "," << num(m.position_mm, 6) << "," << num(p.position_mm, 6) << ","
          << (e.order_matches < 0 ? "" : std::to_string(e.order_matches)) << "\n";
    }
  }
  return out.str();
}

namespace {

constexpr double kWidth = 900, kHeight = 640;

void paintFoldBatch(draw::Canvas& c, const std::vector<FoldBatchEntry>& entries, const std::string& title) {
  const double W = kWidth, H = kHeight;
  const plot::Style style;
  const draw::Color white{255, 255, 255};
  c.rect(0, 0, W, H, &white, nullptr);
  c.text(40, 34, title, 18, style.ink, draw::Anchor::kStart, true);
  struct Dot {
    double predicted, measured;
    bool same_cell;
  };
  std::vector<Dot> dots;
  std::vector<double> values;
  for (const auto& e : entries) {
    for (std::size_t k = 0; k < std::min(e.measured.size(), e.predicted.size()); ++k) {
      const auto& m = e.measured[k];
      const auto& p = e.predicted[k];
      if (!std::isfinite(m.force_n) || !std::isfinite(p.force_n)) continue;
      dots.push_back({p.force_n, m.force_n, m.cell == p.cell});
      values.push_back(m.force_n);
      values.push_back(p.force_n);
    }
  }
  const plot::Frame f{90, 70, 560, 500};
  plot::Axis x = plot::linearAxis(values, f.x, f.right(), true, 0.08);
  x.lo = 0;
  plot::Axis y = x;
  y.px_lo = f.bottom();
  y.px_hi = f.y;
  plot::drawGrid(c, f, x, y, style);
  plot::drawAxisTitles(c, f, "predicted fold force (N)", "measured fold force (N)", style);
  c.clip(f.x, f.y, f.w, f.h);
  // Equality and the +-15 % band.
  const draw::Color band{120, 144, 156};
  c.polyline({{x.map(0), y.map(0)}, {x.map(x.hi), y.map(x.hi)}}, {style.ink, 1.2, false});
  c.polyline({{x.map(0), y.map(0)}, {x.map(x.hi), y.map(1.15 * x.hi)}}, {band, 1, true});
  c.polyline({{x.map(0), y.map(0)}, {x.map(x.hi), y.map(0.85 * x.hi)}}, {band, 1, true});
  const draw::Color dot{25, 118, 210};
  const draw::Stroke ring{dot, 1.6, false};
  for (const auto& d : dots) {
    if (d.same_cell) {
      c.circle(x.map(d.predicted), y.map(d.measured), 4.5, dot, nullptr);
    } else {
      c.circle(x.map(d.predicted), y.map(d.measured), 4.5, white, &ring);
    }
  }
  c.clearClip();
  // Legend and counts on the right.
  double ly = 100;
  const double lx = 680;
  c.circle(lx + 5, ly - 4, 4.5, dot, nullptr);
  c.text(lx + 18, ly, "fold, cell as predicted", 13, style.ink, draw::Anchor::kStart);
  ly += 22;
  c.circle(lx + 5, ly - 4, 4.5, white, &ring);
  c.text(lx + 18, ly, "fold, another cell", 13, style.ink, draw::Anchor::kStart);
  ly += 22;
  c.polyline({{lx, ly - 4}, {lx + 12, ly - 4}}, {style.ink, 1.2, false});
  c.text(lx + 18, ly, "measured = predicted", 13, style.ink, draw::Anchor::kStart);
  ly += 22;
  c.polyline({{lx, ly - 4}, {lx + 12, ly - 4}}, {band, 1, true});
  c.text(lx + 18, ly, "+-15 %", 13, style.ink, draw::Anchor::kStart);
  ly += 40;
  int completed = 0, matched = 0;
  for (const auto& e : entries) {
    completed += e.state == "completed";
    matched += e.order_matches == 1;
  }
  c.text(lx, ly, std::to_string(entries.size()) + " specimens, " + std::to_string(completed) + " completed",
         13, style.grey, draw::Anchor::kStart);
  ly += 20;
  c.text(lx, ly, std::to_string(dots.size()) + " folds compared", 13, style.grey, draw::Anchor::kStart);
  ly += 20;
  c.text(lx, ly, std::to_string(matched) + " in the predicted order", 13, style.grey, draw::Anchor::kStart);
}

}  // namespace

std::string foldBatchSvg(const std::vector<FoldBatchEntry>& entries, const std::string& title) {
  return draw::svgPicture(kWidth, kHeight, [&](draw::Canvas& c) { paintFoldBatch(c, entries, title); });
}

void writeFoldBatchPicture(const std::vector<FoldBatchEntry>& entries, const std::string& title,
                           const std::string& path) {
  draw::writePicture(path, kWidth, kHeight, [&](draw::Canvas& c) { paintFoldBatch(c, entries, title); });
}

}  // namespace metabench::analysis
