// Spring-sweep tables (Markdown, CSV) and the parameter-grid heat-map picture.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "analysis/report/canvas.h"
#include "analysis/report/spring_report.h"

namespace metabench::analysis {

namespace {

using draw::Anchor;
using draw::Color;
using draw::Stroke;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

double param(const SweepResult& r, const char* key) {
  auto it = r.params.find(key);
  return it == r.params.end() ? kNaN : it->second;
}

struct Quantity {
  const char* label;
  const char* unit;
  const char* key;
  double SpringQuantities::*field;
};

const Quantity kQuantities[] = {
    {"charge force", "N", "charge_force_n", &SpringQuantities::charge_force_n},
    {"trigger force", "N", "trigger_force_n", &SpringQuantities::trigger_force_n},
    {"stroke", "mm", "stroke_mm", &SpringQuantities::stroke_mm},
    {"charge energy", "mJ", "charge_energy_mj", &SpringQuantities::charge_energy_mj},
    {"trigger energy", "mJ", "trigger_energy_mj", &SpringQuantities::trigger_energy_mj},
    {"output energy", "mJ", "output_energy_mj", &SpringQuantities::output_energy_mj},
};

const char* kParamKeys[] = {"arm_angle_deg", "bridge_length_ratio", "bridge_thickness_factor",
                            "bridge_buckle_ratio"};

std::string value(const std::optional<SpringQuantities>& q, double SpringQuantities::*field, int decimals) {
  if (!q || !q->bistable) return "";
  const double v = (*q).*field;
  if (std::isnan(v)) return "";
  return fmt(("%." + std::to_string(decimals) + "f").c_str(), v);
}

// Perceptually ordered colour ramp (viridis control points, Smith & van der Walt 2015), t in [0, 1].
Color ramp(double t) {
  static const double c[][3] = {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}};
  t = std::clamp(t, 0.0, 1.0) * 4;
  const int i = std::min(3, static_cast<int>(t));
  const double f = t - i;
  auto mix = [&](int k) {
    return static_cast<unsigned char>(std::lround(c[i][k] + (c[i + 1][k] - c[i][k]) * f));
  };
  return {mix(0), mix(1), mix(2)};
}

bool identified(const std::vector<SweepResult>& results) {
  return std::any_of(results.begin(), results.end(), [](auto& r) { return r.specimen_id > 0; });
}

std::string idCell(std::int64_t id) {
  return id > 0 ? std::to_string(id) : std::string();
}

std::string csvText(const std::string& text) {
  if (text.find_first_of(",\"\n\r") == std::string::npos) return text;
  std::string out = "\"";
  for (char c : text) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string markdownText(const std::string& text) {
  std::string out;
  for (char c : text) out += c == '|' ? std::string("\\|") : std::string(1, c);
  return out;
}

}  // namespace

std::string sweepTableMarkdown(const std::vector<SweepResult>& results) {
  const bool any_meas =
      std::any_of(results.begin(), results.end(), [](auto& r) { return r.measured.has_value(); });
  const bool any_pred =
      std::any_of(results.begin(), results.end(), [](auto& r) { return r.predicted.has_value(); });
  const bool ids = identified(results);
  std::ostringstream out;
  if (ids) out << "| specimen | label | run ";
  out << "| arm angle [deg] | bridge length [% wall] | bridge thickness [x t] | buckle [% bridge] |";
  for (const auto& q : kQuantities) {
    if (any_meas) out << ' ' << q.label << " meas. [" << q.unit << "] |";
    if (any_pred) out << ' ' << q.label << " pred. [" << q.unit << "] |";
  }
  if (any_meas) out << " bistable meas. |";
  if (any_pred) out << " bistable pred. |";
  out << "\n|";
  const int cols = 3 * ids + 4 + 6 * (any_meas + any_pred) + any_meas + any_pred;
  for (int i = 0; i < cols; ++i) out << "---:|";
  out << '\n';
  for (const auto& r : results) {
    if (ids)
      out << "| " << idCell(r.specimen_id) << " | " << markdownText(r.label) << " | " << idCell(r.run_id)
          << ' ';
    out << "| " << fmt("%.0f", param(r, "arm_angle_deg")) << " | "
        << fmt("%.0f", 100 * param(r, "bridge_length_ratio")) << " | "
        << fmt("%.2f", param(r, "bridge_thickness_factor")) << " | "
        << fmt("%.0f", 100 * param(r, "bridge_buckle_ratio")) << " |";
    for (const auto& q : kQuantities) {
      if (any_meas) out << ' ' << value(r.measured, q.field, 2) << " |";
      if (any_pred) out << ' ' << value(r.predicted, q.field, 2) << " |";
    }
    auto flag = [](const std::optional<SpringQuantities>& q) { return !q ? "" : q->bistable ? "yes" : "no"; };
    if (any_meas) out << ' ' << flag(r.measured) << " |";
    if (any_pred) out << ' ' << flag(r.predicted) << " |";
    out << '\n';
  }
  out << "\nEmpty cells: the spring is not bistable (or was not measured).\n";
  return out.str();
}

std::string sweepTableCsv(const std::vector<SweepResult>& results) {
  const bool ids = identified(results);
  std::ostringstream out;
  if (ids) out << "specimen_id,label,run_id,";
  for (const char* k : kParamKeys) out << k << ',';
  out << "source,bistable";
  for (const auto& q : kQuantities) out << ',' << q.key;
  out << '\n';
  for (const auto& r : results) {
    for (auto [source, q] : {std::pair{"measured", &r.measured}, std::pair{"predicted", &r.predicted}}) {
      if (!q->has_value()) continue;
      if (ids) out << idCell(r.specimen_id) << ',' << csvText(r.label) << ',' << idCell(r.run_id) << ',';
      for (const char* k : kParamKeys) out << fmt("%.6g", param(r, k)) << ',';
      out << source << ',' << ((*q)->bistable ? 1 : 0);
      for (const auto& qu : kQuantities) {
        const double v = (**q).*qu.field;
        out << ',' << (std::isnan(v) ? std::string() : fmt("%.6g", v));
      }
      out << '\n';
    }
  }
  return out.str();
}

namespace {

struct GridLayout {
  double width, height;
};

GridLayout sweepLayout(const std::vector<SweepResult>& results);
void drawSweep(draw::Canvas& canvas, const std::vector<SweepResult>& results, bool measured,
               const std::string& title);

}  // namespace

std::string sweepGridSvg(const std::vector<SweepResult>& results, bool measured, const std::string& title) {
  const GridLayout l = sweepLayout(results);
  return draw::svgPicture(l.width, l.height,
                          [&](draw::Canvas& c) { drawSweep(c, results, measured, title); });
}

std::vector<unsigned char> sweepGridPng(const std::vector<SweepResult>& results, bool measured,
                                        const std::string& title, double scale) {
  const GridLayout l = sweepLayout(results);
  return draw::pngPicture(
      l.width, l.height, [&](draw::Canvas& c) { drawSweep(c, results, measured, title); }, scale);
}

namespace {

struct Axes3 {
  std::vector<double> angles, lengths, strengths;
};

Axes3 sweepAxes(const std::vector<SweepResult>& results) {
  std::set<double> angles, lengths, strengths;
  for (const auto& r : results) {
    angles.insert(param(r, "arm_angle_deg"));
    lengths.insert(param(r, "bridge_length_ratio"));
    strengths.insert(param(r, "bridge_thickness_factor"));
  }
  return {
      {angles.begin(), angles.end()}, {lengths.begin(), lengths.end()}, {strengths.begin(), strengths.end()}};
}

constexpr double kCell = 34, kGap = 46, kLeft = 196, kTop = 106;

GridLayout sweepLayout(const std::vector<SweepResult>& results) {
  const Axes3 ax = sweepAxes(results);
  const double panel_w = kCell * ax.lengths.size(), panel_h = kCell * ax.strengths.size();
  return {kLeft + ax.angles.size() * (panel_w + kGap) + 90, kTop + 6 * (panel_h + 64) + 40};
}

void drawSweep(draw::Canvas& canvas, const std::vector<SweepResult>& results, bool measured,
               const std::string& title) {
  draw::Canvas* c = &canvas;
  const Axes3 ax = sweepAxes(results);
  const std::vector<double>&av = ax.angles, &lv = ax.lengths, &sv = ax.strengths;
  const double cell = kCell, gap = kGap, left = kLeft, top = kTop, panel_w = cell * lv.size(),
               panel_h = cell * sv.size();
  const double row_h = panel_h + 64;
  const Color ink{33, 37, 41}, grey{108, 117, 125}, hatch{206, 212, 218}, none{248, 249, 250};
  c->text(24, 34, title, 20, ink, Anchor::kStart, true);
  c->text(24, 56,
          std::string(measured ? "Measured" : "Predicted") +
              " quantities over the bridge grid, one panel per arm angle; hatched cells: not bistable.",
          12, grey, Anchor::kStart);
  c->text(24, 72,
          "Bridge strength pairs the bridge thickness (x spring thickness, shown) with its buckle: 1.05/8 %, "
          "1.25/16 %, 1.45/24 %, 1.65/32 %, 1.85/40 %.",
          12, grey, Anchor::kStart);
  std::map<std::pair<int, std::pair<int, int>>, const SweepResult*> at;
  auto index = [](const std::vector<double>& v, double x) {
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (std::abs(v[i] - x) < 1e-9) return static_cast<int>(i);
    }
    return -1;
  };
  for (const auto& r : results) {
    at[{index(av, param(r, "arm_angle_deg")),
        {index(lv, param(r, "bridge_length_ratio")), index(sv, param(r, "bridge_thickness_factor"))}}] = &r;
  }
  for (std::size_t qi = 0; qi < 6; ++qi) {
    const Quantity& q = kQuantities[qi];
    const double y0 = top + qi * row_h;
    // Common colour scale per quantity across the arm angles, over the bistable springs.
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const auto& r : results) {
      const auto& v = measured ? r.measured : r.predicted;
      if (v && v->bistable && std::isfinite((*v).*q.field)) {
        lo = std::min(lo, (*v).*q.field);
        hi = std::max(hi, (*v).*q.field);
      }
    }
    c->text(24, y0 + panel_h / 2 - 4, q.label, 14, ink, Anchor::kStart, true);
    c->text(24, y0 + panel_h / 2 + 14, std::string("[") + q.unit + "]", 12, grey, Anchor::kStart);
    for (std::size_t ai = 0; ai < av.size(); ++ai) {
      const double x0 = left + ai * (panel_w + gap);
      if (qi == 0)
        c->text(x0 + panel_w / 2, top - 14, fmt("arm angle %.0f deg", av[ai]), 14, ink, Anchor::kMiddle,
                true);
      for (std::size_t li = 0; li < lv.size(); ++li) {
        for (std::size_t si = 0; si < sv.size(); ++si) {
          const double x = x0 + li * cell, y = y0 + (sv.size() - 1 - si) * cell;
          auto it = at.find({static_cast<int>(ai), {static_cast<int>(li), static_cast<int>(si)}});
          const SweepResult* r = it == at.end() ? nullptr : it->second;
          const auto* v = r ? (measured ? &r->measured : &r->predicted) : nullptr;
          Stroke white{{255, 255, 255}, 1};
          if (!v || !v->has_value()) {
            c->rect(x, y, cell, cell, &none, &white);
            continue;
          }
          const double val = (**v).*q.field;
          if (!(*v)->bistable || !std::isfinite(val)) {
            c->rect(x, y, cell, cell, &none, &white);
            for (int k = 1; k < 4; ++k) {
              const double o = k * cell / 4;
              c->polyline({{x + o, y + cell}, {x + cell, y + o}}, {hatch, 1});
              c->polyline({{x, y + o}, {x + o, y}}, {hatch, 1});
            }
            continue;
          }
          const double t = hi > lo ? (val - lo) / (hi - lo) : 0.5;
          const Color fill = ramp(t);
          c->rect(x, y, cell, cell, &fill, &white);
          const Color txt = t > 0.55 ? ink : Color{255, 255, 255};
          c->text(x + cell / 2, y + cell / 2 + 4, val >= 10 ? fmt("%.0f", val) : fmt("%.1f", val), 10, txt,
                  Anchor::kMiddle);
        }
      }
      // Axes of the panel.
      for (std::size_t li = 0; li < lv.size(); ++li) {
        c->text(x0 + li * cell + cell / 2, y0 + panel_h + 14, fmt("%.0f", 100 * lv[li]), 10, grey,
                Anchor::kMiddle);
      }
      c->text(x0 + panel_w / 2, y0 + panel_h + 30, "bridge length [% wall]", 11, grey, Anchor::kMiddle);
      if (ai == 0) {
        for (std::size_t si = 0; si < sv.size(); ++si) {
          c->text(x0 - 6, y0 + (sv.size() - 1 - si) * cell + cell / 2 + 4, fmt("%.2f", sv[si]), 10, grey,
                  Anchor::kEnd);
        }
        c->text(x0 - 40, y0 + panel_h / 2, "bridge strength", 11, grey, Anchor::kMiddle, false, true);
      }
    }
    // Colour bar.
    const double bx = left + av.size() * (panel_w + gap) - gap + 18;
    for (int k = 0; k < 20; ++k) {
      const Color col = ramp((k + 0.5) / 20);
      c->rect(bx, y0 + panel_h - (k + 1) * panel_h / 20, 12, panel_h / 20 + 0.5, &col, nullptr);
    }
    if (std::isfinite(lo)) {
      c->text(bx + 16, y0 + panel_h, fmt(hi - lo >= 10 ? "%.0f" : "%.2f", lo), 10, grey, Anchor::kStart);
      c->text(bx + 16, y0 + 10, fmt(hi - lo >= 10 ? "%.0f" : "%.2f", hi), 10, grey, Anchor::kStart);
    }
  }
}

}  // namespace

}  // namespace metabench::analysis
