// Other benches' specimens written into the bench database (README "Many benches", "What a bench pulls"):
// a new one is copied in with its origin, an edited one updates its copy, and a label this bench has under
// another specimen is recorded in lab_conflicts (with an event) instead of being merged.
//
// Threads: applyLabSpecimens runs on the storage writer's thread, inside the caller's transaction (the
// replicator hands it to Storage::execute). Errors: StorageError from SQLite; the caller's transaction then
// rolls back whole.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

struct sqlite3;

namespace metabench::daemon::lab {

// A specimen row of the lab database as the bench pulls it.
struct LabSpecimen {
  std::int64_t global_id = 0;
  std::string bench;  // where it was registered ('lab': lab-wide)
  std::int64_t local_id = 0;
  std::string label, cell_type, model, params, material, printer, batch, notes;
  std::optional<std::string> design;
  std::string created_at;  // ISO 8601 UTC
  std::int64_t revision = 0;
};

struct PullOutcome {
  std::int64_t inserted = 0;  // copied in for the first time
  std::int64_t updated = 0;   // copies brought up to their origin's edit
  // Conflicts found by this pull and not recorded before: [{"label", "specimen", "specimen_bench" ('' for
  // this bench's own), "specimen_global_id", "other_bench", "other_local_id", "other_global_id",
  // "message"}]; each is also an event of kind `lab_conflict` (run 0).
  nlohmann::json conflicts = nlohmann::json::array();
  // Conflicts that this pull found gone (the other specimen came in): [{"label", "other_bench",
  // "other_local_id", "other_global_id", "message"}]; each an event of kind `lab_conflict_cleared`.
  nlohmann::json cleared = nlohmann::json::array();
};

// Writes `rows` (other benches' specimens) into the bench database. `bench_id` is this bench's [bench] id
// and `own_lab_ids` the lab-wide ids of this bench's own specimens by label (for the messages; a label
// missing from it has not been pushed yet).
PullOutcome applyLabSpecimens(sqlite3* db, const std::vector<LabSpecimen>& rows, const std::string& bench_id,
                              const std::map<std::string, std::int64_t>& own_lab_ids);

// The lab_conflicts rows whose other specimen may come in now or has a new state: every recorded
// conflict, by the other's lab-wide id.
std::vector<std::int64_t> recordedConflicts(sqlite3* db);

}  // namespace metabench::daemon::lab
