// SQLite storage: the versioned schema, one writer thread with batched transactions (WAL), and reads.
//
// Threads: every write goes through the writer thread (submit*/execute); reads may come from any thread and
// use their own connection. Errors: the constructor throws StorageError when the database cannot be opened
// or migrated; write calls report failure through the returned future (StorageError).
#pragma once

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
  using std::runtime_error::runtime_error;
};

inline constexpr int kSchemaVersion = 2;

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
};

struct StorageStats {
  std::uint64_t samples_written = 0;
  std::uint64_t transactions = 0;
  std::size_t pending = 0;
};

class Storage {
 public:
  // Opens or creates the database, applies the schema, marks runs left 'running' or 'queued' as interrupted.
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
  // Runs `work` on the writer thread inside a transaction, after every sample submitted before it.
  std::future<nlohmann::json> execute(std::function<nlohmann::json(sqlite3*)> work);
  // Waits until everything submitted so far is committed.
  void flush();
  StorageStats stats() const;

  // Reads on a connection of the calling thread's own (serialised by a mutex).
  template <class F>
  auto read(F&& f) {
    std::lock_guard lock(read_mutex_);
    return f(reader_);
  }

 private:
  void writerLoop();
  void writeSamples(std::vector<SampleRecord>& rows);

  std::string path_;
  StorageOptions options_;
  sqlite3* writer_ = nullptr;
  sqlite3* reader_ = nullptr;
  std::mutex read_mutex_;
  std::vector<std::int64_t> recovered_;

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable drained_;
  std::vector<SampleRecord> pending_;
  std::vector<std::pair<std::function<nlohmann::json(sqlite3*)>, std::promise<nlohmann::json>>> jobs_;
  std::uint64_t submitted_seq_ = 0;  // bumps on every submit
  std::uint64_t committed_seq_ = 0;
  StorageStats stats_;
  bool stopping_ = false;
  std::thread writer_thread_;
};

// Executes SQL with no results; throws StorageError with the SQLite message.
void exec(sqlite3* db, const char* sql);

}  // namespace metabench::daemon
