// Other benches' runs as the lab database holds them, for copying into this bench's database (`metabench lab
// fetch`, README "Many benches"): which runs a request names, whether each can be copied, and each one whole
// (run, samples, results, events, cycles).
//
// Threads: each function uses the connection it is given, on the caller's thread. Errors: LabRefused
// (daemon/lab/lab_share.h) for a request the lab database cannot honour, PgError from the connection.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "daemon/lab/pg.h"

namespace metabench::daemon::lab {

// A run of the lab database as a fetch selects it.
struct LabRunRef {
  std::int64_t global_id = 0;
  std::string bench;  // the bench it ran on
  std::int64_t local_id = 0;
  std::string method, state, source;
  std::int64_t sample_count = 0;    // the samples its bench recorded
  std::int64_t samples_in_lab = 0;  // those the lab database holds (samples = "all" on its bench)
  std::optional<std::int64_t> specimen_global_id;
  std::string specimen_bench;  // where its specimen was registered ("lab": lab-wide)
  std::int64_t specimen_local_id = 0;
  std::string label, cell_type;
};

// What a fetch names: lab-wide run ids, or every completed run of one specimen label or one print batch.
struct FetchSelection {
  std::vector<std::int64_t> global_ids;
  std::string specimen_label;
  std::string batch;
};

// The runs `selection` names, in global id order. Global ids: every one the lab database has (`missing`
// receives the others). A label or a batch: the completed runs on benches other than `own_bench` of the
// specimens of that label or batch (LabRefused when the label is registered more than once).
std::vector<LabRunRef> selectLabRuns(PgConnection& c, const FetchSelection& selection,
                                     const std::string& own_bench, std::vector<std::int64_t>& missing);

// Why a run cannot be copied into the bench `own_bench` (empty when it can): this bench's own, not
// completed, an imported recording or dataset, the load frame's, a motion run (its tracked paths are not in
// the lab database), or samples the lab database does not hold.
std::string whyNotFetchable(const LabRunRef& run, const std::string& own_bench);

struct LabSample {
  std::int64_t seq = 0;
  double t_s = 0, position_mm = 0, force_n = 0, deflection_mm = 0;
  std::int32_t cycle = 0;
  int phase = 0;
  bool discarded = false;
};

// A run copied whole: its columns as text (times ISO 8601 UTC with milliseconds, JSON as text), its rows.
struct LabRunCopy {
  LabRunRef ref;
  std::string method_params, bench_config, plan, error, created_at;
  PgParam stop_reason, checkpoint, started_at, ended_at, calibration_local_id;
  std::vector<LabSample> samples;
  struct Result {
    std::string name, source;
    std::optional<double> value;
    std::string unit;
  };
  std::vector<Result> results;
  struct Event {
    double t_s = 0;
    std::string kind, detail;
  };
  std::vector<Event> events;
  // cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, energy_in_mj, energy_out_mj, hysteresis_mj,
  // snapped, path_rms_mm, path_max_mm, handle_force_max_n, markers_tracked: text or NULL.
  std::vector<std::vector<PgParam>> cycles;
};

// Reads run `ref` whole in one transaction (a consistent snapshot). Throws LabRefused when the lab database
// no longer holds all of its samples.
LabRunCopy readLabRun(PgConnection& c, const LabRunRef& ref);

}  // namespace metabench::daemon::lab
