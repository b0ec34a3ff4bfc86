// Imada emulator.
#include "tests/drivers/emulators/imada_emulator.h"

#include <cmath>
#include <cstdio>

namespace metabench::testing {

ImadaEmulator::ImadaEmulator() : PtyEmulator("\r") {
  reply("Gauge Started.\r");  // printed at power-up, waiting in the buffer for the driver
  start(5);
}
ImadaEmulator::~ImadaEmulator() {
  stopThread();
}

void ImadaEmulator::setForceN(double f) {
  std::lock_guard lock(state_mutex_);
  force_n_ = f;
  peak_n_ = std::max(peak_n_, f - tare_n_);
}
void ImadaEmulator::setCapacityN(double c) {
  std::lock_guard lock(state_mutex_);
  capacity_n_ = c;
}
char ImadaEmulator::unitLetter() {
  std::lock_guard lock(state_mutex_);
  return unit_;
}
char ImadaEmulator::modeLetter() {
  std::lock_guard lock(state_mutex_);
  return mode_;
}

void ImadaEmulator::onLine(const std::string& line) {
  if (line == "D") {
    double n = mode_ == 'P' ? peak_n_ : force_n_ - tare_n_;
    double per = unit_ == 'N' ? 1.0 : unit_ == 'K' ? 9.80665 : 4.4482216152605;
    double v = n / per;
    char judge = std::abs(n) > capacity_n_ ? 'E' : 'O';
    char buf[48];
    std::snprintf(buf, sizeof buf, "%c%.2f%c%c%c\r", v < 0 ? '-' : '+', std::abs(v), unit_, mode_, judge);
    return reply(buf);
  }
  if (line == "Z") {
    tare_n_ = force_n_;
    peak_n_ = 0;
    return reply("R\r");
  }
  if (line == "T" || line == "P") {
    mode_ = line[0];
    return reply("R\r");
  }
  if (line == "N" || line == "K" || line == "O") {
    unit_ = line[0];
    return reply("R\r");
  }
  reply("E\r");
}

}  // namespace metabench::testing
