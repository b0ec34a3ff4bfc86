// Injectable time: the real monotonic clock, or a simulated clock that jumps forward when a thread sleeps.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>

namespace metabench::sim {

// A time source. now_s() is monotonic seconds since the clock's start; wall_ms() is Unix epoch milliseconds.
// Threads: any thread may read. Who may call sleepUntil() depends on the clock: any thread for the real one
// (it only blocks the caller); only the owner of a simulated one (see SimClock).
class Clock {
 public:
  virtual ~Clock() = default;
  virtual double now_s() const = 0;
  virtual std::int64_t wall_ms() const = 0;
  // Blocks (real) or advances time (simulated) until now_s() >= t_s.
  virtual void sleepUntil(double t_s) = 0;
  virtual bool simulated() const = 0;
  void sleepFor(double dt_s) { sleepUntil(now_s() + dt_s); }
};

class RealClock final : public Clock {
 public:
  RealClock();
  double now_s() const override;
  std::int64_t wall_ms() const override;
  void sleepUntil(double t_s) override;
  bool simulated() const override { return false; }

 private:
  std::chrono::steady_clock::time_point start_;
  std::int64_t start_wall_ms_;
};

// Simulated time: sleepUntil() moves time forward at once, so a 10-minute run takes as long as its
// computation.
//
// One owner advances it: whoever drives the bench — in the daemon the sampler of the run or maintenance move
// that holds the bench (Executor), in a test or a command-line loop that loop. Devices never advance it:
// a simulated device that would wait on a real clock (the sim camera's frame interval) acts at the present
// instead, and the owner decides when to call it. Everyone else only reads. The reason is that time moved by
// anyone but the owner is time the owner's schedule did not see: the sampler reads the gauge on its tick, a
// camera that then moved the clock drew the specimen as of that reading at a later stage position, and its
// next frame fell due again at once (issue 12: frames tens of ms off the stage and a few samples per stroke).
// The atomic counter keeps concurrent reads safe; it does not make two advancing threads meaningful.
class SimClock final : public Clock {
 public:
  explicit SimClock(std::int64_t start_wall_ms = 1767225600000);  // 2026-01-01T00:00:00Z
  double now_s() const override;
  std::int64_t wall_ms() const override;
  void sleepUntil(double t_s) override;
  bool simulated() const override { return true; }
  void advance(double dt_s);

 private:
  std::atomic<std::int64_t> now_ns_{0};
  std::int64_t start_wall_ms_;
};

std::unique_ptr<Clock> makeClock(bool simulated);

}  // namespace metabench::sim
