// SQLite storage: the versioned schema, one writer thread with batched transactions (WAL), and reads.
//
// Threads: every write goes through the writer thread (submit*/execute); reads may come from any thread and
// use their own connection. Errors: the constructor throws StorageError when the database cannot be opened
// or migrated; write calls report failure through the returned future (StorageError).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <future>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/records.h"

struct sqlite3;
struct sqlite3_stmt;

namespace metabench::daemon {

class StorageError : public std::runtime_error {
 public:
  explicit StorageError(const std::string& what, int code = 0) : std::runtime_error(what), code_(code) {}
  // The SQLite primary result code (SQLITE_FULL, SQLITE_BUSY ...), 0 when the error is not SQLite's.
  int code() const { return code_; }
  // A failure of the storage medium or of access to it (disk full, I/O error, database locked past the
  // busy timeout, read-only file) rather than of the statement: worth retrying, and never the data's fault.
  bool environmental() const;

 private:
  int code_;
};

// Another process (another metabenchd) holds the database's lock.
class DatabaseInUse : public StorageError {
 public:
  using StorageError::StorageError;
};

inline constexpr int kSchemaVersion = 11;  // 9: lab replication; 10: pulled from the lab; 11: fetched runs

// A prepared statement with RAII; bind by 1-based index.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement& bind(int index, std::int64_t value);
  Statement& bind(int index, double value);
  Statement& bind(int index, const std::string& value);
  Statement& bindNull(int index);
  bool step();  // true while a row is available; throws StorageError on error
  void reset();
  std::int64_t integer(int column) const;
  double real(int column) const;
  std::string text(int column) const;
  bool isNull(int column) const;

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

struct StorageOptions {
  bool synchronous_full = true;    // fsync every commit: a power cut loses only what was not yet committed
  double flush_interval_s = 0.05;  // samples are committed at least this often
  std::size_t batch_rows = 5000;   // or when this many are pending
  int busy_timeout_ms = 250;       // the writer's wait for a lock another connection holds, per attempt
  // A failed commit is retried after each of these pauses; when the last retry fails too, storage is
  // faulted (faulted()), keeps every unwritten row and job, and retries every retry_interval_s until it
  // works.
  std::vector<double> retry_pauses_s = {0.05, 0.2, 0.5};
  double retry_interval_s = 1.0;
  // Fault injection for tests: called before every commit attempt; true makes it fail like an I/O error.
  std::function<bool()> inject_fault;
};

struct StorageStats {
  std::uint64_t samples_written = 0;  // committed rows only
  std::uint64_t cycles_written = 0;
  std::uint64_t transactions = 0;
  std::size_t pending = 0;  // submitted, not yet committed (kept in memory, retained ones included)
  std::uint64_t failed_commits = 0;
  std::string fault;  // empty unless faulted
};

// What a job is for: a user's request fails fast while storage is faulted (the caller gets the error at
// once, nothing is written); a record of the run engine (event, result, state change) is kept and written
// once storage works again, in order, like samples.
enum class JobKind { kRecord, kRequest };

class Storage {
 public:
  // Locks the database for this process (PATH.lock; a second Storage on the same path, in this or another
  // process, throws StorageError naming the holder's pid), opens or creates it, applies the schema, marks
  // runs left 'running' or 'queued' as interrupted (only the lock holder recovers).
  explicit Storage(const std::string& path, StorageOptions options = {});
  ~Storage();
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;

  const std::string& path() const { return path_; }
  // Ids of runs that were marked interrupted when this instance opened the database.
  const std::vector<std::int64_t>& recoveredRuns() const { return recovered_; }

  // Queues samples for the writer; never blocks on disk. Thread-safe.
  void submitSamples(const SampleRecord* rows, std::size_t count);
  void submitSample(const SampleRecord& row) { submitSamples(&row, 1); }
  // Queues a cycle summary; it is committed with the samples submitted before it, and its checkpoint becomes
  // the run's (runs.checkpoint) in the same transaction. Thread-safe.
  void submitCycle(const CycleRecord& cycle);
  // Runs `work` on the writer thread inside a transaction, after every sample submitted before it.
  std::future<nlohmann::json> execute(std::function<nlohmann::json(sqlite3*)> work,
                                      JobKind kind = JobKind::kRecord);
  // Waits until everything submitted so far is committed (while storage is faulted, until it works again).
  void flush();
  // As flush(), giving up after timeout_s; false when something is still unwritten.
  bool flush(double timeout_s);
  // For a daemon that must stop while commits still fail: the writer stops retrying, logs what stays
  // unwritten and fails every waiting job (and every later one) with StorageError, so that nothing waits on
  // the disk for ever. Does nothing (false) unless storage is faulted. What was committed stays; a run
  // whose end was not written is recovered as interrupted at the next start.
  bool abandonIfFaulted();
  StorageStats stats() const;
  // True while commits fail persistently; what failed. Cheap: the sampler checks it on every tick.
  bool faulted() const { return faulted_.load(std::memory_order_relaxed); }
  std::string fault() const;
  // Caps the database size (PRAGMA max_page_count on the writer; 0 = no cap). For tests of a full disk.
  void setMaxPageCount(std::int64_t pages) { max_page_count_.store(pages); }

  // Reads on a connection of the calling thread's own (serialised by a mutex).
  template <class F>
  auto read(F&& f) {
    std::lock_guard lock(read_mutex_);
    return f(reader_);
  }

 private:
  struct Job {
    std::function<nlohmann::json(sqlite3*)> work;
    std::promise<nlohmann::json> promise;
    JobKind kind;
  };
  void writerLoop();
  struct Batch {
    std::vector<SampleRecord> rows;
    std::vector<CycleRecord> cycles;
    bool empty() const { return rows.empty() && cycles.empty(); }
  };
  void writeSamples(std::vector<SampleRecord>& rows);
  void writeCycles(std::vector<CycleRecord>& cycles);
  void commitBatch(Batch& batch);  // throws StorageError
  // One attempt to commit everything retained; true when all of it is written.
  bool attempt(Batch& batch, std::vector<Job>& jobs);
  void setFault(const std::string& what);

  std::string path_;
  StorageOptions options_;
  int lock_fd_ = -1;
  sqlite3* writer_ = nullptr;
  sqlite3* reader_ = nullptr;
  std::mutex read_mutex_;
  std::vector<std::int64_t> recovered_;

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable drained_;
  std::vector<SampleRecord> pending_;
  std::vector<CycleRecord> pending_cycles_;
  std::vector<Job> jobs_;
  std::uint64_t submitted_seq_ = 0;  // bumps on every submit
  std::uint64_t committed_seq_ = 0;
  StorageStats stats_;
  bool stopping_ = false;
  std::atomic<bool> faulted_{false};
  std::string fault_;  // under mutex_
  std::atomic<std::int64_t> max_page_count_{0};
  std::int64_t applied_page_count_ = 0;  // writer thread only
  std::string last_error_;               // writer thread only
  std::atomic<std::size_t> retained_rows_{0};
  std::thread writer_thread_;
};

// Executes SQL with no results; throws StorageError with the SQLite message.
void exec(sqlite3* db, const char* sql);

}  // namespace metabench::daemon
