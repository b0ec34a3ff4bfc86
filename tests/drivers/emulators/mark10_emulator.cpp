// Mark-10 emulator.
#include "tests/drivers/emulators/mark10_emulator.h"

#include <cmath>
#include <cstdio>

namespace metabench::testing {

using drivers::mark10::Unit;

Mark10Emulator::Mark10Emulator(Unit start_unit)
    : PtyEmulator("\r\n"), unit_(start_unit), force_([](double) { return 0.0; }) {
  t0_ = std::chrono::steady_clock::now();
  start(1);
}

Mark10Emulator::~Mark10Emulator() {
  stopThread();
}

double Mark10Emulator::elapsed() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
}

void Mark10Emulator::setForce(std::function<double(double)> f) {
  std::lock_guard lock(state_mutex_);
  force_ = std::move(f);
}
void Mark10Emulator::setForceN(double f) {
  setForce([f](double) { return f; });
}
Unit Mark10Emulator::unit() {
  std::lock_guard lock(state_mutex_);
  return unit_;
}
void Mark10Emulator::ignoreUnitCommands(bool on) {
  std::lock_guard lock(state_mutex_);
  ignore_units_ = on;
}
void Mark10Emulator::sendUnitText(const std::string& text) {
  std::lock_guard lock(state_mutex_);
  unit_text_ = text;
}
void Mark10Emulator::streamSequence(double lines_per_s) {
  std::lock_guard lock(state_mutex_);
  sequence_per_s_ = lines_per_s;
  sequence_start_s_ = elapsed();
  streamed_ = 0;
}
void Mark10Emulator::setSerialNumber(const std::string& serial) {
  std::lock_guard lock(state_mutex_);
  serial_ = serial;
}
int Mark10Emulator::aoutRate() {
  std::lock_guard lock(state_mutex_);
  return aout_;
}
double Mark10Emulator::tareN() {
  std::lock_guard lock(state_mutex_);
  return tare_n_;
}

std::string Mark10Emulator::formatReading() {
  double n = force_(elapsed()) - tare_n_;
  double v = n / drivers::mark10::newtonsPer(unit_);
  char buf[64];
  // Resolution like a 500 N gauge: 0.1 N, 0.02 lbF ... : 3 decimals is enough for every unit here.
  std::snprintf(buf, sizeof buf, "%.3f", v);
  std::string s = buf;
  if (s == "-0.000") s = "0.000";
  if (full_) s += " " + (unit_text_.empty() ? std::string(drivers::mark10::unitName(unit_)) : unit_text_);
  return s + "\r\n";
}

void Mark10Emulator::onLine(const std::string& raw) {
  std::string line;
  for (char c : raw) line.push_back(static_cast<char>(std::toupper(static_cast<unsigned char>(c))));
  if (line == "?" || line == "?C") {
    reply(formatReading());
    return;
  }
  if (line == "Z") {
    tare_n_ = force_(elapsed());
    return;
  }
  if (line == "RS") {
    reply(serial_.empty() ? std::string("*10\r\n") : serial_ + "\r\n");
    return;
  }
  if (line == "FULL") {
    full_ = true;
    return;
  }
  if (line == "NUM") {
    full_ = false;
    return;
  }
  if (line.rfind("AOUT", 0) == 0) {
    aout_ = std::atoi(line.c_str() + 4);
    next_stream_s_ = elapsed();
    return;
  }
  static const std::pair<const char*, Unit> kUnits[] = {
      {"LB", Unit::kLbf}, {"OZ", Unit::kOzf}, {"KG", Unit::kKgf}, {"G", Unit::kGf},
      {"N", Unit::kN},    {"MN", Unit::kMn},  {"KN", Unit::kKn}};
  for (auto& [cmd, u] : kUnits) {
    if (line == cmd) {
      if (!ignore_units_) unit_ = u;
      return;  // setting commands are not acknowledged
    }
  }
  reply("*10\r\n");
}

void Mark10Emulator::onTick() {
  if (aout_ <= 0) return;
  if (sequence_per_s_ > 0) {
    long due = static_cast<long>((elapsed() - sequence_start_s_) * sequence_per_s_);
    std::string batch;
    for (long seq = streamed_.load(); seq < due; ++seq) {
      char buf[48];
      std::snprintf(buf, sizeof buf, "%ld.000 N\r\n", seq % 1000000);
      batch += buf;
    }
    if (!batch.empty() && sendRaw(batch)) streamed_ = due;
    return;
  }
  double now = elapsed();
  while (next_stream_s_ <= now) {
    sendRaw(formatReading());
    streamed_.fetch_add(1);
    next_stream_s_ += 1.0 / aout_;
  }
}

}  // namespace metabench::testing
