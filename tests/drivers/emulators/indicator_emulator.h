// Emulated Laumas W100-style weighing transmitter behind Modbus: weight 40008-40009 (int32, high word first,
// in display counts), command register 40006 (130 = tare).
#pragma once

#include <memory>

#include "tests/drivers/emulators/modbus_emulator.h"

namespace metabench::testing {

class IndicatorEmulator {
 public:
  // `counts_per_n`: display counts per newton of load.
  IndicatorEmulator(bool tcp, double counts_per_n, int unit = 1);
  ModbusEmulator& server() { return *server_; }
  void setForceN(double force_n);
  int tareCommands();

 private:
  void publish();
  std::unique_ptr<ModbusEmulator> server_;
  std::mutex mutex_;
  double counts_per_n_;
  double force_n_ = 0;
  double tare_n_ = 0;
  int tares_ = 0;
};

}  // namespace metabench::testing
