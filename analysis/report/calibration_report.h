// Report picture of a calibration: its runs measured against the prediction before (the nominal model) and
// after (the calibration), its parameters with their standard errors, and its per-quantity errors (SVG or
// PNG).
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "analysis/spring/spring_features.h"

namespace metabench::analysis {

// One calibration parameter as stored: sigma NaN where there is none (held or not fitted).
struct CalibrationParamRow {
  std::string name;
  double value;
  double sigma;
  std::string unit;    // "" for a factor
  std::string status;  // "fitted", "at bound", "held (not identified)", "not fitted"
};

// Per quantity, the errors of the predictions over a set of runs, mean and max: before (without this
// calibration) and after (with it). A result's error is |predicted - measured| / |measured| in %; a
// comparison with a run's own data (a mechanism's path RMS) is in its unit. NaN where a side has none.
struct CalibrationErrorRow {
  std::string quantity;  // as people read it: "charge force [N]"
  double before_mean, before_max, after_mean, after_max;
  int runs;
  std::string unit = "%";  // of the four values
};

struct CalibrationErrorTable {
  std::string title;  // "validation on runs not fitted (5 runs)"
  std::vector<CalibrationErrorRow> rows;
};

// A spring run: its measured push and return strokes beside the predictions along them.
struct CalibrationCurvePanel {
  std::string title;        // "run 12  S-3"
  bool validation = false;  // a run not fitted
  std::vector<CurvePoint> measured_push, measured_return;
  std::vector<CurvePoint> nominal_push, nominal_return;
  std::vector<CurvePoint> calibrated_push, calibrated_return;
};

// A fold of a fold-row run, paired by cell with the predicted folds of the same cell; NaN where absent (no
// compression measured, no predicted fold of that cell).
struct CalibrationFold {
  std::string run;  // "run 12" (the folds of one run are listed together)
  bool validation = false;
  int fold = 0;  // 1-based, in the order measured
  int cell = -1;
  double measured_force_n, nominal_force_n, calibrated_force_n;
  double measured_position_mm, nominal_position_mm, calibrated_position_mm;
};

// A frame run: the frame's deflection (stage travel from contact minus the rigid stop's own, the run's
// contact offset as the fit profiled it) over the force, in the order recorded.
struct CalibrationFrameRun {
  std::string label;                    // "run 3"
  std::vector<CurvePoint> points;       // d_mm = frame deflection, f_n = force
  double fit_from_n = 0, fit_to_n = 0;  // the force window the fit used
};

// A tracked marker position of a mechanism run beside the nominal and the calibrated prediction of its
// vertex at the same stage deflection, each prediction aligned to all of the run's tracked positions by one
// rotation and shift (the tracker's frame, mm): their distance is the rigid path error.
struct CalibrationPathPoint {
  double d_mm = 0;  // stage deflection of its frame
  int marker = 0;   // marker id
  double x_mm = 0, y_mm = 0;
  double nominal_x_mm = 0, nominal_y_mm = 0;
  double calibrated_x_mm = 0, calibrated_y_mm = 0;
};

// A mechanism (motion) run: its measured handle force over stage deflection, push and return, beside both
// predictions at its samples (`force`: d_mm = stage deflection, f_n = handle force), and its tracked marker
// positions beside both predictions, in the order recorded.
struct CalibrationMechanismPanel {
  CalibrationCurvePanel force;  // its title and validation mark are the run's
  std::vector<CalibrationPathPoint> paths;
  // The run's rigid path RMS under both predictions (NaN: unknown).
  double nominal_path_rigid_rms_mm = NAN, calibrated_path_rigid_rms_mm = NAN;
};

enum class CalibrationReportKind { kSpring, kFold, kFrame, kMechanism };

struct CalibrationReportData {
  CalibrationReportKind kind = CalibrationReportKind::kSpring;
  std::string title;     // "calibration 4   bit-cell (bistable_spring)"
  std::string subtitle;  // scope, state, runs, date
  std::string nominal_label = "nominal model", calibrated_label = "calibrated";  // legend names
  std::vector<CalibrationParamRow> params;
  std::vector<CalibrationErrorTable> errors;              // drawn in this order
  std::vector<CalibrationCurvePanel> panels;              // a spring calibration's runs (at most 6 drawn)
  std::vector<CalibrationFold> folds;                     // a fold-row calibration's folds
  std::vector<CalibrationMechanismPanel> mechanism_runs;  // a mechanism calibration's runs (at most 6 drawn)
  // A frame calibration: its runs, the fitted compliance ± sigma and the one in use before it (NaN: unknown).
  std::vector<CalibrationFrameRun> frame_runs;
  double compliance_mm_per_n = 0, compliance_sigma_mm_per_n = 0, previous_compliance_mm_per_n = 0;
  std::vector<std::string> notes;  // footer lines (wrapped to the width)
};

// The most spring (or mechanism) panels the picture draws (3 across, 2 down).
inline constexpr std::size_t kMaxCalibrationPanels = 6;

// The picture: 1100 px wide, as tall as its panels and tables need. Spring: one panel per run (measured push
// and return solid, the nominal prediction dashed, the calibrated one solid, one legend over all), fitted and
// validation runs marked. Fold row: the fold force and, where measured, the compression of every fold,
// measured (dot) beside the nominal (ring) and calibrated (triangle) prediction of the same cell, the folds
// of each run together, validation runs shaded. Frame: each run's frame deflection over force with the
// fitted compliance line, its ± sigma band and the compliance in use before. Mechanism: per run (three
// across) its handle force over stage deflection drawn as a spring's, and under it the rigid path error of
// each marker over stage deflection, nominal (dashed) and calibrated, with the run's RMS of both. Under the
// plots: the parameter table (held parameters marked) and the error tables (each row in its unit).
std::string calibrationReportSvg(const CalibrationReportData& report);
std::vector<unsigned char> calibrationReportPng(const CalibrationReportData& report, double scale = 1.5);
// Writes SVG or PNG, chosen by the extension of `path` (.svg / .png, case-insensitive). Throws
// std::invalid_argument for another extension and std::runtime_error when the file cannot be written.
void writeCalibrationReport(const CalibrationReportData& report, const std::string& path);

}  // namespace metabench::analysis
