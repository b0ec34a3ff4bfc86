// Report pictures of spring tests: a force-displacement plot with a quantity table (SVG or PNG), and the
// thesis-style tables and parameter-grid picture of a spring sweep.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "analysis/spring/spring_features.h"
#include "sim/params.h"

namespace metabench::analysis {

struct PlotSeries {
  std::string label;               // legend text, e.g. "measured push"
  std::vector<CurvePoint> points;  // in the order travelled
};

// One row of the quantity table; NaN marks a value that is absent (not measured / not predicted).
struct QuantityRow {
  std::string name;  // "charge force"
  std::string unit;  // "N"
  double measured;
  double predicted;
  std::string footnote = {};  // printed under the table, the row marked with "*"
};

// Everything a force-displacement report shows. Any series may be empty; key points are drawn when present.
struct ReportData {
  std::string title;     // e.g. "S-0412  bistable spring  run 17"
  std::string subtitle;  // e.g. model, date, calibration
  PlotSeries measured_push, measured_return;
  PlotSeries predicted_push, predicted_return;
  std::optional<SpringKeyPoints> measured_points, predicted_points;
  std::vector<QuantityRow> rows;
  std::string note;  // footer line (e.g. gauge noise, travel)
};

// The table rows for the six spring quantities, output/charge (losses; footnoted: the prediction is elastic,
// so its ratio is 1 by construction), output/trigger (the thesis's fan-out measure: 2 or more allows
// bifurcation) and bistability; either side may be null.
std::vector<QuantityRow> springQuantityRows(const SpringQuantities* measured,
                                            const SpringQuantities* predicted);

// A report for a measurement (may be null) beside a prediction (may be null).
ReportData springReport(const std::string& title, const std::string& subtitle,
                        const SpringPrediction* measured, const SpringPrediction* predicted);

// The picture as SVG text (1100 × 660 px view box).
std::string forceDisplacementSvg(const ReportData& report);
// The same picture as PNG bytes (rendered with OpenCV at `scale` × 1100 × 660 px).
std::vector<unsigned char> forceDisplacementPng(const ReportData& report, double scale = 1.5);
// Writes SVG or PNG, chosen by the extension of `path` (.svg / .png, case-insensitive). Throws
// std::invalid_argument for another extension and std::runtime_error when the file cannot be written.
void writeForceDisplacementReport(const ReportData& report, const std::string& path);

// One spring of a sweep with whatever is known about it.
struct SweepResult {
  // Which specimen and run the row is (a measured batch); 0 / "" for a prediction-only sweep, whose tables
  // then have no such columns.
  std::int64_t specimen_id = 0;
  std::string label;
  std::int64_t run_id = 0;
  sim::ParamValues params;  // bit-cell parameters (arm_angle_deg, bridge_length_ratio, ...)
  std::optional<SpringQuantities> measured;
  std::optional<SpringQuantities> predicted;
};

// Thesis-style tables: one row per spring, parameters then quantities (measured and/or predicted columns).
std::string sweepTableMarkdown(const std::vector<SweepResult>& results);
std::string sweepTableCsv(const std::vector<SweepResult>& results);
// Small-multiple heat maps: one row per quantity, one panel per arm angle, bridge length across and bridge
// strength up; non-bistable cells hatched. `measured` picks the measured values (else predicted).
std::string sweepGridSvg(const std::vector<SweepResult>& results, bool measured, const std::string& title);
// The same picture as PNG bytes.
std::vector<unsigned char> sweepGridPng(const std::vector<SweepResult>& results, bool measured,
                                        const std::string& title, double scale = 1.5);

}  // namespace metabench::analysis
