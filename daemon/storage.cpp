// SQLite storage: schema, writer thread, batched sample inserts, crash recovery.
#include "daemon/storage.h"

#include <sqlite3.h>

#include <chrono>
#include <cstring>
#include <fstream>

#include <spdlog/spdlog.h>

#include "daemon/schema.sql.h"

namespace metabench::daemon {

namespace {

sqlite3* openDb(const std::string& path, bool create) {
  sqlite3* db = nullptr;
  int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX | (create ? SQLITE_OPEN_CREATE : 0);
  int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    sqlite3_close(db);
    throw StorageError("cannot open database '" + path + "': " + msg);
  }
  sqlite3_busy_timeout(db, 5000);
  return db;
}

// Refuses a file that is not a metabench database, before anything writes to it: an existing non-empty file
// must be SQLite, and a SQLite file with tables must have metabench's meta table with a schema version.
void checkDatabaseIsOurs(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return;  // absent: created fresh
  char header[16] = {};
  in.read(header, sizeof header);
  if (in.gcount() == 0) return;  // empty file: SQLite treats it as a new database
  if (in.gcount() < 16 || std::memcmp(header, "SQLite format 3", 16) != 0) {
    throw StorageError("'" + path +
                       "' is not a SQLite database (not a metabench database); refusing to touch it. " +
                       "Give --db a new file or an existing metabench database");
  }
  in.close();
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : "cannot open";
    sqlite3_close(db);
    throw StorageError("cannot open database '" + path + "': " + msg);
  }
  std::string problem;
  sqlite3_stmt* st = nullptr;
  int tables = -1;
  if (sqlite3_prepare_v2(db, "SELECT count(*), sum(name='meta') FROM sqlite_master WHERE type='table'", -1,
                         &st, nullptr) == SQLITE_OK &&
      sqlite3_step(st) == SQLITE_ROW) {
    tables = sqlite3_column_int(st, 0);
    bool has_meta = sqlite3_column_int(st, 1) > 0;
    if (tables > 0 && !has_meta) problem = "it has tables but no metabench 'meta' table";
  } else {
    problem = std::string("it cannot be read: ") + sqlite3_errmsg(db);
  }
  sqlite3_finalize(st);
  if (problem.empty() && tables > 0) {
    st = nullptr;
    if (sqlite3_prepare_v2(db, "SELECT value FROM meta WHERE key='schema_version'", -1, &st, nullptr) !=
            SQLITE_OK ||
        sqlite3_step(st) != SQLITE_ROW)
      problem = "its 'meta' table has no metabench schema_version";
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  if (!problem.empty()) {
    throw StorageError("'" + path + "' is not a metabench database (" + problem +
                       "); refusing to touch it. Give --db a new file or an existing metabench database");
  }
}

}  // namespace

const char* phaseName(Phase phase) {
  switch (phase) {
    case Phase::kSetup: return "setup";
    case Phase::kApproach: return "approach";
    case Phase::kPush: return "push";
    case Phase::kReturn: return "return";
    case Phase::kRetract: return "retract";
    case Phase::kHold: return "hold";
    case Phase::kCycle: return "cycle";
  }
  return "unknown";
}

void exec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    throw StorageError("SQL error: " + msg);
  }
}

Statement::Statement(sqlite3* db, const char* sql) : db_(db) {
  if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
    throw StorageError(std::string("cannot prepare statement: ") + sqlite3_errmsg(db));
  }
}

Statement::~Statement() {
  sqlite3_finalize(stmt_);
}

Statement& Statement::bind(int index, std::int64_t value) {
  sqlite3_bind_int64(stmt_, index, value);
  return *this;
}
Statement& Statement::bind(int index, double value) {
  sqlite3_bind_double(stmt_, index, value);
  return *this;
}
Statement& Statement::bind(int index, const std::string& value) {
  sqlite3_bind_text(stmt_, index, value.data(), static_cast<int>(value.size()), SQLITE_TRANSIENT);
  return *this;
}
Statement& Statement::bindNull(int index) {
  sqlite3_bind_null(stmt_, index);
  return *this;
}

bool Statement::step() {
  int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  throw StorageError(std::string("SQL step failed: ") + sqlite3_errmsg(db_));
}

void Statement::reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

std::int64_t Statement::integer(int column) const {
  return sqlite3_column_int64(stmt_, column);
}
double Statement::real(int column) const {
  return sqlite3_column_double(stmt_, column);
}
std::string Statement::text(int column) const {
  auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, column));
  return p ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, column))) : std::string();
}
bool Statement::isNull(int column) const {
  return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
}

Storage::Storage(const std::string& path, StorageOptions options) : path_(path), options_(options) {
  checkDatabaseIsOurs(path);
  writer_ = openDb(path, true);
  try {
    exec(writer_, "PRAGMA journal_mode=WAL");
    exec(writer_, options_.synchronous_full ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL");
    exec(writer_, "PRAGMA foreign_keys=ON");
    {
      Statement check(writer_, "SELECT count(*) FROM sqlite_master WHERE type='table' AND name='meta'");
      check.step();
      if (check.integer(0) == 1) {
        Statement version(writer_, "SELECT value FROM meta WHERE key='schema_version'");
        if (version.step()) {
          int v = std::stoi(version.text(0));
          if (v > kSchemaVersion) {
            throw StorageError("database '" + path + "' has schema version " + std::to_string(v) +
                               ", newer than this metabench (" + std::to_string(kSchemaVersion) + ")");
          }
        }
      }
    }
    exec(writer_, "BEGIN IMMEDIATE");
    exec(writer_, kSchemaV1);
    exec(writer_, ("INSERT OR REPLACE INTO meta(key, value) VALUES('schema_version', '" +
                   std::to_string(kSchemaVersion) + "')")
                      .c_str());
    {
      Statement find(writer_, "SELECT id FROM runs WHERE state IN ('running', 'queued') ORDER BY id");
      while (find.step()) recovered_.push_back(find.integer(0));
      exec(writer_,
           "UPDATE runs SET state='interrupted', error=CASE WHEN state='running' THEN "
           "'the daemon stopped while the run was in progress' ELSE 'the daemon stopped before the run "
           "started' "
           "END, ended_at=strftime('%Y-%m-%dT%H:%M:%fZ','now'), "
           "sample_count=(SELECT count(*) FROM samples WHERE samples.run_id=runs.id) "
           "WHERE state IN ('running', 'queued')");
    }
    exec(writer_, "COMMIT");
    reader_ = openDb(path, false);
    exec(reader_, "PRAGMA foreign_keys=ON");
  } catch (...) {
    sqlite3_close(writer_);
    sqlite3_close(reader_);
    throw;
  }
  writer_thread_ = std::thread([this] { writerLoop(); });
}

Storage::~Storage() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (writer_thread_.joinable()) writer_thread_.join();
  sqlite3_close(reader_);
  sqlite3_close(writer_);
}

void Storage::submitSamples(const SampleRecord* rows, std::size_t count) {
  bool wake;
  {
    std::lock_guard lock(mutex_);
    pending_.insert(pending_.end(), rows, rows + count);
    ++submitted_seq_;
    wake = pending_.size() >= options_.batch_rows;
  }
  if (wake) wake_.notify_one();
}

std::future<nlohmann::json> Storage::execute(std::function<nlohmann::json(sqlite3*)> work) {
  std::promise<nlohmann::json> promise;
  auto future = promise.get_future();
  {
    std::lock_guard lock(mutex_);
    if (stopping_) {
      promise.set_exception(std::make_exception_ptr(StorageError("storage is shutting down")));
      return future;
    }
    jobs_.emplace_back(std::move(work), std::move(promise));
    ++submitted_seq_;
  }
  wake_.notify_one();
  return future;
}

void Storage::flush() {
  std::unique_lock lock(mutex_);
  std::uint64_t target = submitted_seq_;
  wake_.notify_one();
  drained_.wait(lock, [&] { return committed_seq_ >= target || stopping_; });
}

StorageStats Storage::stats() const {
  std::lock_guard lock(mutex_);
  StorageStats s = stats_;
  s.pending = pending_.size();
  return s;
}

void Storage::writeSamples(std::vector<SampleRecord>& rows) {
  if (rows.empty()) return;
  static constexpr const char* kInsert =
      "INSERT INTO samples(run_id, seq, t_s, position_mm, force_n, deflection_mm, cycle, phase) "
      "VALUES(?,?,?,?,?,?,?,?)";
  Statement insert(writer_, kInsert);
  for (const auto& r : rows) {
    insert.bind(1, r.run_id)
        .bind(2, r.seq)
        .bind(3, r.t_s)
        .bind(4, r.position_mm)
        .bind(5, r.force_n)
        .bind(6, r.deflection_mm)
        .bind(7, static_cast<std::int64_t>(r.cycle))
        .bind(8, static_cast<std::int64_t>(r.phase));
    insert.step();
    insert.reset();
  }
}

void Storage::writerLoop() {
  std::vector<SampleRecord> rows;
  rows.reserve(options_.batch_rows);
  std::vector<std::pair<std::function<nlohmann::json(sqlite3*)>, std::promise<nlohmann::json>>> jobs;
  auto interval = std::chrono::duration<double>(options_.flush_interval_s);
  for (;;) {
    std::uint64_t seq;
    bool stop;
    {
      std::unique_lock lock(mutex_);
      wake_.wait_for(lock, interval, [&] {
        return stopping_ || !jobs_.empty() || pending_.size() >= options_.batch_rows ||
               committed_seq_ < submitted_seq_;
      });
      rows.swap(pending_);
      jobs.swap(jobs_);
      seq = submitted_seq_;
      stop = stopping_;
    }
    if (!rows.empty() || !jobs.empty()) {
      // Samples first, then jobs: a job (e.g. "run completed") sees every sample submitted before it.
      try {
        exec(writer_, "BEGIN IMMEDIATE");
        writeSamples(rows);
        exec(writer_, "COMMIT");
      } catch (const std::exception& e) {
        sqlite3_exec(writer_, "ROLLBACK", nullptr, nullptr, nullptr);
        spdlog::error("storage: {} samples could not be written: {}", rows.size(), e.what());
      }
      for (auto& [work, promise] : jobs) {
        try {
          exec(writer_, "BEGIN IMMEDIATE");
          nlohmann::json out = work(writer_);
          exec(writer_, "COMMIT");
          promise.set_value(std::move(out));
        } catch (...) {
          sqlite3_exec(writer_, "ROLLBACK", nullptr, nullptr, nullptr);
          promise.set_exception(std::current_exception());
        }
      }
    }
    {
      std::lock_guard lock(mutex_);
      stats_.samples_written += rows.size();
      if (!rows.empty()) ++stats_.transactions;
      committed_seq_ = seq;
    }
    drained_.notify_all();
    rows.clear();
    jobs.clear();
    if (stop) {
      std::lock_guard lock(mutex_);
      if (pending_.empty() && jobs_.empty()) break;
    }
  }
}

}  // namespace metabench::daemon
