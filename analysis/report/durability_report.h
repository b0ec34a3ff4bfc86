// Report picture of a durability run (a bistable spring or a mechanism cycled many times): per-cycle forces
// and energies (a mechanism: peak handle force and path error) over the cycle number, and the raw
// force-deflection curves of a few kept cycles (SVG or PNG).
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "analysis/spring/spring_features.h"

namespace metabench::analysis {

// The summary of one cycle; NaN marks a value that is absent (e.g. no trigger force when the spring did not
// snap back).
struct DurabilityCycle {
  static constexpr double kNone = std::numeric_limits<double>::quiet_NaN();
  std::int64_t cycle = 0;  // numbered from 0
  double t_s = kNone;      // run time of the cycle
  double charge_force_n = kNone;
  double trigger_force_n = kNone;
  double energy_in_mj = kNone;
  double energy_out_mj = kNone;
  double hysteresis_mj = kNone;
  std::optional<bool> snapped;  // absent = not known
  // Mechanisms: the path error of a tracked cycle (NaN on the others), the handle's peak force, the markers
  // seen (-1: not tracked).
  double path_rms_mm = kNone;
  double path_max_mm = kNone;
  double handle_force_max_n = kNone;
  int markers_tracked = -1;
};

// The raw force-deflection curve of one cycle whose samples were kept.
struct DurabilityRawCycle {
  std::int64_t cycle = 0;
  std::string label;               // which one: "first", "middle", "last"
  std::vector<CurvePoint> points;  // in the order recorded
};

// Everything a durability report shows. Any list may be empty.
struct DurabilityReportData {
  std::int64_t run_id = 0;
  std::string specimen;  // label, e.g. "S-0412"
  std::string subtitle;  // e.g. state, start and end time, parameters
  // Cycle 0 characterises the specimen; the test cycles 1..N follow. The last completed cycle is therefore
  // also the number of test cycles completed.
  std::int64_t last_cycle = -1;   // the last completed cycle; -1 = none
  std::int64_t cycles_total = 0;  // N, the planned test cycles (the last planned cycle); 0 = not known
  std::string stop_reason;        // as stored: force_drop, no_snap, break, cycles_done, ...; "" = none
  // A mechanism's run: its force is the peak handle force (reference_charge_force_n and stop_threshold_n are
  // then that force's), and the path error has a threshold of its own.
  bool mechanism = false;
  double stop_path_rms_mm = DurabilityCycle::kNone;  // NaN or 0 = off
  double reference_charge_force_n = DurabilityCycle::kNone;
  double stop_threshold_n = DurabilityCycle::kNone;  // the charge force that ends the run
  double stop_drop_pct = DurabilityCycle::kNone;     // the threshold as a drop from the reference, in %
  std::vector<DurabilityCycle> cycles;               // in ascending cycle order; may be thinned
  std::vector<DurabilityRawCycle> raw;               // at most a few curves
  std::vector<std::int64_t> resumed_at;              // the first listed cycle after each resume of the run
  bool resumed_exact = false;  // resumed_at names the cycles resumed at (else: estimated)
  std::string note;            // footer line
};

// A short explanation of a stop reason for people ("the specimen broke"); an unknown code is returned as it
// is, "" as "not stopped". `mechanism`: the force of force_drop is the peak handle force.
std::string durabilityStopReasonText(const std::string& stop_reason, bool mechanism = false);

// The picture (1100 × 1180 px): charge and trigger force over the cycle number (log axis from cycle 1,
// the characterisation cycle 0 left of an axis break) with the reference level and the dashed stop threshold;
// energy in, out and hysteresis over the cycle number; both with a line where the run was resumed; the raw
// curves overlaid beside a table of key figures. A mechanism's run shows the peak handle force with its
// reference and threshold instead of the spring's forces, and the path error (RMS and largest, tracked cycles
// joined, with the dashed stop_path_rms_mm and a triangle where a tracked cycle saw no marker) instead of the
// energies; its raw curves are force over handle travel.
std::string durabilityReportSvg(const DurabilityReportData& report);
std::vector<unsigned char> durabilityReportPng(const DurabilityReportData& report, double scale = 1.5);
// Writes SVG or PNG, chosen by the extension of `path` (.svg / .png, case-insensitive). Throws
// std::invalid_argument for another extension and std::runtime_error when the file cannot be written.
void writeDurabilityReport(const DurabilityReportData& report, const std::string& path);

}  // namespace metabench::analysis
