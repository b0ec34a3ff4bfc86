// The bench service: specimens, runs, the queue and the worker that executes runs.
#include "daemon/service.h"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <optional>
#include <sstream>
#include <thread>

#include <spdlog/spdlog.h>

#include "daemon/lab/lab_view.h"
#include "daemon/methods/spring_method.h"
#include "daemon/specimen_import.h"
#include "sim/spring/spring_model.h"

namespace metabench::daemon {

std::string nowIso() {
  auto now = std::chrono::system_clock::now();
  auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  std::time_t t = std::chrono::system_clock::to_time_t(now);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  char out[40];
  std::snprintf(out, sizeof out, "%s.%03dZ", buf, static_cast<int>(ms));
  return out;
}

namespace {

// How long a stopping daemon waits for a failing disk to work again before it stops without writing the rest
// (systemd's stop timeout is 90 s).
constexpr std::chrono::duration<double> kShutdownGrace{10.0};

const char* kSpecimenColumns =
    "id, label, cell_type, model, params, material, printer, batch, notes, created_at, design, origin_bench, "
    "origin_local_id, global_id";

nlohmann::json specimenRow(Statement& q) {
  return {{"id", q.integer(0)},
          {"label", q.text(1)},
          {"type", q.text(2)},
          {"model", q.text(3)},
          {"params", nlohmann::json::parse(q.text(4))},
          {"material", q.text(5)},
          {"printer", q.text(6)},
          {"batch", q.text(7)},
          {"notes", q.text(8)},
          {"created_at", q.text(9)},
          {"design", q.isNull(10) ? nlohmann::json() : nlohmann::json::parse(q.text(10), nullptr, false)},
          // Pulled from the lab database (README "Many benches"): where it was registered; null: here.
          {"origin", q.isNull(11) ? nlohmann::json()
                                  : nlohmann::json{{"bench", q.text(11)},
                                                   {"local_id", q.integer(12)},
                                                   {"global_id", q.integer(13)}}}};
}

// The columns of a cycles page and of the report data, in this order (new columns go at the end).
constexpr const char* kCycleColumns =
    "cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, energy_in_mj, energy_out_mj, hysteresis_mj, "
    "snapped, path_rms_mm, path_max_mm, handle_force_max_n, markers_tracked";

nlohmann::json cycleColumnNames() {
  return {"cycle",          "t_s",          "charge_force_n", "trigger_force_n",
          "stroke_mm",      "energy_in_mj", "energy_out_mj",  "hysteresis_mj",
          "snapped",        "path_rms_mm",  "path_max_mm",    "handle_force_max_n",
          "markers_tracked"};
}

// A row of a statement selecting kCycleColumns; NULL stays null.
nlohmann::json cycleRow(Statement& q) {
  auto real = [&](int col) { return q.isNull(col) ? nlohmann::json() : nlohmann::json(q.real(col)); };
  auto integer = [&](int col) { return q.isNull(col) ? nlohmann::json() : nlohmann::json(q.integer(col)); };
  return {q.integer(0), q.real(1),  real(2), real(3),  real(4),  real(5),    real(6),
          real(7),      integer(8), real(9), real(10), real(11), integer(12)};
}

}  // namespace

void insertResults(sqlite3* db, std::int64_t run_id, const std::vector<ResultRow>& rows) {
  Statement ins(db, "INSERT OR REPLACE INTO results(run_id, name, source, value, unit) VALUES(?,?,?,?,?)");
  for (const auto& r : rows) {
    ins.bind(1, run_id).bind(2, r.name).bind(3, r.source).bind(5, r.unit);
    if (r.value && std::isfinite(*r.value)) {
      ins.bind(4, *r.value);
    } else {
      ins.bindNull(4);
    }
    ins.step();
    ins.reset();
  }
}

namespace {}  // namespace

nlohmann::json Service::request(std::function<nlohmann::json(sqlite3*)> work) {
  try {
    return storage_->execute(std::move(work), JobKind::kRequest).get();
  } catch (const StorageError& e) {
    if (!e.environmental()) throw;
    throw ApiError(503, "storage", std::string("storage is failing, nothing was written: ") + e.what());
  }
}

void StorageSubscriber::onEvent(const EventRecord& event) {
  EventRecord e = event;
  storage_.execute([e](sqlite3* db) {
    Statement ins(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?,?,?,?)");
    ins.bind(1, e.run_id).bind(2, e.t_s).bind(3, e.kind).bind(4, e.detail);
    ins.step();
    return nlohmann::json();
  });
}

void StorageSubscriber::onTracks(const TrackRecord* rows, std::size_t count) {
  std::vector<TrackRecord> copy(rows, rows + count);
  storage_.execute([copy = std::move(copy)](sqlite3* db) {
    Statement ins(db,
                  "INSERT OR REPLACE INTO tracks(run_id, frame, t_s, marker_id, x_px, y_px, x_mm, y_mm) "
                  "VALUES(?,?,?,?,?,?,?,?)");
    Statement truth(
        db,
        "INSERT OR REPLACE INTO tracks_truth(run_id, frame, t_s, marker_id, x_px, y_px, x_mm, y_mm, "
        "visible) VALUES(?,?,?,?,?,?,?,?,?)");
    for (const auto& t : copy) {
      if (t.truth) {
        truth.bind(1, t.run_id)
            .bind(2, t.frame)
            .bind(3, t.t_s)
            .bind(4, static_cast<std::int64_t>(t.marker_id));
        truth.bind(5, t.x_px).bind(6, t.y_px).bind(7, t.x_mm).bind(8, t.y_mm).bind(9, t.visible);
        truth.step();
        truth.reset();
        continue;
      }
      ins.bind(1, t.run_id).bind(2, t.frame).bind(3, t.t_s).bind(4, static_cast<std::int64_t>(t.marker_id));
      ins.bind(5, t.x_px).bind(6, t.y_px);
      if (t.has_mm) {
        ins.bind(7, t.x_mm).bind(8, t.y_mm);
      } else {
        ins.bindNull(7).bindNull(8);
      }
      ins.step();
      ins.reset();
    }
    return nlohmann::json();
  });
}

Service::Service(std::unique_ptr<Bench> bench, const std::string& db_path, StorageOptions storage_options)
    : Service(std::move(bench), std::make_unique<Storage>(db_path, std::move(storage_options))) {}

Service::Service(std::unique_ptr<Bench> bench, std::unique_ptr<Storage> storage)
    : bench_(std::move(bench)),
      storage_(std::move(storage)),
      storage_subscriber_(*storage_),
      executor_(*bench_, bus_, &live_, storage_.get()) {
  bus_.subscribe(&storage_subscriber_);
  bus_.subscribe(&live_);
  for (auto id : storage_->recoveredRuns()) spdlog::warn("storage: run {} was interrupted by a restart", id);
  loadFrameCalibration();
  requeueStoredRuns();
  if (const auto& lab = bench_->config().lab) {
    replicator_ = std::make_unique<lab::Replicator>(
        lab::ReplicatorOptions{*lab, bench_->config().id, bench_->config().name}, *storage_);
  } else {
    try {
      lab::Replicator::disableChangeLog(*storage_);
    } catch (const StorageError& e) {
      spdlog::warn("lab: the change log stays as it is for now: {}", e.what());
    }
  }
  worker_ = std::thread([this] {
    workerLoop();
    worker_exited_ = true;
  });
  monitor_ = std::thread([this] { monitorLoop(); });
}

Service::~Service() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    abort_active_ = true;
  }
  queue_changed_.notify_all();
  abort_motion_ = true;
  stop_monitor_ = true;
  // The worker may be waiting for its run's end to be stored, which waits while storage is faulted: for
  // ever if the disk stays broken. It gets kShutdownGrace for the disk to come back, then storage gives up.
  bool abandoned = false;
  const auto since = std::chrono::steady_clock::now();
  while (worker_.joinable() && !worker_exited_ && !abandoned) {
    if (storage_->faulted() && std::chrono::steady_clock::now() - since > kShutdownGrace) {
      spdlog::error("storage: still failing after {} s of shutdown ({}); stopping without writing the rest",
                    std::chrono::duration_cast<std::chrono::seconds>(kShutdownGrace).count(),
                    storage_->fault());
      abandoned = storage_->abandonIfFaulted();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (worker_.joinable()) worker_.join();
  if (monitor_.joinable()) monitor_.join();
  replicator_.reset();
  if (abandoned) return;
  if (!storage_->flush(kShutdownGrace.count())) {
    spdlog::error("storage: stopping with unwritten data: {}", storage_->fault());
    storage_->abandonIfFaulted();
  }
}

nlohmann::json Service::labStatus() {
  if (!replicator_) return {{"configured", false}};
  return replicator_->status();
}

nlohmann::json Service::labBenches() {
  const auto& lab = bench_->config().lab;
  if (!lab) return {{"configured", false}};
  return lab::labBenches(*lab, 3.0);
}

nlohmann::json Service::labPush(double timeout_s) {
  if (!replicator_) throw ApiError(409, "no-lab", "this bench has no [lab] in its config: nothing to push");
  if (!(timeout_s > 0 && timeout_s <= 3600))
    throw ApiError(422, "bad-timeout", "timeout_s must be in (0, 3600]");
  const bool caught_up = replicator_->pushNow(timeout_s);
  auto s = replicator_->status();
  s["caught_up"] = caught_up;
  return s;
}

Service::Job Service::planStoredRun(std::int64_t id) {
  struct Stored {
    std::int64_t specimen = 0;
    std::string method;
    nlohmann::json params;
    std::int64_t calibration_id;
  };
  auto r = storage_->read([id](sqlite3* db) {
    Statement q(db, "SELECT specimen_id, method, method_params, calibration_id FROM runs WHERE id=?");
    q.bind(1, id);
    if (!q.step()) throw MethodError("no run " + std::to_string(id));
    return Stored{q.integer(0), q.text(1), nlohmann::json::parse(q.text(2), nullptr, false),
                  q.isNull(3) ? 0 : q.integer(3)};
  });
  const Method* method = findMethod(r.method);
  if (!method) throw MethodError("method '" + r.method + "' is not known to this metabench");
  if (!r.params.is_object()) throw MethodError("its stored parameters cannot be read");
  sim::ParamValues given;
  for (const auto& [k, v] : r.params.items())
    if (v.is_number()) given[k] = v.get<double>();
  SpecimenInfo specimen = loadSpecimen(r.specimen);
  // With the calibration it was submitted with, whatever is active now.
  applyCalibration(specimen, r.calibration_id, r.calibration_id == 0);
  // Planned again against this bench: its config may have changed while the daemon was down.
  Prepared prepared = method->prepare(specimen, given, *bench_);
  return Job{id, method, std::move(specimen), std::move(prepared), std::nullopt, nlohmann::json()};
}

Service::StoredProgress Service::storedProgress(std::int64_t id) {
  return storage_->read([id](sqlite3* db) {
    StoredProgress out;
    double t_s = 0;
    Statement c(db, "SELECT max(cycle), max(t_s) FROM cycles WHERE run_id=?");
    c.bind(1, id);
    if (c.step() && !c.isNull(0)) {
      out.last_cycle = static_cast<std::int32_t>(c.integer(0));
      t_s = c.real(1);
    }
    Statement m(db, "SELECT max(seq), max(t_s) FROM samples WHERE run_id=?");
    m.bind(1, id);
    if (m.step() && !m.isNull(0)) {
      out.point.next_seq = m.integer(0) + 1;
      t_s = std::max(t_s, m.real(1));
    }
    Statement k(db, "SELECT checkpoint FROM runs WHERE id=?");
    k.bind(1, id);
    nlohmann::json checkpoint;
    if (k.step() && !k.isNull(0)) checkpoint = nlohmann::json::parse(k.text(0), nullptr, false);
    if (out.last_cycle >= 0) {
      // The checkpoint is committed with its cycle's row: they agree unless the database was edited.
      if (!checkpoint.is_object() || checkpoint.value("cycle", -2) != out.last_cycle)
        throw MethodError("its checkpoint does not match its last stored cycle " +
                          std::to_string(out.last_cycle));
      if (checkpoint.contains("turn_mm") && checkpoint["turn_mm"].is_number())
        out.point.turn_mm = checkpoint["turn_mm"].get<double>();
      out.observer_state = checkpoint.value("observer", nlohmann::json());
      double wall = checkpoint.value("wall_s", 0.0);
      double now = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
      if (wall > 0 && now > wall) out.downtime_s = now - wall;
    }
    // Tracks frames go on numbering after every stored one (the unfinished cycle's included).
    Statement f(db,
                "SELECT max(m) FROM (SELECT max(frame) AS m FROM tracks WHERE run_id=?1 UNION ALL "
                "SELECT max(frame) FROM tracks_truth WHERE run_id=?1)");
    f.bind(1, id);
    if (f.step() && !f.isNull(0)) out.point.next_frame = f.integer(0) + 1;
    out.point.next_cycle = out.last_cycle + 1;
    // The run clock goes on past everything stored, plus the time the bench stood still.
    out.point.t_offset_s = t_s + out.downtime_s;
    return out;
  });
}

void Service::queueResume(Job job, const StoredProgress& progress, const std::string& why) {
  std::int64_t id = job.run_id;
  std::int32_t next = progress.point.next_cycle;
  std::ostringstream detail;
  detail.precision(4);
  detail << why << "; continues at cycle " << next << " after " << progress.downtime_s << " s down";
  double t_s = progress.point.t_offset_s;
  request([=, text = detail.str()](sqlite3* db) {
    // The cycle that was in progress is discarded as a cycle; its raw samples stay, marked.
    Statement mark(db, "UPDATE samples SET discarded=1 WHERE run_id=? AND cycle>=?");
    mark.bind(1, id).bind(2, static_cast<std::int64_t>(next));
    mark.step();
    const int marked = sqlite3_changes(db);
    std::string full = text;
    if (marked > 0) {
      full += "; " + std::to_string(marked) + " raw samples of the unfinished cycle kept, marked discarded";
      // Samples are not in the change log (they are appended, never updated, apart from this mark): the lab
      // database learns of the mark from a row the replicator applies as the same UPDATE (README "Many
      // benches"); samples it has not pushed yet go with their mark.
      Statement log(db,
                    "INSERT INTO lab_changes(tbl, key1, key2) SELECT 'samples_discarded', ?, ? WHERE "
                    "(SELECT value FROM meta WHERE key = 'lab_replication') = 'on'");
      log.bind(1, id).bind(2, static_cast<std::int64_t>(next));
      log.step();
    }
    Statement ins(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?,?,'resume',?)");
    ins.bind(1, id).bind(2, t_s).bind(3, full);
    ins.step();
    return nlohmann::json();
  });
  transition(id, RunEvent::kResume);
  job.resume = progress.point;
  job.observer_state = progress.observer_state;
  {
    std::lock_guard lock(mutex_);
    queue_.push_back(std::move(job));
  }
  queue_changed_.notify_all();
  spdlog::info("run {} resumes at cycle {}", id, next);
}

void Service::requeueStoredRuns() {
  // Each run this restart interrupted is planned once: it reports what its observer had seen up to the last
  // stored cycle (restored from the checkpoint), as a run interrupted by a fault does, and, if the bench says
  // so, it is resumed ahead of the queued runs (it was running).
  for (auto id : storage_->recoveredRuns()) {
    try {
      Job job = planStoredRun(id);
      auto observer = job.method->observer(job.specimen, job.prepared);
      if (!observer && !job.method->resumable()) continue;
      StoredProgress progress = storedProgress(id);
      if (observer && !progress.observer_state.is_null()) {
        observer->restore(progress.observer_state);
        std::vector<ResultRow> measured = observer->results();
        storage_
            ->execute([=](sqlite3* db) {
              insertResults(db, id, measured);
              return nlohmann::json();
            })
            .get();
      }
      if (bench_->config().resume_interrupted && job.method->resumable()) {
        queueResume(std::move(job), progress, "resumed by the daemon at start ([bench] resume_interrupted)");
      }
    } catch (const std::exception& e) {
      spdlog::warn("run {} interrupted by the restart: no results from its checkpoint, not resumed: {}", id,
                   e.what());
    }
  }
  auto stored = storage_->read([](sqlite3* db) {
    std::vector<std::int64_t> out;
    Statement q(db, "SELECT id FROM runs WHERE state='queued' ORDER BY id");
    while (q.step()) out.push_back(q.integer(0));
    return out;
  });
  for (auto id : stored) {
    {
      std::lock_guard lock(mutex_);
      bool queued = false;
      for (const auto& j : queue_) queued = queued || j.run_id == id;
      if (queued) continue;
    }
    try {
      Job job = planStoredRun(id);
      if (job.method->resumable()) {
        // A resumed run that had not started again: it continues where it was.
        StoredProgress progress = storedProgress(id);
        job.resume = progress.point;
        job.observer_state = progress.observer_state;
      }
      queue_.push_back(std::move(job));
      spdlog::info("run {} is queued again after the restart", id);
    } catch (const std::exception& e) {
      spdlog::warn("run {} cannot be queued again: {}", id, e.what());
      transition(id, RunEvent::kFail, std::string("could not be planned again after a restart: ") + e.what());
    }
  }
}

void Service::monitorLoop() {
  // Between runs nobody else reads the devices: take a reading now and then so that status shows the live
  // force and position and a device that stopped answering shows it.
  while (!stop_monitor_) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    std::unique_lock dev(device_mutex_, std::try_to_lock);
    if (!dev) continue;
    auto st = bench_->stage().status();
    auto f = bench_->gauge().read();
    {
      std::lock_guard lock(monitor_mutex_);
      monitor_errors_[bench_->stage().name()] = st ? "" : st.error().describe();
      monitor_errors_[bench_->gauge().name()] = f ? "" : f.error().describe();
    }
    if (st && f) bench_->safety().observe(f.value(), st.value());
  }
}

LiveReading Service::readNow() {
  auto st = bench_->stage().status();
  if (!st) throw ApiError(503, "device", "stage '" + bench_->stage().name() + "': " + st.error().describe());
  auto f = bench_->gauge().read();
  if (!f) throw ApiError(503, "device", "gauge '" + bench_->gauge().name() + "': " + f.error().describe());
  bench_->safety().observe(f.value(), st.value());
  return bench_->safety().live();
}

std::string Service::notReadyReason(double max_force_n, bool check_devices) {
  auto& safety = bench_->safety();
  if (safety.estopped()) {
    return "the emergency stop is latched (" + safety.estopReason() +
           "); clear it with `metabench estop --reset`";
  }
  for (const auto& [role, device] : bench_->devices()) {
    if (check_devices && device->state() == drivers::DeviceState::kFaulted) {
      return "device '" + role + "' is faulted: " + device->lastError();
    }
  }
  if (max_force_n > 0) {
    LiveReading live = safety.live();
    if (live.valid && (live.overload || std::abs(live.force_n) >= 0.9 * max_force_n)) {
      std::ostringstream out;
      out.precision(4);
      out << "the gauge reads " << live.force_n << " N" << (live.overload ? " (overload)" : "")
          << ", at or near this run's force limit " << max_force_n
          << " N: the stage is pressed into the specimen; move it off with `metabench retract`";
      return out.str();
    }
  }
  return "";
}

nlohmann::json Service::devices() {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& [role, device] : bench_->devices()) {
    const char* kind = dynamic_cast<drivers::ForceGauge*>(device.get())    ? "force-gauge"
                       : dynamic_cast<drivers::LinearStage*>(device.get()) ? "linear-stage"
                                                                           : "camera";
    nlohmann::json d{{"role", role},
                     {"driver", device->driver()},
                     {"kind", kind},
                     {"state", drivers::deviceStateName(device->state())},
                     {"last_error", device->lastError()}};
    LiveReading live = bench_->safety().live();
    std::string fault;
    if (device->state() == drivers::DeviceState::kFaulted) fault = device->lastError();
    {
      std::lock_guard lock(monitor_mutex_);
      auto it = monitor_errors_.find(role);
      if (fault.empty() && it != monitor_errors_.end()) fault = it->second;
    }
    if (auto* g = dynamic_cast<drivers::ForceGauge*>(device.get())) {
      d["capacity_n"] = g->capacityN();
      if (device.get() == &bench_->gauge() && live.valid) {
        d["force_n"] = live.force_n;
        d["overload"] = live.overload;
        if (fault.empty() && live.overload) fault = "overload: reads " + std::to_string(live.force_n) + " N";
      }
    }
    if (auto* s = dynamic_cast<drivers::LinearStage*>(device.get())) {
      auto t = s->travel();
      d["travel_mm"] = {t.min_mm, t.max_mm};
      d["max_speed_mm_s"] = t.max_speed_mm_s;
      if (device.get() == &bench_->stage() && live.valid) {
        d["position_mm"] = live.position_mm;
        d["moving"] = live.moving;
      }
    }
    d["fault"] = fault;
    out.push_back(d);
  }
  return out;
}

nlohmann::json Service::status() {
  nlohmann::json out{
      {"bench", bench_->config().name},
      {"config", bench_->config().file},
      {"time", bench_->simulatedTime() ? "simulated" : "real"},
      {"simulated_bench", bench_->world() != nullptr},
      {"database", storage_->path()},
      {"schema_version", kSchemaVersion},
      {"devices", devices()},
      {"estop", {{"latched", bench_->safety().estopped()}, {"reason", bench_->safety().estopReason()}}}};
  LiveReading live = bench_->safety().live();
  if (live.valid) {
    out["live"] = {{"force_n", live.force_n},
                   {"overload", live.overload},
                   {"position_mm", live.position_mm},
                   {"moving", live.moving},
                   {"age_s", std::max(0.0, bench_->clock().now_s() - live.t_s)}};
  } else {
    out["live"] = nullptr;
  }
  StorageStats st = storage_->stats();
  out["storage"] = {{"fault", st.fault.empty() ? nlohmann::json() : nlohmann::json(st.fault)},
                    {"samples_written", st.samples_written},
                    {"pending_rows", st.pending},
                    {"failed_commits", st.failed_commits}};
  std::lock_guard lock(mutex_);
  out["active_run"] = active_run_ ? nlohmann::json(active_run_) : nlohmann::json();
  // Set when the active run has ended (a fault) and its end is not stored yet: storage is catching up.
  out["active_run_error"] = active_run_error_.empty() ? nlohmann::json() : nlohmann::json(active_run_error_);
  out["queued"] = queue_.size();
  return out;
}

nlohmann::json Service::methodsInfo() const {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& m : methods()) {
    nlohmann::json params = nlohmann::json::array();
    for (const auto& p : m->params()) {
      params.push_back(
          {{"name", p.name}, {"default", p.fallback}, {"min", p.min}, {"max", p.max}, {"help", p.help}});
    }
    // The cell types it tests (from the registry).
    nlohmann::json types = nlohmann::json::array();
    for (const sim::CellType* t : sim::cellTypes()) {
      auto applies = t->methods();
      if (std::find(applies.begin(), applies.end(), m->name()) != applies.end()) types.push_back(t->name());
    }
    out.push_back(
        {{"name", m->name()}, {"summary", m->summary()}, {"params", params}, {"cell_types", types}});
  }
  return out;
}

nlohmann::json insertSpecimens(sqlite3* db, const std::vector<SpecimenFields>& rows,
                               const std::function<std::string(int)>& where) {
  std::vector<std::string> conflicts;
  std::size_t conflict_count = 0;
  {
    Statement exists(db, "SELECT 1 FROM specimens WHERE label=?");
    for (const auto& s : rows) {
      if (s.label.empty()) continue;
      exists.bind(1, s.label);
      if (exists.step()) {
        if (++conflict_count <= kMaxImportErrors)
          conflicts.push_back(where(s.line) + ": a specimen labelled '" + s.label + "' exists already");
      }
      exists.reset();
    }
  }
  auto refuse = [&](std::vector<std::string> lines, std::size_t count) {
    std::string text = lines.size() == 1 ? lines[0] : std::to_string(count) + " labels are in use:";
    if (lines.size() > 1)
      for (const auto& l : lines) text += "\n" + l;
    if (count > lines.size()) text += "\n... and " + std::to_string(count - lines.size()) + " more";
    if (rows.size() > 1) text += (lines.size() == 1 ? "; " : "\n") + std::string("nothing was imported");
    throw ApiError(409, "conflict", text);
  };
  if (!conflicts.empty()) refuse(conflicts, conflict_count);
  Statement next(db, "SELECT coalesce(max(id), 0) + 1 FROM specimens");
  next.step();
  const std::int64_t first = next.integer(0);
  Statement ins(db,
                "INSERT INTO specimens(id, label, cell_type, model, params, material, printer, batch, notes, "
                "created_at, design) VALUES(?,?,?,?,?,?,?,?,?,?,?)");
  const std::string created = nowIso();
  nlohmann::json added = nlohmann::json::array();
  std::int64_t id = first;
  for (const auto& s : rows) {
    std::string label = s.label;
    if (label.empty()) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "S-%04lld", static_cast<long long>(id));
      label = buf;
    }
    nlohmann::json params(s.params);
    for (const auto& [key, values] : s.lists) params[key] = values;
    ins.bind(1, id).bind(2, label).bind(3, s.type).bind(4, s.model).bind(5, params.dump());
    ins.bind(6, s.material).bind(7, s.printer).bind(8, s.batch).bind(9, s.notes).bind(10, created);
    if (s.design.empty()) {
      ins.bindNull(11);
    } else {
      ins.bind(11, s.design);
    }
    try {
      ins.step();
    } catch (const StorageError&) {
      if (sqlite3_extended_errcode(db) != SQLITE_CONSTRAINT_UNIQUE) throw;
      refuse({where(s.line) + ": a specimen labelled '" + label + "' exists already"}, 1);
    }
    ins.reset();
    added.push_back({{"id", id}, {"label", std::move(label)}});
    ++id;
  }
  return added;
}

nlohmann::json Service::addSpecimen(const nlohmann::json& body) {
  std::vector<SpecimenFields> rows{checkSpecimen(body)};
  auto added = request([rows = std::move(rows)](sqlite3* db) {
    return insertSpecimens(db, rows, [](int) { return std::string("specimen"); });
  });
  return getSpecimen(added[0]["id"].get<std::int64_t>());
}

nlohmann::json Service::importSpecimens(std::vector<SpecimenFields> rows,
                                        std::function<std::string(int)> where) {
  auto added = request([rows = std::move(rows), where = std::move(where)](sqlite3* db) {
    return insertSpecimens(db, rows, where);
  });
  nlohmann::json out{{"imported", added.size()}, {"specimens", added}};
  if (!added.empty()) {
    out["first_id"] = added.front()["id"];
    out["last_id"] = added.back()["id"];
  }
  return out;
}

nlohmann::json Service::listSpecimens(int limit, std::int64_t offset) {
  return storage_->read([=](sqlite3* db) {
    Statement q(
        db,
        (std::string("SELECT ") + kSpecimenColumns + " FROM specimens ORDER BY id LIMIT ? OFFSET ?").c_str());
    q.bind(1, static_cast<std::int64_t>(limit)).bind(2, offset);
    nlohmann::json out = nlohmann::json::array();
    while (q.step()) out.push_back(specimenRow(q));
    return out;
  });
}

std::int64_t Service::count(const char* table) {
  return storage_->read([table](sqlite3* db) {
    Statement q(db, (std::string("SELECT count(*) FROM ") + table).c_str());
    q.step();
    return q.integer(0);
  });
}

nlohmann::json Service::getSpecimen(std::int64_t id) {
  auto out = storage_->read([id](sqlite3* db) {
    Statement q(db, (std::string("SELECT ") + kSpecimenColumns + " FROM specimens WHERE id=?").c_str());
    q.bind(1, id);
    if (!q.step()) return nlohmann::json();
    auto row = specimenRow(q);
    // Other benches' specimens under the same label, which were therefore not pulled.
    Statement c(db,
                "SELECT other_bench, other_local_id, other_global_id, detected_at FROM lab_conflicts WHERE "
                "specimen_id=? ORDER BY other_global_id");
    c.bind(1, id);
    row["conflicts"] = nlohmann::json::array();
    while (c.step())
      row["conflicts"].push_back({{"bench", c.text(0)},
                                  {"local_id", c.integer(1)},
                                  {"global_id", c.integer(2)},
                                  {"detected_at", c.text(3)}});
    return row;
  });
  if (out.is_null()) throw ApiError(404, "not-found", "no specimen " + std::to_string(id));
  return out;
}

std::int64_t Service::specimenByLabel(const std::string& label) {
  auto found = storage_->read([&label](sqlite3* db) {
    Statement q(db, "SELECT id, coalesce(origin_bench, ''), global_id FROM specimens WHERE label=?");
    q.bind(1, label);
    if (!q.step()) return nlohmann::json();
    nlohmann::json out{{"id", q.integer(0)}, {"bench", q.text(1)}, {"conflicts", nlohmann::json::array()}};
    Statement c(db,
                "SELECT other_bench, other_local_id, other_global_id FROM lab_conflicts WHERE specimen_id=? "
                "ORDER BY other_global_id");
    c.bind(1, q.integer(0));
    while (c.step())
      out["conflicts"].push_back("specimen " + std::to_string(c.integer(1)) + " of bench '" + c.text(0) +
                                 "' (lab id " + std::to_string(c.integer(2)) + ")");
    return out;
  });
  if (found.is_null()) throw ApiError(404, "not-found", "no specimen labelled '" + label + "'");
  if (!found["conflicts"].empty()) {
    const std::string bench = found["bench"].get<std::string>();
    std::string others;
    for (const auto& o : found["conflicts"]) others += (others.empty() ? "" : ", ") + o.get<std::string>();
    throw ApiError(409, "ambiguous-label",
                   "the label '" + label + "' is ambiguous: it is specimen " + found["id"].dump() +
                       " here (" +
                       (bench.empty() ? "registered on this bench '" + bench_->config().id + "'"
                                      : "from bench '" + bench + "'") +
                       ") and " + others + "; name the specimen by id");
  }
  return found["id"].get<std::int64_t>();
}

SpecimenInfo Service::loadSpecimen(std::int64_t id) {
  auto j = getSpecimen(id);
  SpecimenInfo s;
  s.id = id;
  s.label = j["label"];
  s.cell_type = j["type"];
  s.model = j["model"];
  s.material = j["material"];
  s.printer = j["printer"];
  s.batch = j["batch"];
  if (j["design"].is_object()) s.design = j["design"].dump();
  for (const auto& [k, v] : j["params"].items()) {
    if (v.is_array()) {
      s.lists[k] = v.get<std::vector<double>>();
    } else {
      s.params[k] = v.get<double>();
    }
  }
  return s;
}

void checkMethodApplies(const std::string& method_name, const SpecimenInfo& specimen) {
  if (const sim::CellType* type = sim::findCellType(specimen.cell_type)) {
    auto applies = type->methods();
    if (std::find(applies.begin(), applies.end(), method_name) == applies.end()) {
      std::string names;
      for (const auto& m : applies) names += (names.empty() ? "" : ", ") + m;
      throw ApiError(422, "refused",
                     "method '" + method_name + "' does not test a " + specimen.cell_type + " specimen (" +
                         specimen.label + "); its methods: " + names);
    }
  }
}

nlohmann::json Service::submitRun(const nlohmann::json& body) {
  RunRequest req = parseRunRequest(body);
  const std::string& method_name = req.method;
  const Method* method = findMethod(method_name);
  if (!method) {
    std::string names;
    for (const auto& m : methods()) names += (names.empty() ? "" : ", ") + m->name();
    throw ApiError(422, "unknown-method", "unknown method '" + method_name + "' (known: " + names + ")");
  }
  SpecimenInfo specimen =
      loadSpecimen(req.specimen_label.empty() ? req.specimen : specimenByLabel(req.specimen_label));
  checkMethodApplies(method_name, specimen);
  applyCalibration(specimen, req.calibration.value_or(0), req.nominal);
  if (bench_->safety().estopped()) {
    throw ApiError(409, "estop-latched",
                   "the emergency stop is latched (" + bench_->safety().estopReason() +
                       "); nothing was queued. Clear it with `metabench estop --reset` first");
  }
  sim::ParamValues given = req.params;
  for (const auto& [key, word] : req.words) {
    auto value = method->paramWord(key, word);
    if (!value)
      throw ApiError(422, "bad-parameter", "parameter '" + key + "': '" + word + "' is not a number");
    given[key] = *value;
  }
  try {
    sim::resolveParams(method->params(), given);  // an unknown or out-of-range parameter is bad input
  } catch (const sim::ParamError& e) {
    throw ApiError(422, "bad-parameter", e.what());
  }
  Prepared prepared;
  try {
    prepared = method->prepare(specimen, given, *bench_);
  } catch (const MethodError& e) {
    throw ApiError(422, "refused", e.what());
  } catch (const sim::ParamError& e) {
    throw ApiError(422, "bad-parameter", e.what());
  }
  // Refused now rather than queued to fail: a latched e-stop, or a specimen the stage still presses on.
  if (bench_->safety().estopped()) {
    throw ApiError(409, "estop",
                   "the emergency stop is latched (" + bench_->safety().estopReason() +
                       "); clear it with `metabench estop --reset` before starting a run");
  }
  // (A faulted device is not refused here: the run reconnects it when it starts.)
  if (std::string why = notReadyReason(prepared.plan.limits.max_force_n, false); !why.empty()) {
    throw ApiError(409, "not-ready", why);
  }
  // The gauge's calibration certificate (README "Instrument certificates"): refused here, before anything
  // moves, unless the request gives a reason to run without a valid one.
  nlohmann::json certs = checkCertificates(prepared.plan.limits.max_force_n, req.override_cert);
  std::string override_reason = certs["refusal"].get<std::string>().empty() ? "" : req.override_cert;
  std::vector<std::pair<std::string, std::string>> cert_events;
  if (!override_reason.empty())
    cert_events.emplace_back("certificate-override",
                             certs["refusal"].get<std::string>() + "; overridden: " + override_reason);
  for (const auto& w : certs["warnings"]) cert_events.emplace_back("certificate-range", w.get<std::string>());
  nlohmann::json cert_list = certs["certificates"];
  nlohmann::json params = prepared.params;
  nlohmann::json plan = prepared.plan.toJson();
  plan["dry_run"] = prepared.dry_run;
  std::string config_text = bench_->configText();
  std::vector<ResultRow> rows = prepared.predicted;
  rows.insert(rows.end(), prepared.truth.begin(), prepared.truth.end());
  std::int64_t specimen_id = specimen.id;
  std::int64_t calibration_id = specimen.calibration_id;
  nlohmann::json curve = prepared.predicted_curve;
  auto run_id =
      request([=](sqlite3* db) {
        Statement ins(db,
                      "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, "
                      "created_at, calibration_id) VALUES(?,?,?,?,?,'queued',?,?)");
        ins.bind(1, specimen_id).bind(2, method_name).bind(3, params.dump());
        ins.bind(4, config_text).bind(5, plan.dump()).bind(6, nowIso());
        if (calibration_id > 0) {
          ins.bind(7, calibration_id);
        } else {
          ins.bindNull(7);
        }
        ins.step();
        std::int64_t id = sqlite3_last_insert_rowid(db);
        Statement cert(db, "UPDATE runs SET certificates=?, cert_override=? WHERE id=?");
        cert.bind(1, cert_list.dump());
        if (override_reason.empty()) {
          cert.bindNull(2);
        } else {
          cert.bind(2, override_reason);
        }
        cert.bind(3, id).step();
        for (const auto& [kind, detail] : cert_events) {
          Statement ev(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?, 0, ?, ?)");
          ev.bind(1, id).bind(2, kind).bind(3, detail).step();
        }
        insertResults(db, id, rows);
        if (!curve.is_null()) {
          Statement pred(db, "INSERT INTO predictions(run_id, curve) VALUES(?,?)");
          pred.bind(1, id).bind(2, curve.dump());
          pred.step();
        }
        return nlohmann::json(id);
      }).get<std::int64_t>();
  {
    std::lock_guard lock(mutex_);
    queue_.push_back(Job{run_id, method, std::move(specimen), std::move(prepared), std::nullopt, nullptr});
  }
  queue_changed_.notify_all();
  return getRun(run_id);
}

void Service::transition(std::int64_t run_id, RunEvent event, const std::string& error,
                         const std::string& stop_reason) {
  storage_
      ->execute([=](sqlite3* db) {
        Statement q(db, "SELECT state FROM runs WHERE id=?");
        q.bind(1, run_id);
        if (!q.step()) throw StorageError("no run " + std::to_string(run_id));
        auto from = parseRunState(q.text(0));
        auto to = from ? nextRunState(*from, event) : std::nullopt;
        if (!to) {
          throw StorageError("run " + std::to_string(run_id) + ": '" + runEventName(event) +
                             "' is not allowed in state '" + q.text(0) + "'");
        }
        const char* sql =
            *to == RunState::kRunning
                ? "UPDATE runs SET state=?, error=?, started_at=coalesce(started_at, ?) WHERE id=?"
            : *to == RunState::kQueued
                ? "UPDATE runs SET state=?, error=?, ended_at=NULL, stop_reason=NULL WHERE id=?"
                : "UPDATE runs SET state=?, error=?, ended_at=?, sample_count=(SELECT count(*) FROM "
                  "samples WHERE run_id=runs.id) WHERE id=?";
        Statement upd(db, sql);
        upd.bind(1, std::string(runStateName(*to))).bind(2, error);
        if (*to == RunState::kQueued) {
          upd.bind(3, run_id);
        } else {
          upd.bind(3, nowIso()).bind(4, run_id);
        }
        upd.step();
        if (!stop_reason.empty()) {
          Statement reason(db, "UPDATE runs SET stop_reason=? WHERE id=?");
          reason.bind(1, stop_reason).bind(2, run_id);
          reason.step();
        }
        return nlohmann::json();
      })
      .get();
}

void Service::workerLoop() {
  for (;;) {
    Job job;
    {
      std::unique_lock lock(mutex_);
      queue_changed_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      job = std::move(queue_.front());
      queue_.pop_front();
      active_run_ = job.run_id;
      abort_active_ = false;
    }
    try {
      execute(job);
    } catch (const std::exception& e) {
      spdlog::error("run {}: {}", job.run_id, e.what());
      try {
        transition(job.run_id, RunEvent::kFail, std::string("internal error: ") + e.what());
      } catch (...) {
      }
    }
    {
      std::lock_guard lock(mutex_);
      active_run_ = 0;
      active_run_error_.clear();
    }
    run_finished_.notify_all();
  }
}

void Service::execute(Job& job) {
  std::unique_lock dev(device_mutex_);
  transition(job.run_id, RunEvent::kStart);
  // A device that faulted earlier (unplugged, timed out) gets one reconnect: close + open.
  for (const auto& [role, device] : bench_->devices()) {
    if (device->state() != drivers::DeviceState::kFaulted) continue;
    try {
      device->close();
      device->open();
      spdlog::info("bench: reconnected {}", role);
    } catch (const std::exception& e) {
      std::string why = "device '" + role + "' is faulted and could not be reopened: " + e.what();
      bus_.publish(EventRecord{job.run_id, 0, "refused", why});
      live_.endRun("failed");
      transition(job.run_id, RunEvent::kFail, why);
      return;
    }
  }
  if (job.method && bench_->world())
    job.method->mount(job.specimen, job.prepared, *bench_, job.resume ? &*job.resume : nullptr);
  try {
    readNow();
  } catch (const ApiError&) {
    // Not fatal here: the executor's first reading fails the same way and marks the device.
  }
  if (std::string why = notReadyReason(job.prepared.plan.limits.max_force_n, true); !why.empty()) {
    bus_.publish(EventRecord{job.run_id, 0, "refused", why});
    live_.endRun("failed");
    transition(job.run_id, RunEvent::kFail, "refused: " + why);
    return;
  }
  // The certificate again, now that it starts: a run may wait in the queue past its gauge's due date (behind
  // a durability run of several days), or be queued again after a restart. The reason given at submission,
  // if any, still holds.
  try {
    checkCertificates(job.prepared.plan.limits.max_force_n, storedCertOverride(job.run_id));
  } catch (const ApiError& e) {
    std::string why = std::string(e.what()) + " (checked again when the run started)";
    const std::string queued = "; nothing was queued";
    if (auto at = why.find(queued); at != std::string::npos)
      why.replace(at, queued.size(), "; nothing moved");
    bus_.publish(EventRecord{job.run_id, 0, "refused", why});
    live_.endRun("failed");
    // A resumable run keeps what it did: interrupted, it can be resumed with a reason.
    transition(job.run_id, job.method && job.method->resumable() ? RunEvent::kInterrupt : RunEvent::kFail,
               "refused: " + why);
    return;
  }
  std::unique_ptr<RunObserver> observer =
      job.method ? job.method->observer(job.specimen, job.prepared) : nullptr;
  if (observer && job.resume && !job.observer_state.is_null()) observer->restore(job.observer_state);
  ExecutionResult result = executor_.execute(job.run_id, job.prepared.plan, abort_active_, observer.get(),
                                             job.resume ? &*job.resume : nullptr);
  dev.unlock();
  if (result.outcome != Outcome::kCompleted) {
    // The run is over and the bench is free; until its end is stored (after every sample before it, which
    // waits while storage is faulted), status and the live view say how it ended.
    std::lock_guard lock(mutex_);
    active_run_error_ = result.error;
  }
  // A resumable run stopped by a fault of a device or of storage is interrupted: `resume` continues it.
  const bool interrupt = result.outcome != Outcome::kCompleted && job.method && job.method->resumable() &&
                         (result.storage_fault || result.device_fault);
  const char* ended = interrupt ? "interrupted" : result.outcome == Outcome::kAborted ? "aborted" : "failed";
  if (result.outcome != Outcome::kCompleted && storage_->faulted()) live_.endRun(ended);
  // While storage is faulted this waits until it works again: the run's rows are kept, not dropped.
  storage_->flush();
  std::int64_t id = job.run_id;
  // Why the run ended, stored on it: the cycles' own reason, else how the execution ended.
  std::string stop_reason = result.stop_reason;
  if (stop_reason.empty()) {
    if (result.outcome == Outcome::kCompleted) {
      stop_reason = "completed";
    } else if (result.outcome == Outcome::kAborted) {
      stop_reason = result.trip && result.trip->kind == "estop" ? "estop" : "aborted";
    } else {
      stop_reason = result.storage_fault ? "storage" : result.trip ? "limit" : "fault";
    }
  }
  if (observer) {
    // Observed runs report what was observed, however they ended (every completed cycle counts).
    std::vector<ResultRow> measured = observer->results();
    storage_
        ->execute([=](sqlite3* db) {
          insertResults(db, id, measured);
          return nlohmann::json();
        })
        .get();
  }
  if (result.outcome != Outcome::kCompleted) {
    if (result.last_cycle >= 0 || (job.method && job.method->resumable())) {
      bus_.publish(EventRecord{
          id, 0, "stop",
          stop_reason + " after cycle " + std::to_string(result.last_cycle) + ": " + result.error});
    }
    live_.endRun(ended);
    transition(id,
               interrupt                             ? RunEvent::kInterrupt
               : result.outcome == Outcome::kAborted ? RunEvent::kAbort
                                                     : RunEvent::kFail,
               result.error, stop_reason);
    return;
  }
  std::string analysis_error;
  if (!observer) {
    RunSamples samples = storage_->read([&](sqlite3* db) {
      RunSamples s;
      Statement q(
          db, "SELECT deflection_mm, force_n, position_mm, phase FROM samples WHERE run_id=? ORDER BY seq");
      q.bind(1, id);
      while (q.step()) {
        s.deflection_mm.push_back(q.real(0));
        s.force_n.push_back(q.real(1));
        s.position_mm.push_back(q.real(2));
        s.phase.push_back(static_cast<int>(q.integer(3)));
      }
      return s;
    });
    std::vector<ResultRow> measured;
    try {
      measured = job.method->analyse(job.specimen, job.prepared, samples);
    } catch (const std::exception& e) {
      analysis_error = e.what();
    }
    storage_
        ->execute([=](sqlite3* db) {
          insertResults(db, id, measured);
          return nlohmann::json();
        })
        .get();
  }
  live_.endRun(analysis_error.empty() ? "completed" : "failed");
  if (!analysis_error.empty()) {
    transition(id, RunEvent::kFail, "analysis failed: " + analysis_error, "fault");
  } else {
    transition(id, RunEvent::kFinish, "", stop_reason);
  }
}

nlohmann::json Service::runRecord(std::int64_t id) {
  return storage_->read([id](sqlite3* db) {
    Statement q(
        db,
        "SELECT id, specimen_id, method, method_params, state, error, created_at, started_at, ended_at, "
        "sample_count, plan, stop_reason, source, source_file, calibration_id, certificates, cert_override, "
        "origin_bench, origin_local_id, global_id FROM runs WHERE id=?");
    q.bind(1, id);
    if (!q.step()) return nlohmann::json();
    nlohmann::json run{{"id", q.integer(0)},
                       {"specimen", q.integer(1)},
                       {"method", q.text(2)},
                       {"params", nlohmann::json::parse(q.text(3))},
                       {"state", q.text(4)},
                       {"error", q.text(5)},
                       {"created_at", q.text(6)},
                       {"started_at", q.isNull(7) ? nlohmann::json() : nlohmann::json(q.text(7))},
                       {"ended_at", q.isNull(8) ? nlohmann::json() : nlohmann::json(q.text(8))},
                       {"sample_count", q.integer(9)},
                       {"stop_reason", q.isNull(11) ? nlohmann::json() : nlohmann::json(q.text(11))},
                       {"source", q.text(12)},
                       // The calibration its predictions were made with (null: the nominal model).
                       {"calibration_id", q.isNull(14) ? nlohmann::json() : nlohmann::json(q.integer(14))}};
    if (!q.isNull(13)) run["source_file"] = nlohmann::json::parse(q.text(13), nullptr, false);
    // A run fetched from the lab database (`lab fetch`): where it ran.
    run["origin"] =
        q.isNull(17) ? nlohmann::json()
                     : nlohmann::json{
                           {"bench", q.text(17)}, {"local_id", q.integer(18)}, {"global_id", q.integer(19)}};
    // A calibration pulled from the lab database: the lab calibration it is a copy of.
    run["calibration_origin"] = nullptr;
    if (!q.isNull(14)) {
      Statement o(db, "SELECT origin_bench, origin_local_id, origin_global_id FROM calibrations WHERE id=?");
      o.bind(1, q.integer(14));
      if (o.step() && !o.isNull(0))
        run["calibration_origin"] = {
            {"bench", o.text(0)}, {"local_id", o.integer(1)}, {"global_id", o.integer(2)}};
    }
    // The instrument certificates the run was submitted under, and the reason given to run without one.
    run["certificates"] =
        q.isNull(15) ? nlohmann::json::array() : nlohmann::json::parse(q.text(15), nullptr, false);
    run["cert_override"] = q.isNull(16) ? nlohmann::json() : nlohmann::json(q.text(16));
    // A cycling run: its progress, and whether it can be resumed.
    nlohmann::json plan = nlohmann::json::parse(q.text(10), nullptr, false);
    if (plan.is_object() && plan.contains("steps") && plan["steps"].is_array()) {
      for (const auto& step : plan["steps"]) {
        if (!step.is_object() || step.value("kind", "") != "cycle") continue;
        Statement c(db, "SELECT max(cycle) FROM cycles WHERE run_id=?");
        c.bind(1, id);
        c.step();
        run["cycles"] = {{"last_completed", c.isNull(0) ? nlohmann::json() : nlohmann::json(c.integer(0))},
                         {"total", step.value("last_cycle", 0)}};
        const Method* m = findMethod(run["method"].get<std::string>());
        run["resumable"] = run["state"] == "interrupted" && m && m->resumable();
      }
    }
    if (run["state"] == "running" || run["state"] == "queued") {
      Statement c(db, "SELECT count(*) FROM samples WHERE run_id=?");
      c.bind(1, id);
      c.step();
      run["sample_count"] = c.integer(0);
    }
    nlohmann::json results = nlohmann::json::object();
    Statement r(db, "SELECT name, source, value, unit FROM results WHERE run_id=? ORDER BY rowid");
    r.bind(1, id);
    // Keep the method's display order: results were inserted in it.
    std::vector<std::string> order;
    while (r.step()) {
      std::string name = r.text(0);
      if (!results.contains(name)) {
        results[name] = {{"unit", r.text(3)}};
        order.push_back(name);
      }
      results[name][r.text(1)] = r.isNull(2) ? nlohmann::json() : nlohmann::json(r.real(2));
    }
    for (auto& [name, entry] : results.items()) {
      if (entry.contains("measured") && entry.contains("predicted") && entry["measured"].is_number() &&
          entry["predicted"].is_number() && entry["unit"] != "") {
        // The prediction's error relative to the measurement (as the report pictures show it).
        double m = entry["measured"], p = entry["predicted"];
        if (std::abs(m) > 1e-12) entry["error_pct"] = (p - m) / std::abs(m) * 100.0;
      }
    }
    run["results"] = results;
    nlohmann::json events = nlohmann::json::array();
    Statement e(db, "SELECT t_s, kind, detail FROM events WHERE run_id=? ORDER BY id");
    e.bind(1, id);
    while (e.step()) events.push_back({{"t_s", e.real(0)}, {"kind", e.text(1)}, {"detail", e.text(2)}});
    run["events"] = events;
    // Predictions made again under other calibrations (metabench repredict), by calibration id (0: nominal).
    nlohmann::json again = nlohmann::json::object();
    Statement rp(db,
                 "SELECT calibration_id, name, value, unit FROM repredictions WHERE run_id=? ORDER BY "
                 "calibration_id, rowid");
    rp.bind(1, id);
    while (rp.step()) {
      auto& entry = again[std::to_string(rp.integer(0))][rp.text(1)];
      entry = {{"value", rp.isNull(2) ? nlohmann::json() : nlohmann::json(rp.real(2))}, {"unit", rp.text(3)}};
    }
    if (!again.empty()) run["repredictions"] = again;
    return run;
  });
}

nlohmann::json Service::getRun(std::int64_t id) {
  auto run = runRecord(id);
  if (run.is_null()) throw ApiError(404, "not-found", "no run " + std::to_string(id));
  return run;
}

nlohmann::json Service::listRuns(int limit, std::int64_t offset) {
  return storage_->read([limit, offset](sqlite3* db) {
    Statement q(db,
                "SELECT r.id, r.specimen_id, s.label, r.method, r.state, r.created_at, r.ended_at, r.error, "
                "r.origin_bench FROM runs r "
                "JOIN specimens s ON s.id = r.specimen_id ORDER BY r.id DESC LIMIT ? OFFSET ?");
    q.bind(1, static_cast<std::int64_t>(limit)).bind(2, offset);
    nlohmann::json out = nlohmann::json::array();
    while (q.step()) {
      out.push_back({{"id", q.integer(0)},
                     {"specimen", q.integer(1)},
                     {"label", q.text(2)},
                     {"method", q.text(3)},
                     {"state", q.text(4)},
                     {"created_at", q.text(5)},
                     {"ended_at", q.isNull(6) ? nlohmann::json() : nlohmann::json(q.text(6))},
                     {"error", q.text(7)},
                     {"origin_bench", q.isNull(8) ? nlohmann::json() : nlohmann::json(q.text(8))}});
    }
    return out;
  });
}

nlohmann::json Service::abortRun(std::int64_t id) {
  auto run = getRun(id);  // 404 if absent
  if (run["state"] == "interrupted") {
    // Given up instead of resumed.
    transition(id, RunEvent::kAbort, "interrupted run given up", "aborted");
    return getRun(id);
  }
  bool was_queued = false;
  {
    std::lock_guard lock(mutex_);
    if (active_run_ == id) {
      abort_active_ = true;
    } else {
      for (auto it = queue_.begin(); it != queue_.end(); ++it) {
        if (it->run_id == id) {
          queue_.erase(it);
          was_queued = true;
          break;
        }
      }
    }
  }
  if (was_queued) transition(id, RunEvent::kAbort, "aborted before it started");
  return getRun(id);
}

nlohmann::json Service::resumeRun(std::int64_t id, const std::string& override_cert) {
  auto run = getRun(id);  // 404 if absent
  const Method* method = findMethod(run["method"].get<std::string>());
  std::string state = run["state"];
  if (!method || !method->resumable()) {
    throw ApiError(409, "not-resumable",
                   "run " + std::to_string(id) + " is a " + run["method"].get<std::string>() +
                       " run; only interrupted durability runs can be resumed");
  }
  if (state != "interrupted") {
    throw ApiError(409, "not-resumable",
                   "run " + std::to_string(id) + " is " + state + "; only an interrupted run can be resumed");
  }
  if (bench_->safety().estopped()) {
    throw ApiError(409, "estop",
                   "the emergency stop is latched (" + bench_->safety().estopReason() +
                       "); clear it with `metabench estop --reset` before resuming");
  }
  Job job;
  StoredProgress progress;
  try {
    job = planStoredRun(id);
    progress = storedProgress(id);
  } catch (const MethodError& e) {
    throw ApiError(409, "not-resumable", "run " + std::to_string(id) + " cannot be resumed: " + e.what());
  } catch (const sim::ParamError& e) {
    throw ApiError(409, "not-resumable", "run " + std::to_string(id) + " cannot be resumed: " + e.what());
  }
  if (std::string why = notReadyReason(job.prepared.plan.limits.max_force_n, false); !why.empty()) {
    throw ApiError(409, "not-ready", why);
  }
  // The certificate as at submission; a durability run may outlive its gauge's due date. A reason given
  // now is stored with the run, like one given at submission.
  const std::string stored_override = storedCertOverride(id);
  nlohmann::json certs = checkCertificates(job.prepared.plan.limits.max_force_n,
                                           override_cert.empty() ? stored_override : override_cert);
  std::string reason = certs["refusal"].get<std::string>().empty() ? "" : override_cert;
  if (!reason.empty()) {
    std::string refusal = certs["refusal"];
    request([=](sqlite3* db) {
      Statement up(db, "UPDATE runs SET cert_override=? WHERE id=?");
      up.bind(1, reason).bind(2, id).step();
      Statement ev(db,
                   "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?, ?, 'certificate-override', ?)");
      ev.bind(1, id)
          .bind(2, progress.point.t_offset_s)
          .bind(3, refusal + "; overridden at resume: " + reason);
      ev.step();
      return nlohmann::json();
    });
  }
  queueResume(std::move(job), progress, "resumed by request");
  return getRun(id);
}

nlohmann::json Service::runCycles(std::int64_t id, std::int64_t after, int limit) {
  getRun(id);
  return storage_->read([=](sqlite3* db) {
    Statement q(db, (std::string("SELECT ") + kCycleColumns +
                     " FROM cycles WHERE run_id=? AND cycle>? ORDER BY cycle LIMIT ?")
                        .c_str());
    q.bind(1, id).bind(2, after).bind(3, static_cast<std::int64_t>(limit));
    nlohmann::json rows = nlohmann::json::array();
    while (q.step()) rows.push_back(cycleRow(q));
    return nlohmann::json{{"run", id}, {"columns", cycleColumnNames()}, {"rows", rows}};
  });
}

nlohmann::json Service::runSamples(std::int64_t id, std::int64_t after, int limit) {
  getRun(id);
  return storage_->read([=](sqlite3* db) {
    Statement q(
        db,
        "SELECT seq, t_s, position_mm, force_n, deflection_mm, phase, cycle, discarded FROM samples WHERE "
        "run_id=? AND seq>? ORDER BY seq LIMIT ?");
    q.bind(1, id).bind(2, after).bind(3, static_cast<std::int64_t>(limit));
    nlohmann::json rows = nlohmann::json::array();
    while (q.step()) {
      rows.push_back({q.integer(0), q.real(1), q.real(2), q.real(3), q.real(4),
                      phaseName(static_cast<Phase>(q.integer(5))), q.integer(6), q.integer(7)});
    }
    return nlohmann::json{
        {"run", id},
        {"columns", {"seq", "t_s", "position_mm", "force_n", "deflection_mm", "phase", "cycle", "discarded"}},
        {"samples", rows}};
  });
}

std::string Service::runSamplesCsv(std::int64_t id) {
  getRun(id);
  return storage_->read([=](sqlite3* db) {
    std::ostringstream out;
    out.precision(9);
    out << "seq,t_s,position_mm,force_n,deflection_mm,phase,cycle,discarded\n";
    Statement q(db,
                "SELECT seq, t_s, position_mm, force_n, deflection_mm, phase, cycle, discarded FROM samples "
                "WHERE run_id=? ORDER BY seq");
    q.bind(1, id);
    while (q.step()) {
      out << q.integer(0) << ',' << q.real(1) << ',' << q.real(2) << ',' << q.real(3) << ',' << q.real(4)
          << ',' << phaseName(static_cast<Phase>(q.integer(5))) << ',' << q.integer(6) << ',' << q.integer(7)
          << '\n';
    }
    return out.str();
  });
}

nlohmann::json Service::live(std::int64_t id, std::int64_t after, int wait_ms) {
  auto out = live_.poll(id, after, 5000, wait_ms);
  if (!out["active"].get<bool>()) {
    auto run = getRun(id);
    out["state"] = run["state"];
    out["sample_count"] = run["sample_count"];
  }
  return out;
}

nlohmann::json Service::estop(const std::string& reason) {
  bench_->safety().estop(reason.empty() ? "emergency stop requested" : reason);
  abort_motion_ = true;
  {
    std::lock_guard lock(mutex_);
    if (active_run_) abort_active_ = true;
  }
  return {{"latched", true}, {"reason", bench_->safety().estopReason()}};
}

nlohmann::json Service::resetEstop() {
  {
    std::lock_guard lock(mutex_);
    if (active_run_) throw ApiError(409, "busy", "a run is still stopping; reset after it has ended");
  }
  if (!bench_->safety().resetEstop())
    throw ApiError(409, "alarm", "the stage reports an alarm; clear it first");
  return {{"latched", false}};
}

namespace {

double numberField(const nlohmann::json& body, const char* key, std::optional<double> fallback) {
  if (!body.contains(key)) {
    if (fallback) return *fallback;
    throw ApiError(400, "bad-request", std::string("'") + key + "' is required");
  }
  if (!body[key].is_number() || !std::isfinite(body[key].get<double>()))
    throw ApiError(400, "bad-request", std::string("'") + key + "' must be a number");
  return body[key].get<double>();
}

// Keys are checked where the request is parsed (the API's route table); only the shape is checked here.
void requireObject(const nlohmann::json& body) {
  if (!body.is_object()) throw ApiError(400, "bad-request", "expected a JSON object");
}

std::string num(double v) {
  std::ostringstream out;
  out.precision(5);
  out << v;
  return out.str();
}

}  // namespace

std::unique_lock<std::mutex> Service::claimBench(bool require_estop_clear) {
  std::unique_lock dev(device_mutex_, std::try_to_lock);
  {
    std::lock_guard lock(mutex_);
    if (!dev || active_run_) throw ApiError(409, "busy", "a run is using the bench; wait for it or abort it");
  }
  auto& safety = bench_->safety();
  if (require_estop_clear && safety.estopped()) {
    throw ApiError(409, "estop",
                   "the emergency stop is latched (" + safety.estopReason() +
                       "); clear it with `metabench estop --reset` first");
  }
  return dev;
}

nlohmann::json Service::runMaintenance(const Plan& plan, const std::string& what) {
  abort_motion_ = false;
  ExecutionResult r = executor_.execute(0, plan, abort_motion_);
  LiveReading after = readNow();
  nlohmann::json out{{"operation", what},
                     {"position_mm", after.position_mm},
                     {"force_n", after.force_n},
                     {"overload", after.overload}};
  if (r.outcome != Outcome::kCompleted) {
    throw ApiError(
        409, "stopped",
        what + " stopped at " + num(after.position_mm) + " mm, " + num(after.force_n) + " N: " + r.error);
  }
  return out;
}

nlohmann::json Service::jog(const nlohmann::json& body) {
  requireObject(body);
  const auto& cfg = bench_->config().safety;
  double distance = numberField(body, "distance_mm", std::nullopt);
  double speed = numberField(body, "speed_mm_s", cfg.jog_speed_mm_s);
  if (!(speed > 0) || speed > cfg.jog_speed_mm_s) {
    throw ApiError(422, "bad-parameter",
                   "speed_mm_s " + num(speed) + " mm/s is outside (0, " + num(cfg.jog_speed_mm_s) +
                       "] mm/s ([safety] jog_speed_mm_s)");
  }
  if (std::abs(distance) < 1e-4) throw ApiError(422, "bad-parameter", "distance_mm must not be zero");
  std::unique_lock dev = claimBench(true);
  auto& safety = bench_->safety();
  LiveReading now = readNow();
  double cap = bench_->gauge().capacityN();
  bool loaded = now.overload || std::abs(now.force_n) > cfg.jog_force_n;
  // Compression (positive) is relieved by moving down the axis, tension by moving up.
  int unload_direction = now.force_n >= 0 ? -1 : +1;
  int direction = distance > 0 ? +1 : -1;
  if (loaded && direction != unload_direction) {
    throw ApiError(422, "refused",
                   "the gauge reads " + num(now.force_n) + " N" + (now.overload ? " (overload)" : "") +
                       ": only moves that unload the specimen are allowed (distance_mm " +
                       (unload_direction < 0 ? "< 0" : "> 0") + "); `metabench retract` does that");
  }
  double target = now.position_mm + distance;
  drivers::TravelLimits travel = safety.machineTravel();
  if (target < travel.min_mm || target > travel.max_mm) {
    throw ApiError(422, "refused",
                   "target " + num(target) + " mm is outside the usable travel [" + num(travel.min_mm) +
                       ", " + num(travel.max_mm) + "] mm");
  }
  drivers::TravelLimits stage = bench_->stage().travel();
  Plan plan;
  plan.sample_rate_hz = bench_->config().sample_rate_hz;
  plan.limits.min_position_mm = std::max(stage.min_mm, std::min(now.position_mm, target) - 0.05);
  plan.limits.max_position_mm = std::min(stage.max_mm, std::max(now.position_mm, target) + 0.05);
  plan.limits.max_speed_mm_s = speed;
  if (loaded) {
    // Off a loaded specimen: the force may start above every limit; it may only fall.
    plan.limits.max_force_n = safety.machineMaxForceN();
    plan.limits.recovery_ceiling_n =
        std::max(std::abs(now.force_n), now.overload ? cap : 0.0) + std::max(cfg.jog_force_n, 0.02 * cap);
    plan.steps = {moveStep(Phase::kSetup, target, false, speed, "jog off the specimen", false)};
  } else {
    // Free, or touching lightly: a jog towards the specimen stops at jog_force_n; anything beyond twice
    // that trips.
    plan.limits.max_force_n = std::min(safety.machineMaxForceN(), 2 * cfg.jog_force_n);
    Step step;
    step.kind = StepKind::kMoveUntil;
    step.phase = Phase::kSetup;
    step.target_mm = target;
    step.speed_mm_s = speed;
    step.until_force_n = cfg.jog_force_n;
    step.record = false;
    step.label = "jog";
    plan.steps = {step};
  }
  if (std::string why = checkPlan(plan, *bench_); !why.empty()) throw ApiError(422, "refused", why);
  auto out = runMaintenance(plan, loaded ? "jog (unloading)" : "jog");
  out["from_mm"] = now.position_mm;
  out["target_mm"] = target;
  return out;
}

nlohmann::json Service::retract(const nlohmann::json& body) {
  requireObject(body);
  const auto& cfg = bench_->config().safety;
  double distance = numberField(body, "distance_mm", 5.0);
  if (!(distance > 0)) throw ApiError(422, "bad-parameter", "distance_mm must be positive");
  LiveReading now;
  {
    std::unique_lock dev = claimBench(false);
    now = readNow();
  }
  bool loaded = now.overload || std::abs(now.force_n) > cfg.jog_force_n;
  int direction = loaded && now.force_n < 0 ? +1 : -1;
  drivers::TravelLimits travel = bench_->safety().machineTravel();
  double target = std::clamp(now.position_mm + direction * distance, travel.min_mm, travel.max_mm);
  if (std::abs(target - now.position_mm) < 1e-3) {
    throw ApiError(
        422, "refused",
        "the stage is at the end of its usable travel (" + num(now.position_mm) + " mm); nothing to retract");
  }
  nlohmann::json jog_body{{"distance_mm", target - now.position_mm}};
  if (body.contains("speed_mm_s")) jog_body["speed_mm_s"] = body["speed_mm_s"];
  return jog(jog_body);
}

nlohmann::json Service::home() {
  const auto& cfg = bench_->config().safety;
  std::unique_lock dev = claimBench(true);
  auto& safety = bench_->safety();
  LiveReading now = readNow();
  if (now.overload || std::abs(now.force_n) > cfg.jog_force_n) {
    throw ApiError(409, "loaded",
                   "the gauge reads " + num(now.force_n) +
                       " N: move the stage off the specimen (`metabench retract`) before homing");
  }
  drivers::TravelLimits stage = bench_->stage().travel();
  Plan plan;
  plan.sample_rate_hz = bench_->config().sample_rate_hz;
  plan.limits.min_position_mm = stage.min_mm;
  plan.limits.max_position_mm = stage.max_mm;
  plan.limits.max_speed_mm_s = stage.max_speed_mm_s;
  plan.limits.max_force_n = std::min(safety.machineMaxForceN(), 2 * cfg.jog_force_n);
  plan.steps = {homeStep()};
  return runMaintenance(plan, "home");
}

nlohmann::json Service::waitRun(std::int64_t id, double timeout_s) {
  auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                             std::chrono::duration<double>(timeout_s));
  for (;;) {
    auto run = getRun(id);
    auto state = parseRunState(run["state"]);
    bool ended = state && *state != RunState::kQueued && *state != RunState::kRunning;
    if (ended || std::chrono::steady_clock::now() >= deadline) return run;
    std::unique_lock lock(mutex_);
    run_finished_.wait_for(lock, std::chrono::milliseconds(20));
  }
}

nlohmann::json Service::reportData(std::int64_t id) {
  auto run = getRun(id);
  auto specimen = getSpecimen(run["specimen"]);
  if (run["method"] == "motion") return motionReportData(run, specimen);
  if (run.contains("cycles")) {
    // A cycling run: per-cycle summaries thinned for a log axis, and the raw curves of three kept cycles.
    nlohmann::json out{{"kind", "durability"}, {"run", run}, {"specimen", specimen}};
    out["stop_reason"] = run["stop_reason"];
    auto data = storage_->read([id](sqlite3* db) {
      nlohmann::json rows = nlohmann::json::array();
      Statement n(db, "SELECT count(*), max(cycle) FROM cycles WHERE run_id=?");
      n.bind(1, id);
      n.step();
      std::int64_t count = n.integer(0), last = n.isNull(1) ? -1 : n.integer(1);
      Statement q(
          db,
          (std::string("SELECT ") + kCycleColumns + " FROM cycles WHERE run_id=? ORDER BY cycle").c_str());
      q.bind(1, id);
      long last_bin = -1, last_tracked_bin = -1;
      while (q.step()) {
        std::int64_t c = q.integer(0);
        // At most ~500 rows per decade of cycles (all of them for short runs), and always the last. A
        // mechanism's tracked cycles (they alone carry a path error) are thinned on their own.
        long bin = static_cast<long>(std::floor(500.0 * std::log10(static_cast<double>(c) + 1.0)));
        long& previous = q.isNull(12) ? last_bin : last_tracked_bin;
        if (count > 5000 && bin == previous && c != last) continue;
        previous = bin;
        rows.push_back(cycleRow(q));
      }
      // The cycles whose raw samples were kept: the first, a middle one and the last.
      std::vector<std::int64_t> kept;
      Statement k(
          db,
          "SELECT DISTINCT cycle FROM samples WHERE run_id=? AND cycle>=0 AND discarded=0 ORDER BY cycle");
      k.bind(1, id);
      while (k.step()) {
        if (k.integer(0) <= last) kept.push_back(k.integer(0));
      }
      nlohmann::json raw = nlohmann::json::array();
      std::vector<std::pair<std::int64_t, const char*>> pick;
      if (!kept.empty()) {
        pick.push_back({kept.front(), "first"});
        if (kept.size() > 2) pick.push_back({kept[kept.size() / 2], "middle"});
        if (kept.size() > 1) pick.push_back({kept.back(), "last"});
      }
      Statement r(
          db,
          "SELECT deflection_mm, force_n FROM samples WHERE run_id=? AND cycle=? AND discarded=0 ORDER BY "
          "seq");
      for (const auto& [c, label] : pick) {
        std::vector<double> d, f;
        r.bind(1, id).bind(2, c);
        while (r.step()) {
          d.push_back(r.real(0));
          f.push_back(r.real(1));
        }
        r.reset();
        raw.push_back({{"cycle", c}, {"label", label}, {"deflection_mm", d}, {"force_n", f}});
      }
      return nlohmann::json{{"rows", rows}, {"raw", raw}};
    });
    // Where it was resumed: the cycle each resume continued at (from the resume events this service writes).
    nlohmann::json resumes = nlohmann::json::array();
    for (const auto& e : run["events"]) {
      if (e["kind"] != "resume") continue;
      const std::string detail = e["detail"];
      const std::string marker = "continues at cycle ";
      auto pos = detail.find(marker);
      if (pos == std::string::npos) continue;
      resumes.push_back({{"cycle", std::atoll(detail.c_str() + pos + marker.size())}, {"t_s", e["t_s"]}});
    }
    out["resumes"] = resumes;
    out["cycles"] = {{"columns", cycleColumnNames()}, {"rows", data["rows"]}};
    out["raw"] = data["raw"];
    // A mechanism's run: its force is the peak handle force, and the path error has a stop threshold too.
    const bool mechanism = specimen.value("type", "") == "mechanism";
    const char* reference_name = mechanism ? "reference_handle_force_n" : "reference_charge_force_n";
    nlohmann::json reference;
    if (run["results"].contains(reference_name))
      reference = run["results"][reference_name].value("measured", nlohmann::json());
    double pct = run["params"].value("stop_drop_pct", 0.0);
    out["specimen_kind"] = mechanism ? "mechanism" : "spring";
    out[reference_name] = reference;
    out["stop_drop_pct"] = pct;
    out["stop_threshold_n"] = reference.is_number() && pct > 0
                                  ? nlohmann::json((1 - pct / 100) * reference.get<double>())
                                  : nlohmann::json();
    if (mechanism) out["stop_path_rms_mm"] = run["params"].value("stop_path_rms_mm", 0.0);
    return out;
  }
  auto samples = runSamples(id, -1, 10000000);
  // The prediction stored at submission (null for a run stored before schema version 2).
  auto prediction = storage_->read([id](sqlite3* db) {
    Statement q(db, "SELECT curve FROM predictions WHERE run_id=?");
    q.bind(1, id);
    return q.step() ? nlohmann::json::parse(q.text(0)) : nlohmann::json();
  });
  return {{"kind", run["method"] == "fold" ? "fold" : "spring"},
          {"run", run},
          {"specimen", specimen},
          {"samples", samples["samples"]},
          {"prediction", prediction}};
}

}  // namespace metabench::daemon
