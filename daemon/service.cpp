// The bench service: specimens, runs, the queue and the worker that executes runs.
#include "daemon/service.h"

#include <sqlite3.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <sstream>

#include <spdlog/spdlog.h>

#include "daemon/methods/spring_method.h"
#include "sim/spring/spring_model.h"

namespace metabench::daemon {

namespace {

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

const char* kSpecimenColumns =
    "id, label, cell_type, model, params, material, printer, batch, notes, created_at";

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
          {"created_at", q.text(9)}};
}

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

}  // namespace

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
    for (const auto& t : copy) {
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
    : bench_(std::move(bench)),
      storage_(std::make_unique<Storage>(db_path, storage_options)),
      storage_subscriber_(*storage_),
      executor_(*bench_, bus_, &live_) {
  bus_.subscribe(&storage_subscriber_);
  bus_.subscribe(&live_);
  for (auto id : storage_->recoveredRuns()) spdlog::warn("storage: run {} was interrupted by a restart", id);
  worker_ = std::thread([this] { workerLoop(); });
}

Service::~Service() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    abort_active_ = true;
  }
  queue_changed_.notify_all();
  if (worker_.joinable()) worker_.join();
  storage_->flush();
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
    if (auto* g = dynamic_cast<drivers::ForceGauge*>(device.get())) d["capacity_n"] = g->capacityN();
    if (auto* s = dynamic_cast<drivers::LinearStage*>(device.get())) {
      auto t = s->travel();
      d["travel_mm"] = {t.min_mm, t.max_mm};
      d["max_speed_mm_s"] = t.max_speed_mm_s;
    }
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
  std::lock_guard lock(mutex_);
  out["active_run"] = active_run_ ? nlohmann::json(active_run_) : nlohmann::json();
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
    out.push_back({{"name", m->name()}, {"summary", m->summary()}, {"params", params}});
  }
  return out;
}

nlohmann::json Service::addSpecimen(const nlohmann::json& body) {
  const SpecimenRequest req = parseSpecimenRequest(body);
  nlohmann::json p = req.params;
  const std::string &type = req.type, &model = req.model, &label = req.label, &material = req.material;
  const std::string &printer = req.printer, &batch = req.batch, &notes = req.notes;
  auto id =
      storage_
          ->execute([=](sqlite3* db) {
            Statement ins(db,
                          "INSERT INTO specimens(label, cell_type, model, params, material, printer, batch, "
                          "notes, created_at) VALUES(?,?,?,?,?,?,?,?,?)");
            // A unique placeholder until the id is known.
            std::string initial = label.empty() ? "pending-" + nowIso() : label;
            ins.bind(1, initial).bind(2, type).bind(3, model).bind(4, p.dump()).bind(5, material);
            ins.bind(6, printer).bind(7, batch).bind(8, notes).bind(9, nowIso());
            try {
              ins.step();
            } catch (const StorageError&) {
              throw ApiError(409, "conflict", "a specimen labelled '" + initial + "' exists already");
            }
            std::int64_t new_id = sqlite3_last_insert_rowid(db);
            if (label.empty()) {
              char buf[32];
              std::snprintf(buf, sizeof buf, "S-%04lld", static_cast<long long>(new_id));
              Statement upd(db, "UPDATE specimens SET label=? WHERE id=?");
              upd.bind(1, std::string(buf)).bind(2, new_id);
              upd.step();
            }
            return nlohmann::json(new_id);
          })
          .get()
          .get<std::int64_t>();
  return getSpecimen(id);
}

nlohmann::json Service::listSpecimens() {
  return storage_->read([](sqlite3* db) {
    Statement q(db, (std::string("SELECT ") + kSpecimenColumns + " FROM specimens ORDER BY id").c_str());
    nlohmann::json out = nlohmann::json::array();
    while (q.step()) out.push_back(specimenRow(q));
    return out;
  });
}

nlohmann::json Service::getSpecimen(std::int64_t id) {
  auto out = storage_->read([id](sqlite3* db) {
    Statement q(db, (std::string("SELECT ") + kSpecimenColumns + " FROM specimens WHERE id=?").c_str());
    q.bind(1, id);
    return q.step() ? specimenRow(q) : nlohmann::json();
  });
  if (out.is_null()) throw ApiError(404, "not-found", "no specimen " + std::to_string(id));
  return out;
}

SpecimenInfo Service::loadSpecimen(std::int64_t id) {
  auto j = getSpecimen(id);
  SpecimenInfo s;
  s.id = id;
  s.label = j["label"];
  s.cell_type = j["type"];
  s.model = j["model"];
  s.material = j["material"];
  for (const auto& [k, v] : j["params"].items()) s.params[k] = v.get<double>();
  return s;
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
  SpecimenInfo specimen = loadSpecimen(req.specimen);
  const sim::ParamValues& given = req.params;
  Prepared prepared;
  try {
    prepared = method->prepare(specimen, given, *bench_);
  } catch (const MethodError& e) {
    throw ApiError(422, "refused", e.what());
  } catch (const sim::ParamError& e) {
    throw ApiError(422, "bad-parameter", e.what());
  }
  nlohmann::json params = prepared.params;
  nlohmann::json plan = prepared.plan.toJson();
  plan["dry_run"] = prepared.dry_run;
  std::string config_text = bench_->configText();
  std::vector<ResultRow> rows = prepared.predicted;
  rows.insert(rows.end(), prepared.truth.begin(), prepared.truth.end());
  std::int64_t specimen_id = specimen.id;
  auto run_id =
      storage_
          ->execute([=](sqlite3* db) {
            Statement ins(db,
                          "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, "
                          "created_at) VALUES(?,?,?,?,?,'queued',?)");
            ins.bind(1, specimen_id).bind(2, method_name).bind(3, params.dump());
            ins.bind(4, config_text).bind(5, plan.dump()).bind(6, nowIso());
            ins.step();
            std::int64_t id = sqlite3_last_insert_rowid(db);
            insertResults(db, id, rows);
            return nlohmann::json(id);
          })
          .get()
          .get<std::int64_t>();
  {
    std::lock_guard lock(mutex_);
    queue_.push_back(Job{run_id, method, std::move(specimen), std::move(prepared)});
  }
  queue_changed_.notify_all();
  return getRun(run_id);
}

void Service::transition(std::int64_t run_id, RunEvent event, const std::string& error) {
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
                ? "UPDATE runs SET state=?, error=?, started_at=? WHERE id=?"
                : "UPDATE runs SET state=?, error=?, ended_at=?, sample_count=(SELECT count(*) FROM "
                  "samples WHERE run_id=runs.id) WHERE id=?";
        Statement upd(db, sql);
        upd.bind(1, std::string(runStateName(*to))).bind(2, error).bind(3, nowIso()).bind(4, run_id);
        upd.step();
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
    }
    run_finished_.notify_all();
  }
}

void Service::execute(Job& job) {
  transition(job.run_id, RunEvent::kStart);
  if (bench_->world()) job.method->mount(job.specimen, job.prepared, *bench_);
  ExecutionResult result = executor_.execute(job.run_id, job.prepared.plan, abort_active_);
  storage_->flush();
  if (result.outcome != Outcome::kCompleted) {
    live_.endRun(result.outcome == Outcome::kAborted ? "aborted" : "failed");
    transition(job.run_id, result.outcome == Outcome::kAborted ? RunEvent::kAbort : RunEvent::kFail,
               result.error);
    return;
  }
  RunSamples samples = storage_->read([&](sqlite3* db) {
    RunSamples s;
    Statement q(db,
                "SELECT deflection_mm, force_n, position_mm, phase FROM samples WHERE run_id=? ORDER BY seq");
    q.bind(1, job.run_id);
    while (q.step()) {
      s.deflection_mm.push_back(q.real(0));
      s.force_n.push_back(q.real(1));
      s.position_mm.push_back(q.real(2));
      s.phase.push_back(static_cast<int>(q.integer(3)));
    }
    return s;
  });
  std::vector<ResultRow> measured;
  std::string analysis_error;
  try {
    measured = job.method->analyse(job.specimen, job.prepared, samples);
  } catch (const std::exception& e) {
    analysis_error = e.what();
  }
  std::int64_t id = job.run_id;
  storage_
      ->execute([=](sqlite3* db) {
        insertResults(db, id, measured);
        return nlohmann::json();
      })
      .get();
  live_.endRun(analysis_error.empty() ? "completed" : "failed");
  if (!analysis_error.empty()) {
    transition(id, RunEvent::kFail, "analysis failed: " + analysis_error);
  } else {
    transition(id, RunEvent::kFinish);
  }
}

nlohmann::json Service::runRecord(std::int64_t id) {
  return storage_->read([id](sqlite3* db) {
    Statement q(
        db,
        "SELECT id, specimen_id, method, method_params, state, error, created_at, started_at, ended_at, "
        "sample_count, plan FROM runs WHERE id=?");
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
                       {"sample_count", q.integer(9)}};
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
    return run;
  });
}

nlohmann::json Service::getRun(std::int64_t id) {
  auto run = runRecord(id);
  if (run.is_null()) throw ApiError(404, "not-found", "no run " + std::to_string(id));
  return run;
}

nlohmann::json Service::listRuns(int limit) {
  return storage_->read([limit](sqlite3* db) {
    Statement q(db,
                "SELECT r.id, r.specimen_id, s.label, r.method, r.state, r.created_at, r.ended_at, r.error "
                "FROM runs r "
                "JOIN specimens s ON s.id = r.specimen_id ORDER BY r.id DESC LIMIT ?");
    q.bind(1, static_cast<std::int64_t>(limit));
    nlohmann::json out = nlohmann::json::array();
    while (q.step()) {
      out.push_back({{"id", q.integer(0)},
                     {"specimen", q.integer(1)},
                     {"label", q.text(2)},
                     {"method", q.text(3)},
                     {"state", q.text(4)},
                     {"created_at", q.text(5)},
                     {"ended_at", q.isNull(6) ? nlohmann::json() : nlohmann::json(q.text(6))},
                     {"error", q.text(7)}});
    }
    return out;
  });
}

nlohmann::json Service::abortRun(std::int64_t id) {
  getRun(id);  // 404 if absent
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

nlohmann::json Service::runSamples(std::int64_t id, std::int64_t after, int limit) {
  getRun(id);
  return storage_->read([=](sqlite3* db) {
    Statement q(
        db,
        "SELECT seq, t_s, position_mm, force_n, deflection_mm, phase FROM samples WHERE run_id=? AND seq>? "
        "ORDER BY seq LIMIT ?");
    q.bind(1, id).bind(2, after).bind(3, static_cast<std::int64_t>(limit));
    nlohmann::json rows = nlohmann::json::array();
    while (q.step()) {
      rows.push_back({q.integer(0), q.real(1), q.real(2), q.real(3), q.real(4),
                      phaseName(static_cast<Phase>(q.integer(5)))});
    }
    return nlohmann::json{{"run", id},
                          {"columns", {"seq", "t_s", "position_mm", "force_n", "deflection_mm", "phase"}},
                          {"samples", rows}};
  });
}

std::string Service::runSamplesCsv(std::int64_t id) {
  getRun(id);
  return storage_->read([=](sqlite3* db) {
    std::ostringstream out;
    out.precision(9);
    out << "seq,t_s,position_mm,force_n,deflection_mm,phase\n";
    Statement q(db,
                "SELECT seq, t_s, position_mm, force_n, deflection_mm, phase FROM samples WHERE run_id=? "
                "ORDER BY seq");
    q.bind(1, id);
    while (q.step()) {
      out << q.integer(0) << ',' << q.real(1) << ',' << q.real(2) << ',' << q.real(3) << ',' << q.real(4)
          << ',' << phaseName(static_cast<Phase>(q.integer(5))) << '\n';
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

nlohmann::json Service::waitRun(std::int64_t id, double timeout_s) {
  auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                             std::chrono::duration<double>(timeout_s));
  for (;;) {
    auto run = getRun(id);
    auto state = parseRunState(run["state"]);
    if ((state && isFinal(*state)) || std::chrono::steady_clock::now() >= deadline) return run;
    std::unique_lock lock(mutex_);
    run_finished_.wait_for(lock, std::chrono::milliseconds(20));
  }
}

nlohmann::json Service::reportData(std::int64_t id) {
  auto run = getRun(id);
  auto specimen = getSpecimen(run["specimen"]);
  auto samples = runSamples(id, -1, 10000000);
  return {{"run", run}, {"specimen", specimen}, {"samples", samples["samples"]}};
}

}  // namespace metabench::daemon
