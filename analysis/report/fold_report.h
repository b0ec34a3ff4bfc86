// Report picture of a fold row: force over compression with every fold marked and labelled with its cell,
// beside a table of the folds (SVG or PNG); a prediction alone, or a measured test over its prediction.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "analysis/spring/spring_features.h"

namespace metabench::analysis {

// One fold as the picture shows it.
struct FoldMark {
  std::size_t cell;    // 0-based from the left
  double force_n;      // the force at which it folded
  double position_mm;  // compression from contact
};

// What the picture shows. `curve` and `folds` are the prediction; with a measurement (`measured` or
// `measured_folds` not empty) the picture compares the two, else it shows the prediction alone.
struct FoldReportData {
  std::string title;                       // e.g. "Predicted fold row, ninjaflex"
  std::string subtitle;                    // e.g. the hinge list
  std::vector<CurvePoint> curve;           // d_mm = compression from contact, in the order travelled
  std::vector<FoldMark> folds;             // in the order they happened
  std::vector<double> hinge_thickness_mm;  // per cell, for the prediction-only table; may be empty
  std::string note;                        // footer line
  // The measured test: force over compression from contact in the order travelled, and the folds detected in
  // it in the order they happened, each attributed to its cell. The K-th measured fold is compared with the
  // K-th predicted one.
  std::vector<CurvePoint> measured;
  std::vector<FoldMark> measured_folds;
  std::string measured_label = "measured", predicted_label = "predicted";  // legend names of the two curves
};

// The picture (1100 × 640 px). Prediction only: the curve with each fold marked and labelled "cell C", and
// the folds in order. Compared: the measured curve (solid) over the predicted one (dashed), the measured
// folds filled and labelled "K: cell C" (one without a compression, a published force alone, as a dashed
// level across the plot labelled at its right end), the predicted ones hollow, a legend, and the table
// "folds, measured vs predicted" (cells that differ highlighted, errors as plot::relativeErrorPct, "-" where
// one side has no K-th fold).
std::string foldReportSvg(const FoldReportData& report);
// The same picture as PNG bytes (rendered with OpenCV at `scale` × 1100 × 640 px).
std::vector<unsigned char> foldReportPng(const FoldReportData& report, double scale = 1.5);
// Writes SVG or PNG, chosen by the extension of `path` (.svg / .png, case-insensitive). Throws
// std::invalid_argument for another extension and std::runtime_error when the file cannot be written.
void writeFoldReport(const FoldReportData& report, const std::string& path);

}  // namespace metabench::analysis
