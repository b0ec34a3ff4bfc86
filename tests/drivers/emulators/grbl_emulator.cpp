// GRBL 1.1 emulator.
#include "tests/drivers/emulators/grbl_emulator.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace metabench::testing {

GrblEmulator::GrblEmulator(double max_travel_mm, bool start_in_alarm)
    : PtyEmulator("\n\r"), max_travel_mm_(max_travel_mm), state_(start_in_alarm ? "Alarm" : "Idle") {
  last_tick_ = std::chrono::steady_clock::now();
  start(1);
}

GrblEmulator::~GrblEmulator() {
  stopThread();
}

double GrblEmulator::positionMm() {
  std::lock_guard lock(state_mutex_);
  return pos_;
}
std::string GrblEmulator::state() {
  std::lock_guard lock(state_mutex_);
  return state_;
}
void GrblEmulator::alarmAt(double mm) {
  std::lock_guard lock(state_mutex_);
  alarm_at_ = mm;
}
void GrblEmulator::setPositionMm(double mm) {
  std::lock_guard lock(state_mutex_);
  pos_ = mm;
}

void GrblEmulator::statusReport() {
  char buf[96];
  std::string st = state_;
  if (substate_ >= 0) st += ":" + std::to_string(substate_);
  std::snprintf(buf, sizeof buf, "<%s|MPos:%.3f,0.000,0.000|FS:%.0f,0>\r\n", st.c_str(), pos_,
                speed_mm_s_ * 60);
  reply(buf);
}

void GrblEmulator::startMotion(double target, double feed, const std::string& state) {
  target_ = target;
  speed_mm_s_ = feed / 60.0;
  state_ = state;
  substate_ = -1;
}

bool GrblEmulator::onByte(std::uint8_t b) {
  switch (b) {
    case '?':
      statusReport();
      return true;
    case '!':
      if (state_ == "Run" || state_ == "Jog") {
        if (state_ == "Jog") {  // a hold during a jog cancels the jog
          state_ = "Idle";
        } else {
          state_ = "Hold";
          substate_ = 0;
        }
        speed_mm_s_ = 0;
      }
      return true;
    case '~':
      if (state_ == "Hold") {
        state_ = "Run";
        substate_ = -1;
      }
      return true;
    case 0x85:
      if (state_ == "Jog") {
        state_ = "Idle";
        speed_mm_s_ = 0;
      }
      return true;
    case 0x18: {
      bool moving = state_ == "Run" || state_ == "Jog" || state_ == "Home";
      speed_mm_s_ = 0;
      state_ = moving ? "Alarm" : (state_ == "Alarm" ? "Alarm" : "Idle");
      substate_ = -1;
      ok_pending_ = false;
      reply("\r\nGrbl 1.1h ['$' for help]\r\n");
      if (moving) reply("ALARM:3\r\n");
      return true;
    }
    default:
      return false;
  }
}

void GrblEmulator::onLine(const std::string& raw) {
  std::string line = raw;
  while (!line.empty() && line.back() == ' ') line.pop_back();
  if (line.empty()) return reply("ok\r\n");
  if (line == "$H") {
    state_ = "Home";
    target_ = 0;
    speed_mm_s_ = 50;
    ok_pending_ = true;
    return;
  }
  if (line == "$X") {
    if (state_ == "Alarm") state_ = "Idle";
    return reply("[MSG:Caution: Unlocked]\r\nok\r\n");
  }
  bool jog = line.rfind("$J=", 0) == 0;
  bool g1 = line.find("G1") != std::string::npos;
  if (jog || g1) {
    if (state_ == "Alarm") return reply("error:9\r\n");
    auto x = line.find('X');
    auto f = line.find('F');
    if (x == std::string::npos || f == std::string::npos) return reply(jog ? "error:16\r\n" : "error:20\r\n");
    double target = std::atof(line.c_str() + x + 1);
    double feed = std::atof(line.c_str() + f + 1);
    if (feed <= 0) return reply("error:16\r\n");
    if (target < 0 || target > max_travel_mm_) return reply(jog ? "error:15\r\n" : "error:20\r\n");
    startMotion(target, feed, jog ? "Jog" : "Run");
    return reply("ok\r\n");
  }
  reply("error:20\r\n");
}

void GrblEmulator::onTick() {
  auto now = std::chrono::steady_clock::now();
  double dt = std::chrono::duration<double>(now - last_tick_).count();
  last_tick_ = now;
  if (state_ != "Run" && state_ != "Jog" && state_ != "Home") return;
  double step = speed_mm_s_ * dt;
  double next = std::abs(target_ - pos_) <= step ? target_ : pos_ + (target_ > pos_ ? step : -step);
  if (alarm_at_ >= 0 &&
      ((pos_ <= alarm_at_ && next >= alarm_at_) || (pos_ >= alarm_at_ && next <= alarm_at_))) {
    pos_ = alarm_at_;
    state_ = "Alarm";
    speed_mm_s_ = 0;
    reply("ALARM:1\r\n");
    return;
  }
  pos_ = next;
  if (pos_ == target_) {
    if (state_ == "Home" && ok_pending_) {
      ok_pending_ = false;
      reply("ok\r\n");
    }
    state_ = "Idle";
    speed_mm_s_ = 0;
  }
}

}  // namespace metabench::testing
