// What the dashboard shows of the lab (README "Dashboard", "Many benches"): read from the lab database over a
// short-lived connection of its own, so that a slow or absent lab server costs the caller at most its timeout
// and never touches the replicator, the sampler or local storage.
#pragma once

#include <nlohmann/json.hpp>

#include "config/bench_config.h"

namespace metabench::daemon::lab {

// Every bench of the lab with what it is running or has queued (the view bench_current_runs):
// {"configured": true, "reachable": true, "benches": [{"bench", "name", "last_seen", "runs": [{"local_id",
// "global_id", "method", "state", "started_at", "label", "batch"}]}]} in bench order; runs empty when idle.
// When the lab database cannot be read within about timeout_s (connect and query each), {"configured": true,
// "reachable": false, "error"}. Never throws. Blocks the calling thread: call it from a request thread.
nlohmann::json labBenches(const config::LabConfig& lab, double timeout_s);

}  // namespace metabench::daemon::lab
