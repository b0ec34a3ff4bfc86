// The bench service: owns storage, the bench and the run queue; every API request lands here.
//
// Threads: all public methods are thread-safe (HTTP worker threads call them). Runs execute one at a time
// on the service's worker thread. Errors: ApiError carries an HTTP status and a short code.
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "analysis/recording/recording_csv.h"
#include "daemon/bench.h"
#include "daemon/dataset_import.h"
#include "daemon/executor.h"
#include "daemon/lab/replicator.h"
#include "daemon/methods/method.h"
#include "daemon/record_bus.h"
#include "daemon/request_body.h"
#include "daemon/run_state.h"
#include "daemon/specimen_import.h"
#include "daemon/storage.h"

namespace metabench::daemon {

// Storage as a record subscriber: samples go to the writer queue, events into the events table.
class StorageSubscriber final : public RecordSubscriber {
 public:
  explicit StorageSubscriber(Storage& storage) : storage_(storage) {}
  void onSamples(const SampleRecord* rows, std::size_t count) override {
    storage_.submitSamples(rows, count);
  }
  void onEvent(const EventRecord& event) override;
  void onTracks(const TrackRecord* rows, std::size_t count) override;
  void onCycle(const CycleRecord& cycle) override { storage_.submitCycle(cycle); }

 private:
  Storage& storage_;
};

// A recording made elsewhere, to store as an imported run (POST /runs/import, `metabench import`).
struct RecordingImport {
  std::int64_t specimen = 0;
  std::string method;
  std::string file = "recording.csv";  // names the source in messages and in the run
  std::string text;                    // the CSV text
  analysis::RecordingOptions options;  // column mapping, sample rate, force sign
};

// Shared by the service's sources.
std::string nowIso();  // UTC, ISO 8601 with milliseconds
void insertResults(sqlite3* db, std::int64_t run_id, const std::vector<ResultRow>& rows);
// Inserts checked specimens in the caller's transaction, ids consecutive from max(id) + 1, an empty label
// becoming S-NNNN. `where(line)` names a row in messages. Throws ApiError 409 for a label in use. Returns
// [{"id", "label"}, ...].
nlohmann::json insertSpecimens(sqlite3* db, const std::vector<SpecimenFields>& rows,
                               const std::function<std::string(int)>& where);
// The parameters of a run request, those given as words converted by the method, checked against the
// method's parameters: ApiError 422 bad-parameter names one it does not have or one out of its range.
sim::ParamValues checkRunParams(const Method& method, const RunRequest& request);
// ApiError 422 when `method_name` does not test the specimen's cell type (CellType::methods()).
void checkMethodApplies(const std::string& method_name, const SpecimenInfo& specimen);
// The samples of a recording as a run's: contact at the first sample reaching 2 % of the peak force
// (compression measured from the sample before it), push to the deepest point, return after it.
RunSamples recordingSamples(const analysis::Recording& recording);

struct CalibrationRun;  // daemon/calibration_kinds.h

class Service {
 public:
  Service(std::unique_ptr<Bench> bench, const std::string& db_path, StorageOptions storage_options = {});
  // With storage opened (and locked) before the bench's devices were opened.
  Service(std::unique_ptr<Bench> bench, std::unique_ptr<Storage> storage);
  ~Service();

  nlohmann::json status();
  nlohmann::json devices();
  nlohmann::json methodsInfo() const;

  nlohmann::json addSpecimen(const nlohmann::json& body);
  // Stores checked specimens in one transaction: all or none (ApiError 409 names the rows whose label is in
  // use). `where(line)` names a row in messages. Returns {"imported", "first_id", "last_id", "specimens"}.
  nlohmann::json importSpecimens(std::vector<SpecimenFields> rows, std::function<std::string(int)> where);
  // Pages in id order; `count("specimens")` / `count("runs")` give the totals.
  nlohmann::json listSpecimens(int limit, std::int64_t offset = 0);
  std::int64_t count(const char* table);
  nlohmann::json getSpecimen(std::int64_t id);

  // Validates and queues a run: {"method": "spring", "specimen": N, "params": {"key": number, ...}}.
  // Refusals (bad parameters, limits beyond the bench, dry run) throw ApiError 422 and store nothing.
  nlohmann::json submitRun(const nlohmann::json& body);
  nlohmann::json getRun(std::int64_t id);
  // Newest first.
  nlohmann::json listRuns(int limit, std::int64_t offset = 0);
  nlohmann::json abortRun(std::int64_t id);
  // Continues an interrupted run of a resumable method (durability): planned and checked again, then queued;
  // it re-approaches, re-tares and goes on at the cycle after its last completed one. ApiError 409
  // (not-resumable, estop, not-ready) when it cannot, and 422 certificate when the gauge's certificate no
  // longer allows it and neither the run nor `override_cert` gives a reason to go on without one.
  nlohmann::json resumeRun(std::int64_t id, const std::string& override_cert = "");
  // A run's tracked markers: {"run", "columns": [frame, t_s, marker_id, vertex, x_mm, y_mm, source], "rows"}
  // (source measured, and sim_truth for the true centres on the simulated bench), and the same as CSV.
  nlohmann::json runTracks(std::int64_t id);
  std::string runTracksCsv(std::int64_t id);
  // Parses, analyses and stores a recording as a completed run with source `imported`, in one transaction:
  // ApiError 404 (no specimen), 422 (unknown method, a method that does not apply or cannot analyse
  // recordings, a bad file: the message names the line and column). Returns the run.
  nlohmann::json importRecording(const RecordingImport& request);
  // Stores a checked dataset (daemon/dataset_import.h) as a completed run with source `imported` and no
  // samples, its measured results beside the nominal prediction, in one transaction: the specimen
  // `specimen_id` (> 0; ApiError 422 unless it is the dataset's), else the one labelled as the dataset's
  // (ApiError 409 unless it is the same), else the dataset's specimen registered now. Returns the run, with
  // "specimen_registered".
  nlohmann::json importDataset(const Dataset& dataset, std::int64_t specimen_id = 0);
  // Per-cycle summaries with cycle > after, in order: {"run", "columns", "rows"}.
  nlohmann::json runCycles(std::int64_t id, std::int64_t after, int limit);
  // Samples from storage: [[seq, t_s, position_mm, force_n, deflection_mm, phase], ...] with seq > after.
  nlohmann::json runSamples(std::int64_t id, std::int64_t after, int limit);
  std::string runSamplesCsv(std::int64_t id);
  nlohmann::json live(std::int64_t id, std::int64_t after, int wait_ms);
  // Data for a report picture: {"kind": spring | fold | durability | motion, "run", "specimen", ...}, the
  // measured and the stored predicted curves, for a motion run the tracked paths in the prediction's frame
  // (README "GET /runs/{id}/report-data").
  nlohmann::json reportData(std::int64_t id);

  // Calibrations (daemon/calibration.cpp, README "Calibration"). calibrate: {"model", "runs": [ids],
  // "params": [names], "scope": {"material", "printer", "batch"}, "validate_runs": [ids], "kfold": K, "note",
  // "activate": true}: fits the model's calibration parameters to the stored runs and stores the calibration
  // (active unless asked otherwise, superseding the active one of its scope). ApiError 422 for runs of
  // another type, model or method, a scope that matches none of them, parameters the model does not have, or
  // no usable run left; runs that did not complete are excluded with a note.
  nlohmann::json calibrate(const nlohmann::json& body);
  nlohmann::json listCalibrations();
  nlohmann::json getCalibration(std::int64_t id);
  // state: "active" (and its scope's other active one inactive) or "retired" (never applied again).
  nlohmann::json setCalibrationState(std::int64_t id, const std::string& state);
  // {"runs": [ids], "calibration": id | "none"}: the predicted results of stored runs under that calibration,
  // stored in `repredictions` beside the runs' own; measurements untouched. Returns them per run.
  nlohmann::json repredict(const nlohmann::json& body);
  // What `metabench report --calibration ID` draws (daemon/calibration_report.cpp): {"kind": spring | fold
  // | frame, "calibration" (as getCalibration), "runs": [per run: "run", "specimen", "role" (fitted or
  // validation), the measurement and the predictions before (the nominal model) and after (this
  // calibration)], "runs_total"}. ApiError 404 for an unknown calibration, 422 (bad-input) for one without
  // runs or of a kind that has no picture.
  nlohmann::json calibrationReportData(std::int64_t id);
  // `metabench calibrate-frame`: {"params": {frame method parameters}, "stiffness_n_per_mm"?, "note"?}.
  // Checks the body (ApiError 400, 422 bad-parameter for a parameter the frame method does not have or out
  // of its range) before anything is stored or moves, registers the rigid stop (specimen `load-frame-stop`,
  // a rigid_stop) if there is none and queues the `frame` method's run on it through the usual queue and
  // supervisor (ApiError as for submitRun). Returns at once, as frameCalibration(run). When the run has
  // completed, the worker fits the load frame's compliance and stores it as the active frame calibration
  // (which every run submitted after that uses) before it starts the next queued run.
  nlohmann::json calibrateFrame(const nlohmann::json& body);
  // A frame calibration by its run's id: {"run" (the run), "state": queued | running | fitting | completed
  // | failed, "calibration" (when completed, else null), "error" (when failed: why, else null), "location"
  // (its path below the API)}. ApiError 404 for a run no frame calibration of this daemon's lifetime made.
  nlohmann::json frameCalibration(std::int64_t run_id);

  // Lab replication (README "Many benches"): the replicator's status ({"configured": false} without [lab]),
  // and a push now that waits up to timeout_s for the lab database to hold everything.
  nlohmann::json labStatus();
  nlohmann::json labPush(double timeout_s);
  // The lab database's lists (daemon/lab/lab_share.h), through a short-lived connection made with this
  // bench's [lab] settings and connect timeout, on the caller's thread. ApiError 409 "no-lab" without [lab],
  // 503 "lab-unavailable" when the server cannot be reached or its lab schema is not this metabench's.
  nlohmann::json labSpecimens();
  nlohmann::json labCalibrations();
  // `calibration activate|retire ID --lab`: the lab-wide state ("active", "retired") of calibration `id` (a
  // copy pulled from the lab: of the calibration it copies). Pushes first, so that the lab database holds
  // the calibration, and pulls after, so that this bench applies the change at once. ApiError 404 for an
  // unknown id, 409 without [lab] or when the lab database does not hold it yet, 422 for a load-frame
  // calibration (it belongs to its bench), 503 as above. Nothing changes locally on an error.
  nlohmann::json setLabCalibrationState(std::int64_t id, const std::string& state);
  // `metabench lab fetch` (daemon/lab_service.cpp): copies other benches' completed runs with their samples
  // from the lab database into this bench's as runs with source 'lab' and their origin (bench, run id,
  // lab-wide id), on this bench's copy of their specimen (pulled first if it is not here yet), one local
  // transaction per run; never pushed back. Body: exactly one of {"runs": [lab-wide ids]}, {"specimen":
  // LABEL}, {"batch": B}. A run fetched before is not copied again (listed under "already"). Every run is
  // checked before any is copied: ApiError 400 for a bad body, 404 for an unknown lab-wide id, 422 for a run
  // that cannot be fetched (this bench's own, not completed, imported, the load frame's, or its samples
  // not in the lab database), 409 without [lab] or when its specimen is not here, 503 when the lab server
  // cannot be read. Returns {"fetched": [{"global_id", "bench", "local_id", "run", "specimen", "samples"}],
  // "already": [...]}. On the caller's thread over a short-lived connection with [lab]'s timeouts.
  nlohmann::json labFetch(const nlohmann::json& body);
  // The lab's benches and what each runs (daemon/lab/lab_view.h), read over a connection of its own within
  // about 3 s; {"configured": false} without [lab]. Called on a request thread; never throws.
  nlohmann::json labBenches();
  // `specimen edit ID`: {"notes", "batch", "material", "printer"} (strings; at least one) onto a specimen
  // registered on this bench; the change is replicated and every other bench's copy follows at its next
  // pull. Geometry, type and model stay what runs were planned and predicted with. ApiError 400 (unknown
  // key, not a string, nothing to change), 404, 409 "not-owner" for a specimen pulled from another bench
  // (edit it there). Returns the specimen (daemon/specimen_edit.cpp).
  nlohmann::json editSpecimen(std::int64_t id, const nlohmann::json& body);
  // `specimen relabel ID LABEL`: a new label for a specimen registered on this bench, the way out of a
  // label conflict. Refused (409 "label-in-use") when a specimen here has the label or, with [lab], when
  // any bench's specimen in the lab database has it (503 when the lab database cannot be read); 409
  // "not-owner" for a pulled specimen; 422 for a bad label. Pushes (and so pulls) at once with [lab].
  // Returns the specimen, with "pushed" (daemon/lab_service.cpp).
  nlohmann::json relabelSpecimen(std::int64_t id, const std::string& label);
  // `lab conflicts`: {"configured", "conflicts": [this bench's records: {"label", "specimen",
  // "specimen_bench", "other_bench", "other_local_id", "other_global_id", "detected_at"}], "lab":
  // {"reachable", "labels": [{"label", "benches", "local_ids", "global_ids"}], "error"}} (the lab view
  // lab_conflicts, read within about 3 s; never throws for an unreachable lab).
  nlohmann::json labConflicts();
  // Instrument certificates (daemon/certificates.h, README "Instrument certificates"). add: the body of
  // parseCertificateBody, stored under the serial number of the named device (ApiError 422 bad-input when the
  // device is unknown or has no serial, 409 when that certificate of that serial is stored already).
  nlohmann::json addCertificate(const nlohmann::json& body);
  nlohmann::json listCertificates();
  // The rule for a run with force limit `max_force_n` on the bench's gauge: ApiError 422 (code certificate)
  // when it is refused and `override_reason` is empty. Returns {"certificates": [...], "refusal",
  // "warnings"}.
  nlohmann::json checkCertificates(double max_force_n, const std::string& override_reason);
  // The reason stored with run `id` for running without a valid certificate, "" when it had one.
  std::string storedCertOverride(std::int64_t id);

  nlohmann::json estop(const std::string& reason);
  nlohmann::json resetEstop();

  // Supervised recovery motion, allowed between runs (409 while a run holds the bench). Each goes through
  // the safety supervisor and blocks until the stage is at rest.
  // jog: {"distance_mm": signed, "speed_mm_s": optional, at most [safety] jog_speed_mm_s}. While the gauge
  // reads a loaded specimen (|force| above jog_force_n, or overload) only moves that unload it are allowed,
  // and the force may not rise; otherwise a jog towards the specimen stops at jog_force_n.
  nlohmann::json jog(const nlohmann::json& body);
  // retract: {"distance_mm": default 5, "speed_mm_s": optional}: a jog away from the specimen (the direction
  // that unloads it; towards the lower travel end when unloaded), clipped to the travel.
  nlohmann::json retract(const nlohmann::json& body);
  // home: seeks the stage's reference; refused while the specimen is loaded.
  nlohmann::json home();

  // Blocks until the run reaches a final state or the timeout passes; returns the run record.
  nlohmann::json waitRun(std::int64_t id, double timeout_s);
  Bench& bench() { return *bench_; }
  Storage& storage() { return *storage_; }

 private:
  struct Job {
    std::int64_t run_id = 0;
    const Method* method = nullptr;
    SpecimenInfo specimen;
    Prepared prepared;
    std::optional<ResumePoint> resume;  // a resumed run: where it continues
    nlohmann::json observer_state;      // and what its observer had seen
  };
  // Where a resumable run continues, from what storage holds.
  struct StoredProgress {
    ResumePoint point;
    nlohmann::json observer_state;
    std::int32_t last_cycle = -1;
    double downtime_s = 0;
  };
  // A frame calibration waiting for its run (calibrateFrame), by run id under mutex_.
  struct FrameCalibration {
    std::optional<std::string> note;  // the one given; none: one naming the run
    bool done = false;                // the worker has fitted it, or found that it cannot be
    std::int64_t calibration_id = 0;  // once fitted
    std::string error;                // why it was not
  };
  SpecimenInfo loadSpecimen(std::int64_t id);
  // The id of the specimen with this label; ApiError 404 when there is none, 409 "ambiguous-label" naming
  // both benches and ids when another bench registered the label too (lab_conflicts).
  std::int64_t specimenByLabel(const std::string& label);
  // A stored run as a calibration reads it (daemon/calibration_kinds.h), its specimen without calibration,
  // and its state; ApiError 422 for an unknown run.
  CalibrationRun storedCalibrationRun(std::int64_t id, std::string& state);
  // Sets the specimen's calibration: `pinned` (> 0) if given, none if `nominal`, else the active calibration
  // of its most specific matching scope (batch, then printer and material, then material, then any).
  // ApiError 422 for a pinned calibration of another model or a retired one, 404 for an unknown one.
  void applyCalibration(SpecimenInfo& specimen, std::int64_t pinned, bool nominal);
  // The active frame calibration (a rigid_stop calibration) onto the bench; none: the config's compliance.
  void loadFrameCalibration();
  // A stored run planned again against this bench from its frozen parameters (throws MethodError).
  Job planStoredRun(std::int64_t id);
  StoredProgress storedProgress(std::int64_t id);
  // Queues an interrupted run again (the resume edge), marking the samples of its unfinished cycle.
  void queueResume(Job job, const StoredProgress& progress, const std::string& why);
  // A user's write: fails fast (ApiError 503) while storage is faulted instead of waiting for it.
  nlohmann::json request(std::function<nlohmann::json(sqlite3*)> work);
  // submitRun without its answer: the run's id. With `frame`, that frame calibration of the run is
  // registered (frame_calibrations_) as the run is queued.
  std::int64_t queueRun(const nlohmann::json& body, const FrameCalibration* frame);
  // On the worker, after run `run_id` ended: the frame calibration waiting for it, if any, is fitted and
  // stored (or why it cannot be is kept). Never throws.
  void finishFrameCalibration(std::int64_t run_id);
  void workerLoop();
  void monitorLoop();
  // At start: runs the database still holds as queued are planned again and queued in their order.
  void requeueStoredRuns();
  void execute(Job& job);
  // A fresh reading under the device lock (held by the caller); throws ApiError 503 when a device fails.
  LiveReading readNow();
  nlohmann::json runMaintenance(const Plan& plan, const std::string& what);
  // The device lock for a recovery move: 409 while a run holds the bench (or, if asked, the e-stop is
  // latched).
  std::unique_lock<std::mutex> claimBench(bool require_estop_clear);
  // Why a run may not start now (empty when it may): e-stop latched, a device faulted, a loaded specimen
  // (|force| near max_force_n; 0 skips that check).
  std::string notReadyReason(double max_force_n, bool check_devices);
  void transition(std::int64_t run_id, RunEvent event, const std::string& error = "",
                  const std::string& stop_reason = "");
  nlohmann::json runRecord(std::int64_t id);
  // reportData of a motion run (run_motion_report.cpp).
  nlohmann::json motionReportData(const nlohmann::json& run, const nlohmann::json& specimen);

  std::unique_ptr<Bench> bench_;
  std::unique_ptr<Storage> storage_;
  RecordBus bus_;
  LiveBuffer live_;
  StorageSubscriber storage_subscriber_;
  Executor executor_;

  std::mutex mutex_;
  std::condition_variable queue_changed_;
  std::condition_variable run_finished_;
  std::deque<Job> queue_;
  std::int64_t active_run_ = 0;
  // Why the active run ended, while its end waits for storage to record it (empty otherwise).
  std::string active_run_error_;
  std::atomic<bool> abort_active_{false};
  std::atomic<bool> abort_motion_{false};
  bool stopping_ = false;
  // Held by whoever drives the devices: the worker during a run, a recovery move, or the idle monitor for
  // one reading.
  std::mutex device_mutex_;
  std::mutex monitor_mutex_;
  std::map<std::string, std::string> monitor_errors_;  // by role, under monitor_mutex_
  std::atomic<bool> stop_monitor_{false};
  std::thread worker_;
  std::atomic<bool> worker_exited_{false};
  std::thread monitor_;
  std::unique_ptr<lab::Replicator> replicator_;                  // with [lab] only
  std::map<std::int64_t, FrameCalibration> frame_calibrations_;  // by run id, under mutex_
};

}  // namespace metabench::daemon
