// Real and simulated clocks.
#include "sim/clock.h"

#include <thread>

namespace metabench::sim {

RealClock::RealClock()
    : start_(std::chrono::steady_clock::now()),
      start_wall_ms_(std::chrono::duration_cast<std::chrono::milliseconds>(
                         std::chrono::system_clock::now().time_since_epoch())
                         .count()) {}

double RealClock::now_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

std::int64_t RealClock::wall_ms() const {
  return start_wall_ms_ + static_cast<std::int64_t>(now_s() * 1000.0);
}

void RealClock::sleepUntil(double t_s) {
  auto target = start_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                             std::chrono::duration<double>(t_s));
  std::this_thread::sleep_until(target);
}

SimClock::SimClock(std::int64_t start_wall_ms) : start_wall_ms_(start_wall_ms) {}

double SimClock::now_s() const {
  return static_cast<double>(now_ns_.load()) * 1e-9;
}

std::int64_t SimClock::wall_ms() const {
  return start_wall_ms_ + now_ns_.load() / 1000000;
}

void SimClock::sleepUntil(double t_s) {
  auto target = static_cast<std::int64_t>(t_s * 1e9);
  auto current = now_ns_.load();
  while (target > current && !now_ns_.compare_exchange_weak(current, target)) {
  }
}

void SimClock::advance(double dt_s) {
  sleepUntil(now_s() + dt_s);
}

std::unique_ptr<Clock> makeClock(bool simulated) {
  if (simulated) return std::make_unique<SimClock>();
  return std::make_unique<RealClock>();
}

}  // namespace metabench::sim
