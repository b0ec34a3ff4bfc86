// The replicator (daemon/lab/replicator.h): the change log and raw samples pushed to the lab database.
#include "daemon/lab/replicator.h"

#include <sqlite3.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <random>
#include <sstream>
#include <string_view>
#include <type_traits>

#include <spdlog/spdlog.h>

#include "daemon/lab/lab_schema.h"
#include "daemon/lab/pg.h"
#include "daemon/lab/specimen_pull.h"
#include "daemon/storage.h"

namespace metabench::daemon {
std::string nowIso();  // daemon/service.h
}

namespace metabench::daemon::lab {

namespace {

// How a change-log row names its row in the bench database.
enum class Key { kId, kRunCycle, kRunNameSource };

// One replicated table: the bench-side SELECT of one row (bound by its key) and the lab-side columns in the
// same order, each with the cast its text value needs.
struct TableSpec {
  const char* name;
  Key key;
  const char* select;
  std::vector<std::pair<const char*, const char*>> columns;  // lab column, cast ("" for none)
  const char* conflict;                                      // the lab primary key after bench
};

// The "cast" of runs.specimen_global_id: the pulled specimen's lab-wide id as the bench has it, else (a
// specimen of this bench, NULL locally) the global id the lab database gave this bench's own row ($3 is
// specimen_local_id).
constexpr const char* kSpecimenGlobalId = "specimen global id";

const std::vector<TableSpec>& tableSpecs() {
  static const std::vector<TableSpec> specs = {
      {"specimens",
       Key::kId,
       // Specimens pulled from the lab database are another bench's: never pushed as this bench's own.
       "SELECT id, label, cell_type, model, params, material, printer, batch, notes, design, created_at "
       "FROM specimens WHERE id=?1 AND origin_bench IS NULL",
       {{"local_id", ""},
        {"label", ""},
        {"cell_type", ""},
        {"model", ""},
        {"params", "jsonb"},
        {"material", ""},
        {"printer", ""},
        {"batch", ""},
        {"notes", ""},
        {"design", ""},
        {"created_at", "timestamptz"}},
       "local_id"},
      // Runs fetched from the lab database (`lab fetch`) and their rows are another bench's: never pushed.
      {"runs",
       Key::kId,
       "SELECT id, specimen_id, method, method_params, bench_config, plan, state, error, stop_reason, "
       "checkpoint, calibration_id, source, source_file, created_at, started_at, ended_at, sample_count, "
       "(SELECT global_id FROM specimens WHERE specimens.id = runs.specimen_id) FROM runs WHERE id=?1 AND "
       "origin_bench IS NULL",
       {{"local_id", ""},
        {"specimen_local_id", ""},
        {"method", ""},
        {"method_params", "jsonb"},
        {"bench_config", ""},
        {"plan", "jsonb"},
        {"state", ""},
        {"error", ""},
        {"stop_reason", ""},
        {"checkpoint", "jsonb"},
        {"calibration_local_id", ""},
        {"source", ""},
        {"source_file", "jsonb"},
        {"created_at", "timestamptz"},
        {"started_at", "timestamptz"},
        {"ended_at", "timestamptz"},
        {"sample_count", ""},
        {"specimen_global_id", kSpecimenGlobalId}},
       "local_id"},
      {"results",
       Key::kRunNameSource,
       "SELECT run_id, name, source, value, unit FROM results WHERE run_id=?1 AND name=?2 AND source=?3 "
       "AND NOT EXISTS (SELECT 1 FROM runs WHERE id=?1 AND origin_bench IS NOT NULL)",
       {{"run_local_id", ""}, {"name", ""}, {"source", ""}, {"value", "double precision"}, {"unit", ""}},
       "run_local_id, name, source"},
      {"events",
       Key::kId,
       "SELECT id, run_id, t_s, kind, detail FROM events WHERE id=?1 AND NOT EXISTS (SELECT 1 FROM runs "
       "WHERE runs.id = events.run_id AND origin_bench IS NOT NULL)",
       {{"local_id", ""}, {"run_local_id", ""}, {"t_s", "double precision"}, {"kind", ""}, {"detail", ""}},
       "local_id"},
      {"cycles",
       Key::kRunCycle,
       "SELECT run_id, cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, energy_in_mj, energy_out_mj, "
       "hysteresis_mj, snapped, path_rms_mm, path_max_mm, handle_force_max_n, markers_tracked FROM cycles "
       "WHERE run_id=?1 AND cycle=?2 AND NOT EXISTS (SELECT 1 FROM runs WHERE id=?1 AND origin_bench IS NOT "
       "NULL)",
       {{"run_local_id", ""},
        {"cycle", ""},
        {"t_s", "double precision"},
        {"charge_force_n", "double precision"},
        {"trigger_force_n", "double precision"},
        {"stroke_mm", "double precision"},
        {"energy_in_mj", "double precision"},
        {"energy_out_mj", "double precision"},
        {"hysteresis_mj", "double precision"},
        {"snapped", ""},
        {"path_rms_mm", "double precision"},
        {"path_max_mm", "double precision"},
        {"handle_force_max_n", "double precision"},
        {"markers_tracked", ""}},
       "run_local_id, cycle"},
      {"calibrations",
       Key::kId,
       "SELECT id, cell_type, model, model_version, material, printer, batch, state, params, residual, "
       "residual_start, unit, runs, supersedes, fit, validation, note, created_at FROM calibrations WHERE "
       "id=?1 AND origin_bench IS NULL",
       {{"local_id", ""},
        {"cell_type", ""},
        {"model", ""},
        {"model_version", ""},
        {"material", ""},
        {"printer", ""},
        {"batch", ""},
        {"state", ""},
        {"params", "jsonb"},
        {"residual", "double precision"},
        {"residual_start", "double precision"},
        {"unit", ""},
        {"runs", "jsonb"},
        {"supersedes", ""},
        {"fit", "jsonb"},
        {"validation", "jsonb"},
        {"note", ""},
        {"created_at", "timestamptz"}},
       "local_id"},
  };
  return specs;
}

// INSERT ... ON CONFLICT DO UPDATE for a spec: $1 is the bench, the columns follow.
std::string upsertSql(const TableSpec& t) {
  std::string cols = "bench", values = "$1", updates;
  for (std::size_t i = 0; i < t.columns.size(); ++i) {
    const auto& [name, cast] = t.columns[i];
    cols += std::string(", ") + name;
    const std::string param = "$" + std::to_string(i + 2);
    if (std::string_view(cast) == kSpecimenGlobalId)
      values += ", coalesce(" + param +
                "::bigint, (SELECT global_id FROM specimens WHERE bench = $1 AND "
                "local_id = $3::bigint))";
    else
      values += ", " + param + (*cast ? std::string("::") + cast : "");
    if (!updates.empty()) updates += ", ";
    updates += std::string(name) + " = excluded." + name;
  }
  return std::string("INSERT INTO ") + t.name + " (" + cols + ") VALUES (" + values +
         ") ON CONFLICT (bench, " + t.conflict + ") DO UPDATE SET " + updates;
}

// A column's value as text for libpq, with doubles at full precision; NULL stays NULL.
PgParam columnParam(sqlite3_stmt* st, int i) {
  switch (sqlite3_column_type(st, i)) {
    case SQLITE_NULL: return std::nullopt;
    case SQLITE_INTEGER: return std::to_string(sqlite3_column_int64(st, i));
    case SQLITE_FLOAT: {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.17g", sqlite3_column_double(st, i));
      return std::string(buf);
    }
    default: {
      const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(st, i));
      return std::string(text ? text : "", static_cast<std::size_t>(sqlite3_column_bytes(st, i)));
    }
  }
}

// A bench-side prepared statement (the replicator's own connection; Statement needs the writer's types).
class LocalQuery {
 public:
  LocalQuery(sqlite3* db, const char* sql) {
    if (sqlite3_prepare_v2(db, sql, -1, &st_, nullptr) != SQLITE_OK)
      throw StorageError(std::string("bench database: ") + sqlite3_errmsg(db) + " in: " + sql);
  }
  ~LocalQuery() { sqlite3_finalize(st_); }
  LocalQuery(const LocalQuery&) = delete;
  LocalQuery& operator=(const LocalQuery&) = delete;
  LocalQuery& bind(int i, std::int64_t v) {
    sqlite3_bind_int64(st_, i, v);
    return *this;
  }
  LocalQuery& bind(int i, const std::string& v) {
    sqlite3_bind_text(st_, i, v.c_str(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  bool step() {
    const int rc = sqlite3_step(st_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw StorageError(std::string("bench database: ") + sqlite3_errmsg(sqlite3_db_handle(st_)), rc);
  }
  sqlite3_stmt* get() { return st_; }
  std::int64_t integer(int i) { return sqlite3_column_int64(st_, i); }
  double real(int i) { return sqlite3_column_double(st_, i); }
  bool isNull(int i) { return sqlite3_column_type(st_, i) == SQLITE_NULL; }
  std::string text(int i) {
    const auto* t = reinterpret_cast<const char*>(sqlite3_column_text(st_, i));
    return t ? t : "";
  }

 private:
  sqlite3_stmt* st_ = nullptr;
};

std::string randomHex(int bytes) {
  std::random_device rd;
  std::string out;
  char buf[3];
  for (int i = 0; i < bytes; ++i) {
    std::snprintf(buf, sizeof buf, "%02x", static_cast<unsigned>(rd() & 0xff));
    out += buf;
  }
  return out;
}

// The change log's backfill: every row the lab database mirrors, in an order that puts a specimen before
// its runs and a run before its rows.
constexpr const char* kBackfill = R"SQL(
INSERT INTO lab_changes(tbl, key1) SELECT 'specimens', id FROM specimens ORDER BY id;
INSERT INTO lab_changes(tbl, key1) SELECT 'calibrations', id FROM calibrations ORDER BY id;
INSERT INTO lab_changes(tbl, key1) SELECT 'runs', id FROM runs ORDER BY id;
INSERT INTO lab_changes(tbl, key1, key3, key4) SELECT 'results', run_id, name, source FROM results ORDER BY rowid;
INSERT INTO lab_changes(tbl, key1) SELECT 'events', id FROM events ORDER BY id;
INSERT INTO lab_changes(tbl, key1, key2) SELECT 'cycles', run_id, cycle FROM cycles ORDER BY run_id, cycle;
INSERT OR REPLACE INTO meta(key, value) VALUES('lab_replication', 'on');
)SQL";

constexpr std::size_t kCopyBufferBytes = 256 * 1024;

// COPY's binary format (PostgreSQL documentation, "COPY", "Binary Format"): a signature, then per row a
// field count and per field a length and the value in network byte order, then a trailer of -1.
constexpr char kCopyHeader[] = "PGCOPY\n\377\r\n\0";

template <class T>
void putInt(std::string& out, T value) {
  using U = std::make_unsigned_t<T>;
  const U u = static_cast<U>(value);
  for (int shift = 8 * (static_cast<int>(sizeof(T)) - 1); shift >= 0; shift -= 8)
    out += static_cast<char>((u >> shift) & 0xff);
}

void putDouble(std::string& out, double value) {
  std::uint64_t bits;
  std::memcpy(&bits, &value, sizeof bits);
  putInt<std::uint64_t>(out, bits);
}

bool finalState(const std::string& state) {
  return state == "completed" || state == "aborted" || state == "failed";
}

}  // namespace

Replicator::Replicator(ReplicatorOptions options, Storage& storage)
    : options_(std::move(options)), storage_(storage) {
  auto r = storage_
               .execute(
                   [](sqlite3* db) {
                     std::string instance;
                     {
                       Statement q(db, "SELECT value FROM meta WHERE key='lab_instance'");
                       if (q.step()) instance = q.text(0);
                     }
                     if (instance.empty()) {
                       instance = randomHex(16);
                       Statement ins(db, "INSERT INTO meta(key, value) VALUES('lab_instance', ?)");
                       ins.bind(1, instance);
                       ins.step();
                     }
                     Statement on(db, "SELECT value FROM meta WHERE key='lab_replication'");
                     const bool was_on = on.step() && on.text(0) == "on";
                     if (!was_on) exec(db, kBackfill);
                     return nlohmann::json{{"instance", instance}, {"backfilled", !was_on}};
                   },
                   JobKind::kRequest)
               .get();
  instance_ = r["instance"].get<std::string>();
  if (r["backfilled"].get<bool>())
    spdlog::info("lab: change log turned on; every existing row will be pushed");
  if (sqlite3_open_v2(storage_.path().c_str(), &local_, SQLITE_OPEN_READONLY | SQLITE_OPEN_NOMUTEX,
                      nullptr) != SQLITE_OK) {
    std::string why = sqlite3_errmsg(local_);
    sqlite3_close(local_);
    throw StorageError("lab: cannot open the bench database for reading: " + why);
  }
  sqlite3_busy_timeout(local_, 1000);
  status_ = {{"configured", true},
             {"bench", options_.bench_id},
             {"url", options_.lab.url},
             {"connected", false},
             {"samples", options_.lab.samples == config::LabConfig::Samples::kAll ? "all" : "summary"},
             {"last_error", nullptr},
             {"last_error_at", nullptr},
             {"last_push_at", nullptr},
             {"pushed", nlohmann::json::object()},
             {"pulled", nlohmann::json::object()},
             {"conflicts", nlohmann::json::array()},
             {"lag", nullptr}};
  thread_ = std::thread([this] { loop(); });
}

Replicator::~Replicator() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  pg_.reset();
  sqlite3_close(local_);
}

void Replicator::disableChangeLog(Storage& storage) {
  storage
      .execute(
          [](sqlite3* db) {
            Statement on(db, "SELECT value FROM meta WHERE key='lab_replication'");
            if (on.step() && on.text(0) == "on") {
              exec(db, "DELETE FROM meta WHERE key='lab_replication'; DELETE FROM lab_changes;");
              spdlog::info("lab: no [lab] in the config; the change log is off");
            }
            return nlohmann::json();
          },
          JobKind::kRequest)
      .get();
}

nlohmann::json Replicator::status() const {
  std::lock_guard lock(mutex_);
  return status_;
}

bool Replicator::pushNow(double timeout_s) {
  std::unique_lock lock(mutex_);
  // A pass that began before this call may have missed rows written just before it: wait for the one after.
  const std::uint64_t target = passes_ + 2;
  push_requested_ = true;
  wake_.notify_all();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (true) {
    if (passes_ >= target && last_pass_clean_) return true;
    // Each pass takes the request it started with: ask again until the target pass has run clean (with a
    // long push_interval_s nothing else would start the next one).
    if (!push_requested_) push_requested_ = true, wake_.notify_all();
    if (passed_.wait_until(lock, deadline) == std::cv_status::timeout)
      return passes_ >= target && last_pass_clean_;
  }
}

void Replicator::connect() {
  PgConnectOptions o{options_.lab.url, options_.lab.password_file, options_.lab.connect_timeout_s,
                     options_.lab.statement_timeout_s};
  auto c = std::make_unique<PgConnection>(o);
  const int schema = checkLabSchema(*c);
  {
    PgTransaction tx(*c);
    c->query(
        "INSERT INTO benches(bench, name, instance, schema_version) VALUES($1, $2, $3, $4) "
        "ON CONFLICT (bench) DO NOTHING",
        {options_.bench_id, options_.bench_name, instance_, std::to_string(kSchemaVersion)});
    auto b = c->query("SELECT instance FROM benches WHERE bench = $1 FOR UPDATE", {options_.bench_id});
    if (b.text(0, 0) != instance_)
      throw LabSchemaError("bench id '" + options_.bench_id +
                           "' is already used in the lab database by another bench (another bench database); "
                           "give this bench its own [bench] id");
    c->query("UPDATE benches SET name = $2, schema_version = $3 WHERE bench = $1",
             {options_.bench_id, options_.bench_name, std::to_string(kSchemaVersion)});
    tx.commit();
  }
  auto cur = c->query("SELECT position FROM replication_cursors WHERE bench = $1 AND stream = 'changes'",
                      {options_.bench_id});
  cursor_ = cur.rows() ? cur.integer(0, 0) : 0;
  sample_cursors_.clear();
  auto sc =
      c->query("SELECT run_local_id, last_seq FROM sample_cursors WHERE bench = $1", {options_.bench_id});
  for (int i = 0; i < sc.rows(); ++i) sample_cursors_[sc.integer(i, 0)] = sc.integer(i, 1);
  samples_done_.clear();
  {
    // The lab revision up to which specimens are pulled; without one (a bench database from before lab
    // schema 3), every specimen is looked at once more, which changes nothing that is up to date.
    LocalQuery q(local_, "SELECT value FROM meta WHERE key='lab_pull_specimen_revision'");
    pulled_revision_ = q.step() ? std::stoll(q.text(0)) : 0;
  }
  const int server = c->serverVersion();
  const std::string where = c->describe();
  pg_ = std::move(c);
  spdlog::info("lab: connected to {} (PostgreSQL {}, lab schema {}); bench '{}' resumes after change {}",
               where, server / 10000, schema, options_.bench_id, cursor_);
  std::lock_guard lock(mutex_);
  status_["connected"] = true;
  status_["server_version"] = server;
  status_["lab_schema_version"] = schema;
}

std::size_t Replicator::pushChanges() {
  struct Change {
    std::int64_t id;
    std::string tbl;
    std::int64_t key1, key2;
    std::string key3, key4;
  };
  std::vector<Change> batch;
  {
    LocalQuery q(local_,
                 "SELECT id, tbl, key1, key2, key3, key4 FROM lab_changes WHERE id > ? ORDER BY id LIMIT ?");
    q.bind(1, cursor_).bind(2, static_cast<std::int64_t>(options_.batch_changes));
    while (q.step())
      batch.push_back({q.integer(0), q.text(1), q.integer(2), q.integer(3), q.text(4), q.text(5)});
  }
  if (batch.empty()) return 0;
  static const auto& specs = tableSpecs();
  static std::map<std::string, std::string> upserts = [] {
    std::map<std::string, std::string> m;
    for (const auto& t : tableSpecs()) m[t.name] = upsertSql(t);
    return m;
  }();
  std::map<std::string, std::int64_t> pushed;
  PgTransaction tx(*pg_);
  // The log names a row each time it changed; its current content is what is pushed, once per batch.
  std::set<std::tuple<std::string, std::int64_t, std::int64_t, std::string, std::string>> seen;
  for (auto it = batch.rbegin(); it != batch.rend(); ++it) {
    const Change& ch = *it;
    if (!seen.insert({ch.tbl, ch.key1, ch.key2, ch.key3, ch.key4}).second) continue;
    if (ch.tbl == "samples_discarded") {
      // A resume marked the samples of run key1 from cycle key2 on discarded (Service::queueResume): the same
      // mark on those the lab database holds; the rest go with it when they are pushed.
      pg_->query(
          "UPDATE samples SET discarded = true WHERE bench = $1 AND run_local_id = $2 AND cycle >= $3 "
          "AND NOT discarded",
          {options_.bench_id, std::to_string(ch.key1), std::to_string(ch.key2)});
      ++pushed["samples_discarded"];
      continue;
    }
    const TableSpec* spec = nullptr;
    for (const auto& t : specs)
      if (ch.tbl == t.name) spec = &t;
    if (!spec) continue;  // a table this version does not replicate
    LocalQuery row(local_, spec->select);
    row.bind(1, ch.key1);
    if (spec->key == Key::kRunCycle) row.bind(2, ch.key2);
    if (spec->key == Key::kRunNameSource) row.bind(2, ch.key3).bind(3, ch.key4);
    if (!row.step()) continue;  // gone from the bench database
    std::vector<PgParam> params = {options_.bench_id};
    for (std::size_t i = 0; i < spec->columns.size(); ++i) params.push_back(columnParam(row.get(), int(i)));
    pg_->query(upserts.at(spec->name), params);
    ++pushed[spec->name];
  }
  // A batch is upserted newest first, so a run may have gone before its specimen: link it now.
  if (pushed.count("runs"))
    pg_->query(
        "UPDATE runs r SET specimen_global_id = s.global_id FROM specimens s WHERE r.bench = $1 AND "
        "r.specimen_global_id IS NULL AND s.bench = r.bench AND s.local_id = r.specimen_local_id",
        {options_.bench_id});
  const std::int64_t last = batch.back().id;
  pg_->query(
      "INSERT INTO replication_cursors(bench, stream, position) VALUES($1, 'changes', $2) "
      "ON CONFLICT (bench, stream) DO UPDATE SET position = excluded.position, updated_at = now()",
      {options_.bench_id, std::to_string(last)});
  pg_->query("UPDATE benches SET last_seen = now() WHERE bench = $1", {options_.bench_id});
  tx.commit();
  cursor_ = last;
  std::lock_guard lock(mutex_);
  for (const auto& [table, n] : pushed) {
    auto& p = status_["pushed"][table];
    p = (p.is_null() ? 0 : p.get<std::int64_t>()) + n;
  }
  status_["last_push_at"] = nowIso();
  return batch.size();
}

std::size_t Replicator::pushSamples() {
  if (options_.lab.samples != config::LabConfig::Samples::kAll) return 0;
  std::vector<std::pair<std::int64_t, std::string>> runs;
  {
    LocalQuery q(local_, "SELECT id, state FROM runs WHERE origin_bench IS NULL ORDER BY id");
    while (q.step())
      if (!samples_done_.count(q.integer(0))) runs.push_back({q.integer(0), q.text(1)});
  }
  std::size_t total = 0;
  for (const auto& [run, state] : runs) {
    const auto found = sample_cursors_.find(run);
    const std::int64_t after = found == sample_cursors_.end() ? -1 : found->second;
    // Rows are encoded into a small buffer that goes to the server whenever it fills, inside the
    // transaction that then moves the run's cursor: the server parses while the next rows are read.
    std::int64_t last = after, rows = 0;
    std::unique_ptr<PgTransaction> tx;
    std::string data;
    data.reserve(kCopyBufferBytes + 256);
    {
      LocalQuery q(
          local_,
          "SELECT seq, t_s, position_mm, force_n, deflection_mm, cycle, phase, discarded FROM samples "
          "WHERE run_id=? AND seq>? ORDER BY seq LIMIT ?");
      q.bind(1, run).bind(2, after).bind(3, static_cast<std::int64_t>(options_.batch_samples));
      // Binary COPY: numbers go as their bytes, which the server stores without parsing text.
      std::string prefix;
      putInt<std::int16_t>(prefix, 10);  // fields per row
      putInt<std::int32_t>(prefix, static_cast<std::int32_t>(options_.bench_id.size()));
      prefix += options_.bench_id;
      putInt<std::int32_t>(prefix, 8);
      putInt<std::int64_t>(prefix, run);
      while (q.step()) {
        if (!tx) {
          tx = std::make_unique<PgTransaction>(*pg_);
          pg_->beginCopy(
              "COPY samples (bench, run_local_id, seq, t_s, position_mm, force_n, deflection_mm, cycle, "
              "phase, discarded) FROM STDIN (FORMAT binary)");
          data.append(kCopyHeader, sizeof kCopyHeader - 1);
          putInt<std::int32_t>(data, 0);  // flags
          putInt<std::int32_t>(data, 0);  // header extension length
        }
        last = q.integer(0);
        data += prefix;
        putInt<std::int32_t>(data, 8);
        putInt<std::int64_t>(data, last);
        for (int col = 1; col <= 4; ++col) {
          putInt<std::int32_t>(data, 8);
          putDouble(data, q.real(col));
        }
        putInt<std::int32_t>(data, 4);
        putInt<std::int32_t>(data, static_cast<std::int32_t>(q.integer(5)));
        putInt<std::int32_t>(data, 2);
        putInt<std::int16_t>(data, static_cast<std::int16_t>(q.integer(6)));
        putInt<std::int32_t>(data, 1);
        data += q.integer(7) ? '\1' : '\0';
        ++rows;
        if (data.size() >= kCopyBufferBytes) {
          pg_->putCopy(data.data(), data.size());
          data.clear();
        }
      }
    }
    if (rows == 0) {
      // Nothing new: a run that has ended has all its samples (they are committed before its final state).
      if (finalState(state)) samples_done_.insert(run);
      continue;
    }
    putInt<std::int16_t>(data, -1);  // the binary format's trailer
    pg_->putCopy(data.data(), data.size());
    pg_->endCopy();
    pg_->query(
        "INSERT INTO sample_cursors(bench, run_local_id, last_seq) VALUES($1, $2, $3) "
        "ON CONFLICT (bench, run_local_id) DO UPDATE SET last_seq = excluded.last_seq, updated_at = now()",
        {options_.bench_id, std::to_string(run), std::to_string(last)});
    tx->commit();
    sample_cursors_[run] = last;
    total += static_cast<std::size_t>(rows);
    std::lock_guard lock(mutex_);
    auto& p = status_["pushed"]["samples"];
    p = (p.is_null() ? 0 : p.get<std::int64_t>()) + rows;
    status_["last_push_at"] = nowIso();
    if (total >= options_.batch_samples) break;  // one batch per pass: the change log is not kept waiting
  }
  return total;
}

namespace {

// The columns of a lab specimen row as LabSpecimen reads them (rowSpecimen).
constexpr const char* kLabSpecimenColumns =
    "global_id, bench, local_id, label, cell_type, model, params::text, material, printer, batch, notes, "
    "design, "
    "to_char(created_at AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"'), revision";

LabSpecimen rowSpecimen(const PgResult& r, int i) {
  LabSpecimen s;
  s.global_id = r.integer(i, 0);
  s.bench = r.text(i, 1);
  s.local_id = r.integer(i, 2);
  s.label = r.text(i, 3);
  s.cell_type = r.text(i, 4);
  s.model = r.text(i, 5);
  s.params = r.text(i, 6);
  s.material = r.text(i, 7);
  s.printer = r.text(i, 8);
  s.batch = r.text(i, 9);
  s.notes = r.text(i, 10);
  if (!r.isNull(i, 11)) s.design = r.text(i, 11);
  s.created_at = r.text(i, 12);
  s.revision = r.integer(i, 13);
  return s;
}

}  // namespace

void Replicator::applySpecimens(const std::vector<LabSpecimen>& rows, std::int64_t cursor) {
  // The lab-wide ids of this bench's own specimens under these labels, for the conflict messages.
  std::map<std::string, std::int64_t> own;
  {
    std::string labels = "{";
    for (const auto& s : rows) {
      labels += (labels.size() > 1 ? "," : "") + std::string("\"");
      for (char ch : s.label) {
        if (ch == '"' || ch == '\\') labels += '\\';
        labels += ch;
      }
      labels += '"';
    }
    labels += "}";
    auto g = pg_->query("SELECT label, global_id FROM specimens WHERE bench = $1 AND label = ANY($2::text[])",
                        {options_.bench_id, labels});
    for (int i = 0; i < g.rows(); ++i) own[g.text(i, 0)] = g.integer(i, 1);
  }
  // Written with the cursor in one local transaction: a revision is applied once, even across a crash.
  const std::string bench_id = options_.bench_id;
  PullOutcome done;
  storage_
      .execute(
          [&](sqlite3* db) {
            done = applyLabSpecimens(db, rows, bench_id, own);
            if (cursor > 0) {
              Statement cur(
                  db, "INSERT OR REPLACE INTO meta(key, value) VALUES('lab_pull_specimen_revision', ?)");
              cur.bind(1, std::to_string(cursor));
              cur.step();
            }
            return nlohmann::json();
          },
          JobKind::kRequest)
      .get();
  if (cursor > 0) pulled_revision_ = cursor;
  for (const auto& c : done.conflicts) spdlog::warn("lab: {}", c["message"].get<std::string>());
  for (const auto& c : done.cleared) spdlog::info("lab: {}", c["message"].get<std::string>());
  if (done.updated > 0) spdlog::info("lab: {} pulled specimens updated to their origin's edit", done.updated);
  std::lock_guard lock(mutex_);
  auto& p = status_["pulled"]["specimens"];
  p = (p.is_null() ? 0 : p.get<std::int64_t>()) + done.inserted;
  auto& u = status_["pulled"]["specimen_updates"];
  u = (u.is_null() ? 0 : u.get<std::int64_t>()) + done.updated;
}

std::size_t Replicator::pullSpecimens() {
  // Every specimen of another bench inserted or changed since the last pull, in revision order.
  auto r = pg_->query(
      std::string("SELECT ") + kLabSpecimenColumns +
          " FROM specimens WHERE bench <> $1 AND revision > $2 ORDER BY revision LIMIT $3",
      {options_.bench_id, std::to_string(pulled_revision_), std::to_string(options_.batch_changes)});
  if (r.rows() == 0) return 0;
  std::vector<LabSpecimen> rows;
  for (int i = 0; i < r.rows(); ++i) rows.push_back(rowSpecimen(r, i));
  applySpecimens(rows, rows.back().revision);
  return rows.size();
}

void Replicator::recheckConflicts() {
  // A recorded conflict ends when this bench no longer has the label under another specimen (it was
  // relabelled here, or its copy followed a relabel on its own bench): the other specimen is pulled then.
  std::string ids;
  {
    LocalQuery q(local_, "SELECT other_global_id FROM lab_conflicts ORDER BY other_global_id");
    while (q.step()) ids += (ids.empty() ? "" : ",") + std::to_string(q.integer(0));
  }
  if (ids.empty()) return;
  auto r = pg_->query(std::string("SELECT ") + kLabSpecimenColumns +
                          " FROM specimens WHERE global_id = ANY($1::bigint[]) ORDER BY revision",
                      {"{" + ids + "}"});
  std::vector<LabSpecimen> rows;
  for (int i = 0; i < r.rows(); ++i) rows.push_back(rowSpecimen(r, i));
  applySpecimens(rows, 0);
}

std::size_t Replicator::pullCalibrations() {
  // Every calibration that is or was lab-wide: few rows, compared with the local copies each pass.
  auto r = pg_->query(
      "SELECT global_id, bench, local_id, cell_type, model, model_version, material, printer, batch, "
      "lab_state, "
      "params::text, residual, residual_start, unit, note, "
      "to_char(created_at AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"') FROM calibrations "
      "WHERE lab_state IS NOT NULL AND cell_type <> 'rigid_stop' ORDER BY global_id");
  nlohmann::json changes = nlohmann::json::array();
  for (int i = 0; i < r.rows(); ++i) {
    const bool own = r.text(i, 1) == options_.bench_id;
    LocalQuery q(local_,
                 own ? "SELECT coalesce(lab_state, '') FROM calibrations WHERE id=? AND origin_bench IS NULL"
                     : "SELECT coalesce(lab_state, '') FROM calibrations WHERE origin_local_id=? AND "
                       "origin_bench=?");
    q.bind(1, r.integer(i, 2));
    if (!own) q.bind(2, r.text(i, 1));
    const bool found = q.step();
    if (found && q.text(0) == r.text(i, 9)) continue;
    if (!found && own) continue;  // not in this bench's database (a bench database replaced under its id)
    auto opt = [&](int col) { return r.isNull(i, col) ? nlohmann::json() : nlohmann::json(r.real(i, col)); };
    changes.push_back({{"insert", !found},
                       {"own", own},
                       {"global_id", r.integer(i, 0)},
                       {"bench", r.text(i, 1)},
                       {"local_id", r.integer(i, 2)},
                       {"cell_type", r.text(i, 3)},
                       {"model", r.text(i, 4)},
                       {"model_version", r.integer(i, 5)},
                       {"material", r.text(i, 6)},
                       {"printer", r.text(i, 7)},
                       {"batch", r.text(i, 8)},
                       {"lab_state", r.text(i, 9)},
                       {"params", r.text(i, 10)},
                       {"residual", opt(11)},
                       {"residual_start", opt(12)},
                       {"unit", r.text(i, 13)},
                       {"note", r.text(i, 14)},
                       {"created_at", r.text(i, 15)}});
  }
  if (changes.empty()) return 0;
  storage_
      .execute(
          [&changes](sqlite3* db) {
            for (const auto& c : changes) {
              if (c["own"].get<bool>()) {
                Statement u(db, "UPDATE calibrations SET lab_state=? WHERE id=? AND origin_bench IS NULL");
                u.bind(1, c["lab_state"].get<std::string>()).bind(2, c["local_id"].get<std::int64_t>());
                u.step();
              } else if (!c["insert"].get<bool>()) {
                Statement u(db,
                            "UPDATE calibrations SET lab_state=? WHERE origin_bench=? AND origin_local_id=?");
                u.bind(1, c["lab_state"].get<std::string>()).bind(2, c["bench"].get<std::string>());
                u.bind(3, c["local_id"].get<std::int64_t>());
                u.step();
              } else {
                // A local copy, inactive on this bench (it applies through lab_state): its runs and fit
                // name the other bench's runs and stay there.
                Statement ins(
                    db,
                    "INSERT INTO calibrations(cell_type, model, model_version, material, printer, batch, "
                    "state, params, residual, residual_start, unit, runs, fit, note, created_at, "
                    "origin_bench, origin_local_id, origin_global_id, lab_state) "
                    "VALUES(?,?,?,?,?,?,'inactive',?,?,?,?,'[]','{}',?,?,?,?,?,?)");
                ins.bind(1, c["cell_type"].get<std::string>()).bind(2, c["model"].get<std::string>());
                ins.bind(3, c["model_version"].get<std::int64_t>()).bind(4, c["material"].get<std::string>());
                ins.bind(5, c["printer"].get<std::string>()).bind(6, c["batch"].get<std::string>());
                ins.bind(7, c["params"].get<std::string>());
                if (c["residual"].is_null())
                  ins.bindNull(8);
                else
                  ins.bind(8, c["residual"].get<double>());
                if (c["residual_start"].is_null())
                  ins.bindNull(9);
                else
                  ins.bind(9, c["residual_start"].get<double>());
                ins.bind(10, c["unit"].get<std::string>());
                ins.bind(
                    11,
                    "lab calibration " + c["global_id"].dump() + ": calibration " + c["local_id"].dump() +
                        " of bench '" + c["bench"].get<std::string>() + "'" +
                        (c["note"].get<std::string>().empty() ? "" : "; " + c["note"].get<std::string>()));
                ins.bind(12, c["created_at"].get<std::string>()).bind(13, c["bench"].get<std::string>());
                ins.bind(14, c["local_id"].get<std::int64_t>()).bind(15, c["global_id"].get<std::int64_t>());
                ins.bind(16, c["lab_state"].get<std::string>());
                ins.step();
              }
            }
            return nlohmann::json();
          },
          JobKind::kRequest)
      .get();
  for (const auto& c : changes)
    spdlog::info("lab: calibration {} of bench '{}' (lab id {}) is {} lab-wide", c["local_id"].dump(),
                 c["bench"].get<std::string>(), c["global_id"].dump(), c["lab_state"].get<std::string>());
  std::lock_guard lock(mutex_);
  auto& p = status_["pulled"]["calibrations"];
  p = (p.is_null() ? 0 : p.get<std::int64_t>()) + static_cast<std::int64_t>(changes.size());
  return changes.size();
}

void Replicator::measureLag() {
  nlohmann::json tables = nlohmann::json::object();
  std::int64_t rows = 0;
  double seconds = 0;
  {
    LocalQuery q(local_,
                 "SELECT tbl, count(*), (julianday('now') - min(at)) * 86400.0 FROM lab_changes WHERE id > ? "
                 "GROUP BY tbl");
    q.bind(1, cursor_);
    while (q.step()) {
      tables[q.text(0)] = {{"rows", q.integer(1)}, {"seconds", q.real(2)}};
      rows += q.integer(1);
      seconds = std::max(seconds, q.real(2));
    }
  }
  std::int64_t sample_rows = 0;
  double sample_seconds = 0;
  if (options_.lab.samples == config::LabConfig::Samples::kAll) {
    LocalQuery runs(local_, "SELECT id FROM runs WHERE origin_bench IS NULL ORDER BY id");
    std::vector<std::int64_t> ids;
    while (runs.step())
      if (!samples_done_.count(runs.integer(0))) ids.push_back(runs.integer(0));
    for (auto run : ids) {
      const auto found = sample_cursors_.find(run);
      const std::int64_t after = found == sample_cursors_.end() ? -1 : found->second;
      LocalQuery q(local_, "SELECT count(*), max(t_s) - min(t_s) FROM samples WHERE run_id=? AND seq>?");
      q.bind(1, run).bind(2, after);
      if (q.step()) {
        sample_rows += q.integer(0);
        if (!q.isNull(1)) sample_seconds = std::max(sample_seconds, q.real(1));
      }
    }
  }
  nlohmann::json conflicts = nlohmann::json::array();
  {
    LocalQuery q(local_,
                 "SELECT label, specimen_id, other_bench, other_local_id, other_global_id, detected_at FROM "
                 "lab_conflicts ORDER BY label, other_global_id");
    while (q.step())
      conflicts.push_back({{"label", q.text(0)},
                           {"specimen", q.integer(1)},
                           {"other_bench", q.text(2)},
                           {"other_local_id", q.integer(3)},
                           {"other_global_id", q.integer(4)},
                           {"detected_at", q.text(5)}});
  }
  std::lock_guard lock(mutex_);
  status_["conflicts"] = std::move(conflicts);
  status_["lag"] = {{"rows", rows},
                    {"seconds", seconds},
                    {"tables", tables},
                    {"samples", {{"rows", sample_rows}, {"seconds", sample_seconds}}}};
  last_pass_clean_ = rows == 0 && sample_rows == 0;
}

void Replicator::pruneLog() {
  // Through the writer, as a request: deleting what the lab database has confirmed never waits on the
  // network, and a faulted storage just keeps the log for later.
  if (cursor_ - pruned_ < 1000) return;
  const std::int64_t upto = cursor_;
  try {
    storage_.execute(
        [upto](sqlite3* db) {
          Statement d(db, "DELETE FROM lab_changes WHERE id <= ?");
          d.bind(1, upto);
          d.step();
          return nlohmann::json();
        },
        JobKind::kRequest);
    pruned_ = upto;
  } catch (const std::exception& e) {
    spdlog::warn("lab: cannot prune the change log yet: {}", e.what());
  }
}

void Replicator::loop() {
  double pause_s = 0;  // after a failure: 0.25 s, doubling to 5 s
  while (true) {
    {
      std::unique_lock lock(mutex_);
      const double wait_s = pause_s > 0 ? pause_s : options_.lab.push_interval_s;
      // After a failure the pause is kept even when a push is asked for: a server that is down is not
      // hammered.
      wake_.wait_for(lock, std::chrono::duration<double>(wait_s),
                     [this, pause_s] { return stopping_ || (push_requested_ && pause_s == 0); });
      if (stopping_) return;
      push_requested_ = false;
    }
    bool ok = true;
    try {
      if (!pg_ || !pg_->ok()) {
        pg_.reset();
        connect();
      }
      // Drain: batches until the log is empty, looking up between them whether to stop.
      while (true) {
        const std::size_t n = pushChanges() + pushSamples();
        {
          std::lock_guard lock(mutex_);
          if (stopping_) break;
        }
        if (n == 0) break;
      }
      // Then what other benches share: new specimens, and the lab-wide calibrations' states.
      while (pullSpecimens() > 0) {
        std::lock_guard lock(mutex_);
        if (stopping_) break;
      }
      recheckConflicts();
      pullCalibrations();
      measureLag();
      pruneLog();
      pause_s = 0;
    } catch (const std::exception& e) {
      ok = false;
      // A fresh connection for the next attempt: one that failed mid-COPY is in no state to go on.
      pg_.reset();
      pause_s = pause_s == 0 ? 0.25 : std::min(5.0, pause_s * 2);
      spdlog::warn("lab: push failed (retrying in {:.2f} s): {}", pause_s, e.what());
      std::lock_guard lock(mutex_);
      status_["last_error"] = e.what();
      status_["last_error_at"] = nowIso();
      status_["connected"] = false;
      last_pass_clean_ = false;
    }
    try {
      if (!ok) measureLag();
    } catch (const std::exception&) {
      // The bench database is busy: the figures of the last pass stay.
    }
    {
      std::lock_guard lock(mutex_);
      if (!ok) last_pass_clean_ = false;
      ++passes_;
    }
    passed_.notify_all();
  }
}

}  // namespace metabench::daemon::lab
