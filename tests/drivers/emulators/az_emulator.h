// Emulated Oriental Motor AZ driver behind Modbus (TCP or RTU): direct data operation, STOP/ZHOME inputs,
// output status, present alarm, alarm reset, feedback position; faults: stall alarm, alarm on demand.
#pragma once

#include <chrono>
#include <memory>
#include <optional>

#include "drivers/oriental_az/az_protocol.h"
#include "tests/drivers/emulators/modbus_emulator.h"

namespace metabench::testing {

class AzEmulator {
 public:
  // `tcp`: Modbus TCP on loopback, else RTU on a pty.
  AzEmulator(bool tcp, int unit = 1);
  ModbusEmulator& server() { return *server_; }

  double positionSteps();
  bool moving();
  int alarmCode();
  void raiseAlarm(int code);
  // Motion stops there with alarm 0x10 (excessive position deviation).
  void stallAt(std::optional<double> steps);
  // The last direct-data block that was triggered.
  drivers::az::DirectData lastDirectData();
  int directDataWrites();
  // When the STOP input was last seen set (steady clock).
  std::chrono::steady_clock::time_point lastStopAt();

 private:
  void onWrite(int address, int count);
  void onTick(double dt);
  static bool covers(int address, int count, int reg) { return reg >= address && reg < address + count; }

  std::unique_ptr<ModbusEmulator> server_;
  // State below is guarded by the server's bank lock (callbacks) or by state_mutex_ for test reads.
  std::mutex state_mutex_;
  double pos_ = 0, target_ = 0, speed_hz_ = 0;
  bool moving_ = false;
  int alarm_ = 0;
  std::optional<double> stall_at_;
  drivers::az::DirectData last_;
  int writes_ = 0;
  std::uint16_t last_input_ = 0;
  std::int32_t last_reset_ = 0;
  std::chrono::steady_clock::time_point stop_at_{};
};

}  // namespace metabench::testing
