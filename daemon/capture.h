// Live marker tracking during a run: frames from the bench camera go through the tracker, and every marker
// observation is published on the record bus with the run's clock.
//
// Real time: a capture thread grabs, tracks and publishes, so a slow grab or render never delays the
// sampler's safety checks. Simulated time: the sampler, the clock's only owner (sim/clock.h), calls pump() on
// every tick, and a frame is grabbed whenever its time has come: this schedule is the camera's frame rate
// (a simulated camera exposes its frame when grabbed and never advances the clock itself). Camera errors are
// events, not run failures: the camera is not part of the safety chain; after 10 consecutive failures capture
// stops.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "daemon/bench.h"
#include "daemon/observer.h"
#include "daemon/record_bus.h"

namespace metabench::daemon {

class Capture {
 public:
  // Throws std::runtime_error (bad dictionary, unreadable calibration) before the run starts. `observer`
  // (may be null) sees every published observation too. `frame_rate_hz` > 0 grabs at that rate, at most the
  // [tracking] (camera) rate; frames are numbered from `first_frame` (a resumed run goes on numbering).
  Capture(Bench& bench, RecordBus& bus, std::int64_t run_id, double t0_s, RunObserver* observer = nullptr,
          double frame_rate_hz = 0, std::int64_t first_frame = 0);
  ~Capture();
  void start();
  // Simulated time only: grab and track if a frame is due. Sampler thread.
  void pump();
  void stop() noexcept;
  // Whether frames are grabbed (on from the start): a cycling plan tracks only some cycles. Any thread; a
  // grab under way when it goes off is finished.
  void setActive(bool active) { active_ = active; }
  std::int64_t frames() const { return frames_.load() - first_frame_; }
  std::int64_t observations() const { return observations_.load(); }
  // Whether capture has stopped because the camera failed 10 grabs in a row, and why. Any thread.
  bool lost() const { return lost_.load(); }
  std::string lostReason() const;

 private:
  struct Impl;
  void grabOne();
  std::unique_ptr<Impl> impl_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> active_{true};
  std::int64_t first_frame_ = 0;
  std::atomic<std::int64_t> frames_{0};
  std::atomic<std::int64_t> observations_{0};
  std::atomic<bool> lost_{false};
  mutable std::mutex lost_mutex_;
  std::string lost_reason_;  // under lost_mutex_
  std::thread thread_;
};

}  // namespace metabench::daemon
