// Emulated GRBL 1.1 controller on a pty: real-time bytes (? ! ~ 0x18 0x85), $H homing, $J= jogs and G1
// moves on X with soft limits, Alarm at start when homing is required, ok/error:N flow control.
#pragma once

#include <string>

#include "tests/drivers/emulators/pty_emulator.h"

namespace metabench::testing {

class GrblEmulator final : public PtyEmulator {
 public:
  explicit GrblEmulator(double max_travel_mm = 100, bool start_in_alarm = true);
  ~GrblEmulator() override;

  double positionMm();
  std::string state();
  // Motion stops at this position and the controller raises ALARM:1 (a hard limit / crash).
  void alarmAt(double position_mm);
  void setPositionMm(double mm);

 private:
  void onLine(const std::string& line) override;
  bool onByte(std::uint8_t byte) override;
  void onTick() override;
  void statusReport();
  void startMotion(double target, double feed_mm_min, const std::string& state);

  double max_travel_mm_;
  std::string state_;
  int substate_ = -1;
  double pos_ = 0;
  double target_ = 0;
  double speed_mm_s_ = 0;
  bool ok_pending_ = false;  // $H answers ok when homing ends
  double alarm_at_ = -1;
  std::chrono::steady_clock::time_point last_tick_;
};

}  // namespace metabench::testing
