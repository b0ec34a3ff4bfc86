// Weighing-transmitter emulator.
#include "tests/drivers/emulators/indicator_emulator.h"

#include <cmath>

namespace metabench::testing {

IndicatorEmulator::IndicatorEmulator(bool tcp, double counts_per_n, int unit)
    : server_(tcp ? ModbusEmulator::tcp(unit) : ModbusEmulator::rtu(unit)), counts_per_n_(counts_per_n) {
  server_->allow(0, 20);
  server_->on_write = [this](int a, int n) {
    if (a <= 5 && 5 < a + n && server_->getLocked(5) == 130) {
      std::lock_guard lock(mutex_);
      tare_n_ = force_n_;
      ++tares_;
      server_->setLocked(5, 0);
      server_->set32Locked(7, 0);
    }
  };
  server_->on_tick = [this](double) {
    std::lock_guard lock(mutex_);
    server_->set32Locked(7, static_cast<std::int32_t>(std::lround((force_n_ - tare_n_) * counts_per_n_)));
  };
}

void IndicatorEmulator::setForceN(double f) {
  std::int32_t counts;
  {
    std::lock_guard lock(mutex_);
    force_n_ = f;
    counts = static_cast<std::int32_t>(std::lround((force_n_ - tare_n_) * counts_per_n_));
  }
  server_->set32(7, counts);  // visible to the next request at once (the tick keeps it fresh)
}

int IndicatorEmulator::tareCommands() {
  std::lock_guard lock(mutex_);
  return tares_;
}

}  // namespace metabench::testing
