// Report picture of a mechanism motion run: each tracked marker's path over its predicted one on the
// mechanism's rest outline (equal axis scale, mm), the handle force over handle travel measured over
// predicted, and a table of the path errors and the handle force (SVG or PNG).
#pragma once

#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "analysis/spring/spring_features.h"

namespace metabench::analysis {

// A point of a marker's path in the prediction's bench frame: x along the stage axis from the handle's rest,
// y across it (mm), at handle travel s.
struct MotionPathPoint {
  double s_mm, x_mm, y_mm;
};

// One cell of the mechanism at rest, as a polygon in the same frame.
struct MotionCellOutline {
  std::string cell;                      // "i_j"
  char type = 'R';                       // 'R' rigid, 'S' shear (as in the mechanism file), 'C' a cover plate
  std::vector<MotionPathPoint> corners;  // s_mm unused
};

// One tracked vertex.
struct MotionMarkerPaths {
  std::string vertex;  // "i_j"
  int marker_id = 0;
  std::vector<MotionPathPoint> predicted;  // over the stroke, s increasing
  // The tracked positions mapped into the prediction's frame (the inverse of the run's alignment), in
  // observation order; empty when the marker was never seen (or nothing could be aligned).
  std::vector<MotionPathPoint> tracked;
  std::size_t observations = 0;  // how often the camera saw it (before any thinning)
  double rms_mm = NAN;           // measured, after the alignment
  double truth_rms_mm = NAN;     // sim_truth (simulated bench)
};

// A row of the table: a quantity measured, predicted and, on the simulated bench, the virtual print's truth
// (NaN where a source has none).
struct MotionQuantity {
  std::string label;  // e.g. "path rms"
  std::string unit;   // "mm", "N", "" (drawn as [unit] after the label)
  double measured = NAN, predicted = NAN, truth = NAN;
  int decimals = -1;  // fixed decimals (a scale: 4, a count: 0); -1: 3 significant figures
};

// The similarity that maps the prediction onto the tracked positions: tracked ≈ scale · R(rotation) ·
// predicted + translation.
struct MotionAlignment {
  bool valid = false;
  double scale = 1, rotation_deg = 0, tx_mm = 0, ty_mm = 0;
  std::size_t pairs = 0;  // paired observations it was fitted to
};

struct MotionReportData {
  std::string title;     // e.g. "FOUR-BAR   mechanism motion   run 12"
  std::string subtitle;  // state, time, speed, stroke
  std::string note;      // footer line
  std::vector<MotionCellOutline> outline;
  std::vector<MotionMarkerPaths> markers;
  // Handle force over handle travel (d_mm = s): the prediction, and the measured push and return.
  std::vector<CurvePoint> predicted_force, push, back;
  std::vector<MotionQuantity> quantities;  // in the order to list them
  MotionAlignment alignment;
  // Said in the paths panel when no marker has a tracked path (e.g. "no tracks stored for this run").
  std::string no_tracks = "no tracked markers";
};

// The picture (1240 × 820 px). Top left: the rest outline (cells filled light, rigid and shear apart), per
// marker its predicted path dashed and its tracked path solid in one colour, a dot at its rest position and
// the label "vertex i_j (id N)" ("... not tracked" for a marker never seen), an arrow the way the stage
// drives the handle, equal scale on both axes in mm. Under it, each marker's distance from its predicted
// position over the handle travel (at the outline's scale the two paths lie on each other). Right: the handle
// force over travel (measured push and return over the dashed prediction), the table (the quantities, then
// each marker's rms, "not tracked" where it was never seen) and the alignment.
std::string motionReportSvg(const MotionReportData& report);
// The same picture as PNG bytes (rendered with OpenCV at `scale` × 1240 × 820 px).
std::vector<unsigned char> motionReportPng(const MotionReportData& report, double scale = 1.5);
// Writes SVG or PNG, chosen by the extension of `path` (.svg / .png, case-insensitive). Throws
// std::invalid_argument for another extension and std::runtime_error when the file cannot be written.
void writeMotionReport(const MotionReportData& report, const std::string& path);

}  // namespace metabench::analysis
