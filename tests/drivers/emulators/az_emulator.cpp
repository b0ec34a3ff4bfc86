// Oriental AZ emulator.
#include "tests/drivers/emulators/az_emulator.h"

#include <cmath>

namespace metabench::testing {

namespace az = drivers::az;

AzEmulator::AzEmulator(bool tcp, int unit)
    : server_(tcp ? ModbusEmulator::tcp(unit) : ModbusEmulator::rtu(unit)) {
  server_->allow(az::kDirectDataStart, az::kDirectDataCount + 2);  // up to the forwarding destination
  server_->allow(0x007C, 6);                                       // input command, output status, alarm
  server_->allow(az::kDefaultFeedbackPosition, 4);
  server_->allow(az::kAlarmReset, 2);
  server_->on_write = [this](int a, int n) { onWrite(a, n); };
  server_->on_tick = [this](double dt) { onTick(dt); };
}

double AzEmulator::positionSteps() {
  std::lock_guard lock(state_mutex_);
  return pos_;
}
bool AzEmulator::moving() {
  std::lock_guard lock(state_mutex_);
  return moving_;
}
int AzEmulator::alarmCode() {
  std::lock_guard lock(state_mutex_);
  return alarm_;
}
void AzEmulator::raiseAlarm(int code) {
  std::lock_guard lock(state_mutex_);
  alarm_ = code;
  moving_ = false;
}
void AzEmulator::stallAt(std::optional<double> steps) {
  std::lock_guard lock(state_mutex_);
  stall_at_ = steps;
}
az::DirectData AzEmulator::lastDirectData() {
  std::lock_guard lock(state_mutex_);
  return last_;
}
int AzEmulator::directDataWrites() {
  std::lock_guard lock(state_mutex_);
  return writes_;
}
std::chrono::steady_clock::time_point AzEmulator::lastStopAt() {
  std::lock_guard lock(state_mutex_);
  return stop_at_;
}

void AzEmulator::onWrite(int a, int n) {
  std::lock_guard lock(state_mutex_);
  ModbusEmulator& s = *server_;
  if (covers(a, n, az::kDirectDataStart + 15)) {  // the trigger's lower word: the block is complete
    std::uint16_t regs[az::kDirectDataCount];
    for (int i = 0; i < az::kDirectDataCount; ++i) regs[i] = s.getLocked(az::kDirectDataStart + i);
    az::DirectData d = az::decodeDirectData(regs);
    if (d.trigger == 1 && alarm_ == 0 && !(last_input_ & az::kInStop)) {
      last_ = d;
      ++writes_;
      if (d.type == az::kAbsolute) target_ = d.position_steps;
      if (d.type == az::kIncrementalCommand || d.type == az::kIncrementalFeedback)
        target_ = pos_ + d.position_steps;
      speed_hz_ = d.speed_hz;
      moving_ = std::abs(target_ - pos_) >= 0.5;
    }
  }
  if (covers(a, n, az::kInputCommandLow)) {
    std::uint16_t in = s.getLocked(az::kInputCommandLow);
    if (in & az::kInStop) {
      moving_ = false;
      target_ = pos_;
      stop_at_ = std::chrono::steady_clock::now();
    }
    if ((in & az::kInZhome) && !(last_input_ & az::kInZhome) && alarm_ == 0 && !(in & az::kInStop)) {
      target_ = 0;
      speed_hz_ = 20000;
      moving_ = std::abs(pos_) >= 0.5;
    }
    last_input_ = in;
  }
  if (covers(a, n, az::kAlarmReset + 1)) {
    std::int32_t v = s.get32Locked(az::kAlarmReset);
    if (last_reset_ == 1 && v == 0) alarm_ = 0;  // reset on 1 -> 0
    last_reset_ = v;
  }
}

void AzEmulator::onTick(double dt) {
  std::lock_guard lock(state_mutex_);
  ModbusEmulator& s = *server_;
  if (moving_) {
    double step = speed_hz_ * dt;
    double next = std::abs(target_ - pos_) <= step ? target_ : pos_ + (target_ > pos_ ? step : -step);
    if (stall_at_ &&
        ((pos_ <= *stall_at_ && next >= *stall_at_) || (pos_ >= *stall_at_ && next <= *stall_at_))) {
      next = *stall_at_;
      alarm_ = 0x10;
      moving_ = false;
    }
    pos_ = next;
    if (pos_ == target_) moving_ = false;
  }
  std::uint16_t st = 0;
  if (alarm_ == 0 && !moving_) st |= az::kOutReady;
  if (alarm_ != 0) st |= az::kOutAlarm;
  if (moving_) st |= az::kOutMove;
  if (!moving_ && std::abs(pos_ - target_) <= 1 && alarm_ == 0) st |= az::kOutInPosition;
  s.setLocked(az::kOutputStatus, 0);
  s.setLocked(az::kOutputStatus + 1, st);
  s.set32Locked(az::kPresentAlarm, alarm_);
  s.set32Locked(az::kDefaultFeedbackPosition, static_cast<std::int32_t>(std::llround(pos_)));
}

}  // namespace metabench::testing
