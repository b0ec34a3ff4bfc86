// The records a run emits (start, sample, event, stop). The record bus carries them to subscribers:
// storage, the live stream, CLI progress. Every reading carries its timestamps and units in its field names.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace metabench::daemon {

// Phases of a run, stored as integers in `samples.phase` (documented in the README schema section).
enum class Phase : int {
  kSetup = 0,
  kApproach = 1,
  kPush = 2,
  kReturn = 3,
  kRetract = 4,
  kHold = 5,
  kCycle = 6
};
const char* phaseName(Phase phase);

struct SampleRecord {
  std::int64_t run_id = 0;
  std::int64_t seq = 0;      // 0, 1, 2, ... per run, no gaps
  double t_s = 0;            // bench monotonic time since the run started
  double position_mm = 0;    // stage position as read back
  double force_n = 0;        // gauge force, compression positive
  double deflection_mm = 0;  // position minus contact position minus frame compliance * force
  std::int32_t cycle = 0;    // cycling runs: the cycle number, -1 outside the cycles; single-stroke tests: 0
  Phase phase = Phase::kSetup;
};

// The summary of one completed cycle of a cycling run, computed online by the method's observer, with the
// executor's checkpoint at that cycle boundary (stored with it in one transaction). NaN (and an empty
// `snapped`, a negative `markers_tracked`) is stored as NULL: a spring's cycle has no path error, a
// mechanism's no snap.
struct CycleRecord {
  static constexpr double kNone = std::numeric_limits<double>::quiet_NaN();
  std::int64_t run_id = 0;
  std::int32_t cycle = 0;
  double t_s = 0;  // run clock at the end of the cycle
  double charge_force_n = 0;
  double trigger_force_n = 0;  // NaN when not measured (no pull lobe)
  double stroke_mm = 0;        // NaN when not measured
  double energy_in_mj = 0;
  double energy_out_mj = 0;
  double hysteresis_mj = 0;
  std::optional<bool> snapped = false;
  // Mechanisms: the tracked paths of the cycle against the prediction (NaN on a cycle not tracked), the
  // handle's peak force, and how many of the specimen's markers were seen (-1: the cycle was not tracked).
  double path_rms_mm = kNone;
  double path_max_mm = kNone;
  double handle_force_max_n = kNone;
  int markers_tracked = -1;
  std::string checkpoint;  // JSON: what a resumed run continues from
};

// One marker observation of a frame grabbed during a run, on the run's clock (t_s as in SampleRecord).
struct TrackRecord {
  std::int64_t run_id = 0;
  std::int64_t frame = 0;  // 0, 1, 2, ... per run
  double t_s = 0;
  int marker_id = 0;
  double x_px = 0, y_px = 0;  // marker centre, OpenCV pixel convention
  bool has_mm = false;
  double x_mm = 0, y_mm = 0;  // on the specimen plane, when a calibration or marker size gives the scale
  // Simulated bench: the marker's true centre in the same frame (the bench plane, mm) as the sim camera drew
  // it, and the fraction of it not covered. Stored apart from the measured observations (tracks_truth).
  bool truth = false;
  double visible = 1.0;
};

struct EventRecord {
  std::int64_t run_id = 0;
  double t_s = 0;
  std::string kind;  // contact, snap, limit, fault, estop, abort, stop, resume, info, ...
  std::string detail;
};

}  // namespace metabench::daemon
