// The bench service: owns storage, the bench and the run queue; every API request lands here.
//
// Threads: all public methods are thread-safe (HTTP worker threads call them). Runs execute one at a time
// on the service's worker thread. Errors: ApiError carries an HTTP status and a short code.
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "daemon/bench.h"
#include "daemon/executor.h"
#include "daemon/methods/method.h"
#include "daemon/record_bus.h"
#include "daemon/request_body.h"
#include "daemon/run_state.h"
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

 private:
  Storage& storage_;
};

class Service {
 public:
  Service(std::unique_ptr<Bench> bench, const std::string& db_path, StorageOptions storage_options = {});
  ~Service();

  nlohmann::json status();
  nlohmann::json devices();
  nlohmann::json methodsInfo() const;

  nlohmann::json addSpecimen(const nlohmann::json& body);
  nlohmann::json listSpecimens();
  nlohmann::json getSpecimen(std::int64_t id);

  // Validates and queues a run: {"method": "spring", "specimen": N, "params": {"key": number, ...}}.
  // Refusals (bad parameters, limits beyond the bench, dry run) throw ApiError 422 and store nothing.
  nlohmann::json submitRun(const nlohmann::json& body);
  nlohmann::json getRun(std::int64_t id);
  nlohmann::json listRuns(int limit);
  nlohmann::json abortRun(std::int64_t id);
  // Samples from storage: [[seq, t_s, position_mm, force_n, deflection_mm, phase], ...] with seq > after.
  nlohmann::json runSamples(std::int64_t id, std::int64_t after, int limit);
  std::string runSamplesCsv(std::int64_t id);
  nlohmann::json live(std::int64_t id, std::int64_t after, int wait_ms);
  // Data for a report picture: measured curve, predicted curve, results.
  nlohmann::json reportData(std::int64_t id);

  nlohmann::json estop(const std::string& reason);
  nlohmann::json resetEstop();

  // Blocks until the run reaches a final state or the timeout passes; returns the run record.
  nlohmann::json waitRun(std::int64_t id, double timeout_s);
  Bench& bench() { return *bench_; }
  Storage& storage() { return *storage_; }

 private:
  struct Job {
    std::int64_t run_id;
    const Method* method;
    SpecimenInfo specimen;
    Prepared prepared;
  };
  SpecimenInfo loadSpecimen(std::int64_t id);
  void workerLoop();
  void execute(Job& job);
  void transition(std::int64_t run_id, RunEvent event, const std::string& error = "");
  nlohmann::json runRecord(std::int64_t id);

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
  std::atomic<bool> abort_active_{false};
  bool stopping_ = false;
  std::thread worker_;
};

}  // namespace metabench::daemon
