// The live buffer behind the API's stream of samples.
#include "daemon/record_bus.h"

#include <cmath>
#include <limits>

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

namespace {
double wallSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

void LiveBuffer::onCycle(const CycleRecord& cycle) {
  std::lock_guard lock(mutex_);
  if (cycle.run_id != run_id_) return;
  cycle_done_ = cycle.cycle;
  charge_force_n_ = cycle.charge_force_n;
  handle_force_max_n_ = cycle.handle_force_max_n;
  // The newest path error (a mechanism's untracked cycles have none).
  if (std::isfinite(cycle.path_rms_mm)) path_rms_mm_ = cycle.path_rms_mm;
  double now = wallSeconds();
  if (rate_c0_ < 0) {
    rate_c0_ = cycle.cycle;
    rate_t0_ = now;
  } else if (now - rate_t0_ >= 1.0) {
    // The rate over the last second or more of wall time (the bench may run in simulated time).
    cycles_per_s_ = (cycle.cycle - rate_c0_) / (now - rate_t0_);
    rate_c0_ = cycle.cycle;
    rate_t0_ = now;
  }
}

void LiveBuffer::setCycles(std::int32_t done, std::int32_t total) {
  std::lock_guard lock(mutex_);
  cycling_ = true;
  cycle_done_ = done;
  cycle_total_ = total;
  handle_force_max_n_ = path_rms_mm_ = std::numeric_limits<double>::quiet_NaN();
  rate_c0_ = -1;
  cycles_per_s_ = 0;
}

void LiveBuffer::beginRun(std::int64_t run_id, std::size_t step_count) {
  std::lock_guard lock(mutex_);
  cycling_ = false;
  cycle_done_ = -1;
  cycle_total_ = 0;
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
  if (cycling_) {
    nlohmann::json c{{"done", cycle_done_}, {"total", cycle_total_}, {"cycles_per_s", cycles_per_s_}};
    c["charge_force_n"] = cycle_done_ >= 0 ? nlohmann::json(charge_force_n_) : nlohmann::json();
    // Mechanisms: the last cycle's peak handle force and the newest path error (null: none).
    auto value = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); };
    c["handle_force_max_n"] = value(handle_force_max_n_);
    c["path_rms_mm"] = value(path_rms_mm_);
    c["eta_s"] =
        cycles_per_s_ > 0 ? nlohmann::json((cycle_total_ - cycle_done_) / cycles_per_s_) : nlohmann::json();
    out["cycle"] = std::move(c);
  }
  return out;
}

}  // namespace metabench::daemon
