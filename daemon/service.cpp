// The bench service: its lifetime, status and devices, specimens, the e-stop and recovery moves. The run
// queue and its worker are in service_queue.cpp, stored runs in service_runs.cpp.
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

}  // namespace metabench::daemon
