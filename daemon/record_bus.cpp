// The live buffer behind the API's stream of samples.
#include "daemon/record_bus.h"

#include <chrono>

namespace metabench::daemon {

void LiveBuffer::onSamples(const SampleRecord* rows, std::size_t count) {
  {
    std::lock_guard lock(mutex_);
    for (std::size_t i = 0; i < count; ++i) {
      if (rows[i].run_id != run_id_) continue;
      ring_.push_back(rows[i]);
      last_seq_ = rows[i].seq;
    }
    while (ring_.size() > capacity_) ring_.pop_front();
  }
  changed_.notify_all();
}

void LiveBuffer::onEvent(const EventRecord& event) {
  {
    std::lock_guard lock(mutex_);
    if (event.run_id == run_id_) events_.push_back(event);
  }
  changed_.notify_all();
}

void LiveBuffer::beginRun(std::int64_t run_id, std::size_t step_count) {
  std::lock_guard lock(mutex_);
  run_id_ = run_id;
  state_ = "running";
  step_ = 0;
  steps_ = step_count;
  fraction_ = 0;
  ring_.clear();
  events_.clear();
  last_seq_ = -1;
}

void LiveBuffer::setStep(std::size_t index, double fraction) {
  std::lock_guard lock(mutex_);
  step_ = index;
  fraction_ = fraction;
}

void LiveBuffer::endRun(const std::string& state) {
  {
    std::lock_guard lock(mutex_);
    state_ = state;
    fraction_ = 1;
  }
  changed_.notify_all();
}

nlohmann::json LiveBuffer::poll(std::int64_t run_id, std::int64_t after, std::size_t limit, int wait_ms) {
  std::unique_lock lock(mutex_);
  auto ready = [&] { return run_id_ != run_id || last_seq_ > after || state_ != "running"; };
  changed_.wait_for(lock, std::chrono::milliseconds(wait_ms), ready);
  nlohmann::json out{{"run", run_id}};
  if (run_id_ != run_id) {
    out["active"] = false;
    return out;
  }
  out["active"] = true;
  out["state"] = state_;
  out["step"] = step_;
  out["steps"] = steps_;
  out["progress"] = fraction_;
  out["last_seq"] = last_seq_;
  nlohmann::json samples = nlohmann::json::array();
  for (const auto& s : ring_) {
    if (s.seq <= after) continue;
    if (samples.size() >= limit) break;
    samples.push_back({s.seq, s.t_s, s.position_mm, s.force_n, phaseName(s.phase)});
  }
  out["samples"] = std::move(samples);
  nlohmann::json events = nlohmann::json::array();
  for (const auto& e : events_) events.push_back({{"t_s", e.t_s}, {"kind", e.kind}, {"detail", e.detail}});
  out["events"] = std::move(events);
  return out;
}

}  // namespace metabench::daemon
