// SQLite storage: schema, writer thread, batched sample inserts, crash recovery.
#include "daemon/storage.h"

#include <sqlite3.h>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>

#include <spdlog/spdlog.h>

#include "daemon/run_state.h"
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

// One daemon per database: an exclusive lock on PATH.lock for the daemon's lifetime, holding its pid. The
// database itself stays open to everyone else (users query it directly).
int lockDatabase(const std::string& path) {
  std::string lock_path = path + ".lock";
  int fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) {
    throw StorageError("cannot open lock file '" + lock_path + "': " + std::strerror(errno));
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    int err = errno;
    char buf[32] = {0};
    ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
    std::string holder = n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string("?");
    while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
    ::close(fd);
    if (err == EWOULDBLOCK) {
      throw DatabaseInUse("database '" + path + "' is in use by another metabenchd (pid " + holder +
                          ", lock " + lock_path + "); stop it first or use another --db");
    }
    throw StorageError("cannot lock '" + lock_path + "': " + std::strerror(err));
  }
  std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, pid.data(), pid.size(), 0) < 0) {
    // The lock holds regardless; the pid is only for the message above.
  }
  return fd;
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

bool StorageError::environmental() const {
  switch (code_) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_FULL:
    case SQLITE_IOERR:
    case SQLITE_READONLY:
    case SQLITE_CANTOPEN:
    case SQLITE_PROTOCOL:
    case SQLITE_NOMEM: return true;
    default: return false;
  }
}

void exec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  int rc = sqlite3_exec(db, sql, nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string msg = err ? err : sqlite3_errstr(rc);
    sqlite3_free(err);
    throw StorageError("SQL error: " + msg, rc & 0xff);
  }
}

Statement::Statement(sqlite3* db, const char* sql) : db_(db) {
  int rc = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr);
  if (rc != SQLITE_OK) {
    throw StorageError(std::string("cannot prepare statement: ") + sqlite3_errmsg(db), rc & 0xff);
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
  throw StorageError(std::string("SQL step failed: ") + sqlite3_errmsg(db_), rc & 0xff);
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
  lock_fd_ = lockDatabase(path);
  try {
    checkDatabaseIsOurs(path);
    writer_ = openDb(path, true);
  } catch (...) {
    ::close(lock_fd_);
    throw;
  }
  try {
    exec(writer_, "PRAGMA journal_mode=WAL");
    exec(writer_, options_.synchronous_full ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL");
    exec(writer_, "PRAGMA foreign_keys=ON");
    int from_version = 0;  // 0: a new database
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
          from_version = v;
        }
      }
    }
    exec(writer_, "BEGIN IMMEDIATE");
    exec(writer_, kSchemaV1);  // CREATE ... IF NOT EXISTS: leaves an existing database as it is
    for (const auto& m : kMigrations) {
      if (m.to_version <= from_version) continue;
      exec(writer_, m.sql);
      if (from_version > 0) spdlog::info("database '{}': schema migrated to version {}", path, m.to_version);
    }
    exec(writer_, ("INSERT OR REPLACE INTO meta(key, value) VALUES('schema_version', '" +
                   std::to_string(kSchemaVersion) + "')")
                      .c_str());
    {
      // A run that was running when the daemon died is interrupted, through the transition table; queued
      // runs stay queued (the service re-plans and queues them again).
      Statement find(writer_, "SELECT id, state FROM runs WHERE state='running' ORDER BY id");
      Statement mark(writer_,
                     "UPDATE runs SET state=?, error='the daemon stopped while the run was in progress' || "
                     "coalesce((SELECT ' (last completed cycle ' || max(cycle) || ')' FROM cycles WHERE "
                     "cycles.run_id=runs.id), ''), "
                     "ended_at=strftime('%Y-%m-%dT%H:%M:%fZ','now'), "
                     "sample_count=(SELECT count(*) FROM samples WHERE samples.run_id=runs.id) WHERE id=?");
      while (find.step()) {
        auto from = parseRunState(find.text(1));
        auto to = from ? nextRunState(*from, RunEvent::kRecover) : std::nullopt;
        if (!to) continue;
        mark.bind(1, std::string(runStateName(*to))).bind(2, find.integer(0));
        mark.step();
        mark.reset();
        recovered_.push_back(find.integer(0));
      }
    }
    exec(writer_, "COMMIT");
    reader_ = openDb(path, false);
    exec(reader_, "PRAGMA foreign_keys=ON");
  } catch (...) {
    sqlite3_close(writer_);
    sqlite3_close(reader_);
    ::close(lock_fd_);
    throw;
  }
  // From here on the writer waits only briefly for a lock another connection holds: a longer wait is a
  // storage fault to retry, not a stall of the run.
  sqlite3_busy_timeout(writer_, options_.busy_timeout_ms);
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
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the lock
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

void Storage::submitCycle(const CycleRecord& cycle) {
  {
    std::lock_guard lock(mutex_);
    pending_cycles_.push_back(cycle);
    ++submitted_seq_;
  }
}

std::future<nlohmann::json> Storage::execute(std::function<nlohmann::json(sqlite3*)> work, JobKind kind) {
  std::promise<nlohmann::json> promise;
  auto future = promise.get_future();
  {
    std::lock_guard lock(mutex_);
    if (stopping_) {
      promise.set_exception(std::make_exception_ptr(StorageError("storage is shutting down")));
      return future;
    }
    if (kind == JobKind::kRequest && faulted_) {
      // A user's request is answered now rather than held until the disk is back.
      promise.set_exception(
          std::make_exception_ptr(StorageError("storage is failing: " + fault_, SQLITE_IOERR)));
      return future;
    }
    jobs_.push_back(Job{std::move(work), std::move(promise), kind});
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

bool Storage::flush(double timeout_s) {
  std::unique_lock lock(mutex_);
  std::uint64_t target = submitted_seq_;
  wake_.notify_one();
  return drained_.wait_for(lock, std::chrono::duration<double>(timeout_s),
                           [&] { return committed_seq_ >= target; });
}

bool Storage::abandonIfFaulted() {
  {
    std::lock_guard lock(mutex_);
    if (!faulted_) return false;
    stopping_ = true;
  }
  wake_.notify_all();
  return true;
}

StorageStats Storage::stats() const {
  std::lock_guard lock(mutex_);
  StorageStats s = stats_;
  s.pending = pending_.size() + pending_cycles_.size() + retained_rows_;
  s.fault = fault_;
  return s;
}

std::string Storage::fault() const {
  std::lock_guard lock(mutex_);
  return fault_;
}

void Storage::setFault(const std::string& what) {
  {
    std::lock_guard lock(mutex_);
    if (faulted_ && fault_ == what) return;
    fault_ = what;
  }
  faulted_ = true;
  spdlog::error("storage: commits keep failing, {} rows kept in memory until they can be written: {}",
                retained_rows_.load(), what);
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

void Storage::writeCycles(std::vector<CycleRecord>& cycles) {
  if (cycles.empty()) return;
  Statement insert(writer_,
                   "INSERT INTO cycles(run_id, cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, "
                   "energy_in_mj, energy_out_mj, hysteresis_mj, snapped, path_rms_mm, path_max_mm, "
                   "handle_force_max_n, markers_tracked) VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?)");
  auto real = [&](int index, double v) {
    if (std::isfinite(v)) {
      insert.bind(index, v);
    } else {
      insert.bindNull(index);
    }
  };
  for (const auto& c : cycles) {
    insert.bind(1, c.run_id).bind(2, static_cast<std::int64_t>(c.cycle)).bind(3, c.t_s);
    real(4, c.charge_force_n);
    real(5, c.trigger_force_n);
    real(6, c.stroke_mm);
    real(7, c.energy_in_mj);
    real(8, c.energy_out_mj);
    real(9, c.hysteresis_mj);
    if (c.snapped) {
      insert.bind(10, static_cast<std::int64_t>(*c.snapped ? 1 : 0));
    } else {
      insert.bindNull(10);
    }
    real(11, c.path_rms_mm);
    real(12, c.path_max_mm);
    real(13, c.handle_force_max_n);
    if (c.markers_tracked >= 0) {
      insert.bind(14, static_cast<std::int64_t>(c.markers_tracked));
    } else {
      insert.bindNull(14);
    }
    insert.step();
    insert.reset();
  }
  // Each run's checkpoint is that of its newest cycle in the batch.
  Statement checkpoint(writer_, "UPDATE runs SET checkpoint=? WHERE id=?");
  for (std::size_t i = 0; i < cycles.size(); ++i) {
    bool newest = i + 1 == cycles.size() || cycles[i + 1].run_id != cycles[i].run_id;
    if (!newest || cycles[i].checkpoint.empty()) continue;
    checkpoint.bind(1, cycles[i].checkpoint).bind(2, cycles[i].run_id);
    checkpoint.step();
    checkpoint.reset();
  }
}

void Storage::commitBatch(Batch& batch) {
  if (batch.empty()) return;
  if (options_.inject_fault && options_.inject_fault())
    throw StorageError("injected I/O error", SQLITE_IOERR);
  exec(writer_, "BEGIN IMMEDIATE");
  writeSamples(batch.rows);
  writeCycles(batch.cycles);
  exec(writer_, "COMMIT");
}

bool Storage::attempt(Batch& batch, std::vector<Job>& jobs) {
  if (std::int64_t cap = max_page_count_.load(); cap != applied_page_count_) {
    // The writer's own setting (per connection); 0 lifts it to SQLite's maximum.
    std::string sql = "PRAGMA max_page_count=" + std::to_string(cap > 0 ? cap : 4294967294LL);
    try {
      exec(writer_, sql.c_str());
      applied_page_count_ = cap;
    } catch (const StorageError& e) {
      last_error_ = e.what();
      return false;
    }
  }
  // Samples first, then jobs: a job (e.g. "run completed") sees every sample submitted before it.
  try {
    commitBatch(batch);
  } catch (const StorageError& e) {
    sqlite3_exec(writer_, "ROLLBACK", nullptr, nullptr, nullptr);
    last_error_ = e.what();
    std::lock_guard lock(mutex_);
    ++stats_.failed_commits;
    return false;
  }
  if (!batch.empty()) {
    std::lock_guard lock(mutex_);
    stats_.samples_written += batch.rows.size();
    stats_.cycles_written += batch.cycles.size();
    ++stats_.transactions;
  }
  batch.rows.clear();
  batch.cycles.clear();
  retained_rows_ = 0;
  std::size_t done = 0;
  for (; done < jobs.size(); ++done) {
    Job& job = jobs[done];
    try {
      if (options_.inject_fault && options_.inject_fault())
        throw StorageError("injected I/O error", SQLITE_IOERR);
      exec(writer_, "BEGIN IMMEDIATE");
      nlohmann::json out = job.work(writer_);
      exec(writer_, "COMMIT");
      job.promise.set_value(std::move(out));
    } catch (const StorageError& e) {
      sqlite3_exec(writer_, "ROLLBACK", nullptr, nullptr, nullptr);
      if (!e.environmental()) {
        job.promise.set_exception(std::current_exception());
        continue;
      }
      // The medium failed, not the job: keep it and everything after it, in order.
      last_error_ = e.what();
      jobs.erase(jobs.begin(), jobs.begin() + static_cast<std::ptrdiff_t>(done));
      std::lock_guard lock(mutex_);
      ++stats_.failed_commits;
      return false;
    } catch (...) {
      sqlite3_exec(writer_, "ROLLBACK", nullptr, nullptr, nullptr);
      job.promise.set_exception(std::current_exception());
    }
  }
  jobs.clear();
  return true;
}

void Storage::writerLoop() {
  // Rows and jobs taken from the queues stay here until committed: a failed commit loses nothing.
  Batch batch;
  std::vector<SampleRecord>& rows = batch.rows;
  rows.reserve(options_.batch_rows);
  std::vector<Job> jobs;
  std::size_t retries = 0;
  double wait_s = options_.flush_interval_s;
  for (;;) {
    std::uint64_t seq;
    bool stop;
    {
      std::unique_lock lock(mutex_);
      auto pause = std::chrono::duration<double>(wait_s);
      if (!batch.empty() || !jobs.empty()) {
        wake_.wait_for(lock, pause, [&] { return stopping_; });  // retrying: wait the pause out
      } else {
        wake_.wait_for(lock, pause, [&] {
          return stopping_ || !jobs_.empty() || pending_.size() >= options_.batch_rows ||
                 committed_seq_ < submitted_seq_;
        });
      }
      if (rows.empty()) {
        rows.swap(pending_);
      } else {
        rows.insert(rows.end(), pending_.begin(), pending_.end());
        pending_.clear();
      }
      batch.cycles.insert(batch.cycles.end(), pending_cycles_.begin(), pending_cycles_.end());
      pending_cycles_.clear();
      for (auto& j : jobs_) jobs.push_back(std::move(j));
      jobs_.clear();
      retained_rows_ = rows.size() + batch.cycles.size();
      seq = submitted_seq_;
      stop = stopping_;
    }
    bool written = (batch.empty() && jobs.empty()) || attempt(batch, jobs);
    if (written) {
      if (faulted_) {
        {
          std::lock_guard lock(mutex_);
          fault_.clear();
        }
        faulted_ = false;
        spdlog::warn("storage: writing again; every kept row is committed");
      }
      retries = 0;
      wait_s = options_.flush_interval_s;
      {
        std::lock_guard lock(mutex_);
        committed_seq_ = seq;
      }
      drained_.notify_all();
    } else if (retries < options_.retry_pauses_s.size()) {
      spdlog::warn("storage: commit failed ({}), retrying", last_error_);
      wait_s = options_.retry_pauses_s[retries++];
    } else {
      setFault(last_error_);
      // Requests waiting behind the fault are answered now; records stay.
      for (auto it = jobs.begin(); it != jobs.end();) {
        if (it->kind == JobKind::kRequest) {
          it->promise.set_exception(
              std::make_exception_ptr(StorageError("storage is failing: " + last_error_, SQLITE_IOERR)));
          it = jobs.erase(it);
        } else {
          ++it;
        }
      }
      wait_s = options_.retry_interval_s;
    }
    if (stop) {
      std::lock_guard lock(mutex_);
      if (written && pending_.empty() && pending_cycles_.empty() && jobs_.empty()) break;
      if (!written && faulted_) {
        // Shutting down while the medium fails: say what is lost (the run is recovered as interrupted).
        spdlog::error("storage: shutting down with {} samples, {} cycles and {} records unwritten: {}",
                      rows.size(), batch.cycles.size(), jobs.size(), last_error_);
        for (auto& j : jobs)
          j.promise.set_exception(std::make_exception_ptr(StorageError("storage shut down: " + last_error_)));
        break;
      }
    }
  }
  drained_.notify_all();
}

}  // namespace metabench::daemon
