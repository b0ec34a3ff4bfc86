// Report picture of a fold row: force over compression with every fold marked and labelled with its cell,
// beside a table of the folds (SVG or PNG).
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

struct FoldReportData {
  std::string title;                       // e.g. "Predicted fold row, ninjaflex"
  std::string subtitle;                    // e.g. the hinge list
  std::vector<CurvePoint> curve;           // d_mm = compression from contact, in the order travelled
  std::vector<FoldMark> folds;             // in the order they happened
  std::vector<double> hinge_thickness_mm;  // per cell, for the table; may be empty
  std::string note;                        // footer line
};

// The picture (1100 × 640 px).
std::string foldReportSvg(const FoldReportData& report);
// Writes SVG or PNG, chosen by the extension of `path` (.svg / .png, case-insensitive). Throws
// std::invalid_argument for another extension and std::runtime_error when the file cannot be written.
void writeFoldReport(const FoldReportData& report, const std::string& path);

}  // namespace metabench::analysis
