// Zaber ASCII emulator.
#include "tests/drivers/emulators/zaber_emulator.h"

#include <cmath>
#include <cstdio>
#include <sstream>
#include <vector>

#include "drivers/zaber/zaber_protocol.h"

namespace metabench::testing {

ZaberEmulator::ZaberEmulator(int device, double max_steps)
    : PtyEmulator("\r\n"), device_(device), answer_as_(device), max_steps_(max_steps) {
  last_tick_ = std::chrono::steady_clock::now();
  start(1);
}

ZaberEmulator::~ZaberEmulator() {
  stopThread();
}

void ZaberEmulator::setChecksums(bool on) {
  std::lock_guard lock(state_mutex_);
  checksums_ = on;
}
void ZaberEmulator::setChatty(bool on) {
  std::lock_guard lock(state_mutex_);
  chatty_ = on;
}
void ZaberEmulator::setHomed(bool homed) {
  std::lock_guard lock(state_mutex_);
  if (homed) {
    flags_.erase("WR");
  } else {
    flags_.insert("WR");
  }
}
void ZaberEmulator::stallAt(std::optional<double> steps) {
  std::lock_guard lock(state_mutex_);
  stall_at_ = steps;
}
void ZaberEmulator::answerAsDevice(int device) {
  std::lock_guard lock(state_mutex_);
  answer_as_ = device;
}
void ZaberEmulator::setSerialNumber(const std::string& serial) {
  std::lock_guard lock(state_mutex_);
  serial_ = serial;
}
double ZaberEmulator::positionSteps() {
  std::lock_guard lock(state_mutex_);
  return pos_;
}
void ZaberEmulator::setPositionSteps(double steps) {
  std::lock_guard lock(state_mutex_);
  pos_ = steps;
}
bool ZaberEmulator::busy() {
  std::lock_guard lock(state_mutex_);
  return moving_;
}
std::set<std::string> ZaberEmulator::flags() {
  std::lock_guard lock(state_mutex_);
  return flags_;
}

std::string ZaberEmulator::topFlag() const {
  // Faults first, then warnings, then notices.
  for (char cls : {'F', 'W', 'N'}) {
    for (const auto& f : flags_) {
      if (f[0] == cls) return f;
    }
  }
  return "--";
}

void ZaberEmulator::send(int axis, const std::string& id, bool ok, const std::string& data) {
  char head[32];
  std::snprintf(head, sizeof head, "%02d %d", answer_as_, axis);
  std::string body = head;
  if (!id.empty()) body += " " + id;
  body += std::string(ok ? " OK " : " RJ ") + (moving_ ? "BUSY " : "IDLE ") + topFlag() + " " + data;
  if (chatty_) {
    char alert[48];
    std::snprintf(alert, sizeof alert, "!%02d %d IDLE --\r\n#%02d %d %s note\r\n", answer_as_, axis,
                  answer_as_, axis, id.empty() ? "--" : id.c_str());
    reply(alert);
  }
  std::string out = "@" + body;
  if (checksums_) {
    char cc[4];
    std::snprintf(cc, sizeof cc, ":%02X", drivers::zaber::checksum(body));
    out += cc;
  }
  reply(out + "\r\n");
}

void ZaberEmulator::onLine(const std::string& raw) {
  if (raw.empty() || raw[0] != '/') return;
  std::string body = raw.substr(1);
  if (auto colon = body.rfind(':'); colon != std::string::npos && colon + 3 == body.size()) {
    unsigned cc = 0;
    std::sscanf(body.c_str() + colon + 1, "%2X", &cc);
    if (drivers::zaber::checksum(body.substr(0, colon)) != cc) return;  // devices drop bad packets
    body = body.substr(0, colon);
  } else if (checksums_) {
    // A device with checksums on still accepts packets without one.
  }
  std::istringstream in(body);
  std::vector<std::string> w;
  for (std::string t; in >> t;) w.push_back(t);
  int dev = w.size() > 0 ? std::atoi(w[0].c_str()) : 0;
  int axis = w.size() > 1 ? std::atoi(w[1].c_str()) : 0;
  if (dev != 0 && dev != device_) return;  // addressed to another device on the chain
  std::size_t k = 2;
  std::string id;
  if (w.size() > k && std::isdigit(static_cast<unsigned char>(w[k][0]))) id = w[k++];
  std::string cmd;
  for (; k < w.size(); ++k) cmd += (cmd.empty() ? "" : " ") + w[k];
  auto num = [&](const std::string& prefix) { return std::atof(cmd.c_str() + prefix.size()); };
  auto startMove = [&](double target) {
    target_ = target;
    speed_ = maxspeed_ / drivers::zaber::kSpeedUnitsPerMicrostepPerS;
    moving_ = std::abs(target_ - pos_) > 0.5;
    flags_.erase("NI");
  };
  char pos[32];
  std::snprintf(pos, sizeof pos, "%.0f", std::round(pos_));
  if (cmd.empty()) return send(axis, id, true, "0");
  if (cmd == "get pos") return send(axis, id, true, pos);
  if (cmd == "get system.serial") {
    if (serial_.empty()) return send(axis, id, false, "BADCOMMAND");
    if (axis != 0) return send(axis, id, false, "DEVICEONLY");  // a device setting, not an axis one
    return send(axis, id, true, serial_);
  }
  if (cmd == "home") {
    flags_.erase("FS");
    homing_ = true;
    startMove(0);
    moving_ = true;
    return send(axis, id, true, "0");
  }
  if (cmd == "stop") {
    if (moving_) flags_.insert("NI");
    moving_ = false;
    homing_ = false;
    return send(axis, id, true, "0");
  }
  if (cmd == "warnings") {
    std::string data;
    char n[8];
    std::snprintf(n, sizeof n, "%02zu", flags_.size());
    data = n;
    for (const auto& f : flags_) data += " " + f;
    return send(axis, id, true, data);
  }
  if (cmd == "warnings clear") {
    for (auto it = flags_.begin(); it != flags_.end();) it = (*it == "WR") ? std::next(it) : flags_.erase(it);
    return send(axis, id, true, "0");
  }
  if (cmd.rfind("set maxspeed ", 0) == 0) {
    double v = num("set maxspeed ");
    if (v <= 0) return send(axis, id, false, "BADDATA");
    maxspeed_ = v;
    return send(axis, id, true, "0");
  }
  if (cmd.rfind("move abs ", 0) == 0 || cmd.rfind("move rel ", 0) == 0) {
    bool rel = cmd[5] == 'r';
    double v = num("move abs ");
    double target = rel ? pos_ + v : v;
    if (flags_.count("FS")) return send(axis, id, false, "STATUSBUSY");
    if (target < 0 || target > max_steps_) return send(axis, id, false, "BADDATA");
    startMove(target);
    return send(axis, id, true, "0");
  }
  send(axis, id, false, "BADCOMMAND");
}

void ZaberEmulator::onTick() {
  auto now = std::chrono::steady_clock::now();
  double dt = std::chrono::duration<double>(now - last_tick_).count();
  last_tick_ = now;
  if (!moving_) return;
  double step = speed_ * dt;
  double dir = target_ > pos_ ? 1 : -1;
  double next = std::abs(target_ - pos_) <= step ? target_ : pos_ + dir * step;
  if (stall_at_ &&
      ((pos_ <= *stall_at_ && next >= *stall_at_) || (pos_ >= *stall_at_ && next <= *stall_at_))) {
    pos_ = *stall_at_;
    moving_ = false;
    flags_.insert("FS");
    return;
  }
  pos_ = next;
  if (pos_ == target_) {
    moving_ = false;
    if (homing_) {
      homing_ = false;
      flags_.erase("WR");
    }
  }
}

}  // namespace metabench::testing
