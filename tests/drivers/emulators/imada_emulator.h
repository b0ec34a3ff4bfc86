// Emulated Imada DST/DSV gauge on a pty: D (display data "+123.4NTO"), Z, T/P modes, N/K/O units;
// CR-terminated.
#pragma once

#include <string>

#include "tests/drivers/emulators/pty_emulator.h"

namespace metabench::testing {

class ImadaEmulator final : public PtyEmulator {
 public:
  ImadaEmulator();
  ~ImadaEmulator() override;
  void setForceN(double force_n);  // compression positive
  void setCapacityN(double capacity_n);
  char unitLetter();
  char modeLetter();

 private:
  void onLine(const std::string& line) override;
  double force_n_ = 0;
  double tare_n_ = 0;
  double capacity_n_ = 500;
  char unit_ = 'K';
  char mode_ = 'P';
  double peak_n_ = 0;
};

}  // namespace metabench::testing
