// The record bus: the run engine publishes samples and events; storage, the live buffer and any other
// subscriber receive them on the publishing (sampler) thread, so subscribers must be quick and non-blocking.
#pragma once

#include <condition_variable>
#include <deque>
#include <limits>
#include <mutex>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/records.h"

namespace metabench::daemon {

class RecordSubscriber {
 public:
  virtual ~RecordSubscriber() = default;
  virtual void onSamples(const SampleRecord* rows, std::size_t count) = 0;
  virtual void onEvent(const EventRecord& event) = 0;
  // Marker observations; may come from the capture thread (real time), so implementations must be
  // thread-safe.
  virtual void onTracks(const TrackRecord* rows, std::size_t count) {}
  virtual void onCycle(const CycleRecord& cycle) {}
};

// Subscribe before a run starts; the list is not changed while publishing.
class RecordBus {
 public:
  void subscribe(RecordSubscriber* s) { subscribers_.push_back(s); }
  void publish(const SampleRecord* rows, std::size_t count) {
    for (auto* s : subscribers_) s->onSamples(rows, count);
  }
  void publish(const EventRecord& e) {
    for (auto* s : subscribers_) s->onEvent(e);
  }
  void publish(const TrackRecord* rows, std::size_t count) {
    for (auto* s : subscribers_) s->onTracks(rows, count);
  }
  void publish(const CycleRecord& c) {
    for (auto* s : subscribers_) s->onCycle(c);
  }

 private:
  std::vector<RecordSubscriber*> subscribers_;
};

// What clients see of the run in progress: the newest samples (a bounded ring) and its progress.
// Threads: the sampler writes, API threads read and wait.
class LiveBuffer final : public RecordSubscriber {
 public:
  explicit LiveBuffer(std::size_t capacity = 20000) : capacity_(capacity) {}

  void onSamples(const SampleRecord* rows, std::size_t count) override;
  void onEvent(const EventRecord& event) override;
  void onCycle(const CycleRecord& cycle) override;
  void beginRun(std::int64_t run_id, std::size_t step_count);
  // A cycling run: cycles 0..total; `done` is the last completed one (-1: none yet).
  void setCycles(std::int32_t done, std::int32_t total);
  void setStep(std::size_t index, double fraction);
  void endRun(const std::string& state);

  // Samples of `run_id` with seq > after (at most `limit`), waiting up to wait_ms for new ones.
  // Returns {"run": id, "state": .., "step": .., "steps": .., "progress": 0..1, "samples": [[seq, t_s,
  // position_mm, force_n, phase], ...], "events": [...], "last_seq": n}, and for cycling runs "cycle":
  // {"done", "total", "charge_force_n", "handle_force_max_n", "path_rms_mm", "cycles_per_s", "eta_s"}.
  nlohmann::json poll(std::int64_t run_id, std::int64_t after, std::size_t limit, int wait_ms);

 private:
  std::size_t capacity_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::int64_t run_id_ = 0;
  std::string state_ = "idle";
  std::size_t step_ = 0, steps_ = 0;
  double fraction_ = 0;
  std::deque<SampleRecord> ring_;
  std::vector<EventRecord> events_;
  std::int64_t last_seq_ = -1;
  // Cycling runs: progress and the rate over the last few seconds of wall time.
  bool cycling_ = false;
  std::int32_t cycle_done_ = -1, cycle_total_ = 0;
  double charge_force_n_ = 0;
  double handle_force_max_n_ = std::numeric_limits<double>::quiet_NaN();
  double path_rms_mm_ = std::numeric_limits<double>::quiet_NaN();
  double rate_t0_ = 0;
  std::int32_t rate_c0_ = -1;
  double cycles_per_s_ = 0;
};

}  // namespace metabench::daemon
