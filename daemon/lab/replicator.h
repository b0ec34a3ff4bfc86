// The replicator: pushes this bench's rows to the lab's PostgreSQL database and pulls what other benches
// share (specimens, lab-wide calibrations) into the bench database (README "Many benches").
//
// It runs on its own thread and reads the bench database through its own read-only SQLite connection, so
// that sampling, safety and local storage never wait on the network: when the lab server is slow or gone
// the bench goes on and the replicator catches up later. Memory is bounded by the batch sizes.
//
// Exactly once: the bench's change log (lab_changes, schema.sql.h) is pushed in order, each batch as
// upserts keyed by (bench, local id) in one PostgreSQL transaction that also moves this bench's cursor in
// `replication_cursors`; raw samples (samples = "all") are bulk-loaded with COPY in a transaction that
// moves the run's cursor in `sample_cursors`. A lost connection, a server restart or a bench crash rolls a
// batch back whole, and the next push starts after the last cursor the lab database holds.
//
// Pulling: after each push the thread copies other benches' new and edited specimens (lab revision above the
// cursor in meta 'lab_pull_specimen_revision', moved in the same local transaction) and the lab-wide
// calibration states into the bench database through the writer, as requests. A label the bench has under
// another specimen is not pulled but recorded in lab_conflicts, as an event and in the log with both benches
// and ids; each pass looks again at the recorded conflicts and pulls the other specimen once the label is
// free here.
//
// Threads: the public methods are thread-safe. Errors: nothing throws out of the thread; failures go to
// status() ("last_error") and the log, and the push is retried with a growing pause (at most 5 s).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "config/bench_config.h"

struct sqlite3;

namespace metabench::daemon {
class Storage;
}

namespace metabench::daemon::lab {

class PgConnection;
struct LabSpecimen;

struct ReplicatorOptions {
  config::LabConfig lab;
  std::string bench_id;               // [bench] id
  std::string bench_name;             // [bench] name
  std::size_t batch_changes = 500;    // change-log rows per transaction
  std::size_t batch_samples = 50000;  // samples per COPY
};

class Replicator {
 public:
  // Turns the bench database's change log on (backfilling every existing row the first time) and starts
  // the thread. Throws StorageError when the log cannot be turned on (storage faulted).
  Replicator(ReplicatorOptions options, Storage& storage);
  ~Replicator();  // stops the thread; whatever is unpushed stays in the bench database for next time
  Replicator(const Replicator&) = delete;
  Replicator& operator=(const Replicator&) = delete;

  // {"configured": true, "bench", "url", "connected", "server_version", "lab_schema_version", "samples",
  //  "last_error", "last_error_at", "last_push_at", "pushed": {table: rows}, "pulled": {"specimens",
  //  "specimen_updates", "calibrations"}, "conflicts": [{"label", "specimen", "other_bench",
  //  "other_local_id", "other_global_id", "detected_at"}], "lag": {"rows", "seconds", "tables": {table:
  //  {"rows", "seconds"}}, "samples": {"rows", "seconds"}}}. The figures of the last pass.
  nlohmann::json status() const;
  // Pushes now instead of at the next interval, and waits until a pass finds nothing left to push (true)
  // or `timeout_s` passes (false).
  bool pushNow(double timeout_s);

  // Turns the change log off (the daemon runs without [lab]) and empties it.
  static void disableChangeLog(Storage& storage);

 private:
  void loop();
  void connect();
  // One batch of the change log; returns the rows pushed.
  std::size_t pushChanges();
  std::size_t pushSamples();
  // Specimens registered or edited on other benches (or lab-wide) since the last pull (lab revision above
  // the cursor), copied in with their origin or onto their copy; a label this bench has under another
  // specimen is recorded in lab_conflicts instead. Returns the lab rows looked at.
  std::size_t pullSpecimens();
  // The other specimens of the recorded conflicts, applied again: a conflict whose label is free here now
  // is cleared and its specimen pulled.
  void recheckConflicts();
  // Writes lab rows through the writer (lab/specimen_pull.h) and, when `cursor` > 0, moves the pull cursor
  // to it in the same transaction.
  void applySpecimens(const std::vector<LabSpecimen>& rows, std::int64_t cursor);
  // The lab-wide state of every calibration that has one, onto the local copies (made when missing).
  std::size_t pullCalibrations();
  void measureLag();
  void pruneLog();

  ReplicatorOptions options_;
  Storage& storage_;
  std::string instance_;                                 // the bench database's own id (meta lab_instance)
  sqlite3* local_ = nullptr;                             // replicator thread only
  std::unique_ptr<PgConnection> pg_;                     // replicator thread only
  std::int64_t cursor_ = 0;                              // last change id the lab database holds
  std::int64_t pruned_ = 0;                              // change ids up to this are deleted locally
  std::int64_t pulled_revision_ = 0;                     // lab specimen revisions up to this are pulled
  std::map<std::int64_t, std::int64_t> sample_cursors_;  // run -> last seq in the lab database
  std::set<std::int64_t> samples_done_;                  // runs that ended and whose samples are all pushed

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable passed_;
  bool stopping_ = false;
  bool push_requested_ = false;
  std::uint64_t passes_ = 0;      // completed passes
  bool last_pass_clean_ = false;  // the last pass pushed everything there was
  nlohmann::json status_;
  std::thread thread_;
};

}  // namespace metabench::daemon::lab
