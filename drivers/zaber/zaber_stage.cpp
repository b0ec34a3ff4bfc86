// Zaber stage glue: message-id matched transactions, status with warning flags, checked moves.
#include "drivers/zaber/zaber_stage.h"

#include <charconv>
#include <chrono>
#include <cmath>

#include "drivers/motion/arrival.h"
#include "drivers/transport/options.h"

namespace metabench::drivers {

ZaberStage::ZaberStage(std::string role, ZaberConfig config, sim::Clock& clock, Opener opener)
    : LinearStage(std::move(role), "zaber"),
      config_(std::move(config)),
      clock_(clock),
      opener_(std::move(opener)) {}

TravelLimits ZaberStage::travel() const {
  return {config_.min_mm, config_.max_mm, config_.max_speed_mm_s};
}

Status ZaberStage::writeLine(const std::string& line) {
  std::lock_guard lock(write_mutex_);
  if (!stream_) return DeviceError{Errc::kNotReady, "stage is not open"};
  return stream_->writeText(line, config_.timeout_ms);
}

DeviceError ZaberStage::rejection(const std::string& command, const zaber::Message& m) const {
  Errc code = Errc::kFault;
  if (m.data == "BADDATA") code = Errc::kOutOfRange;
  if (m.data == "BADCOMMAND" || m.data == "BADAXIS" || m.data == "BADMESSAGEID") code = Errc::kProtocol;
  return {code, "'" + command + "' rejected: " + m.data +
                    (m.warning != "--" ? " (" + zaber::describeFlag(m.warning) + ")" : "")};
}

Result<zaber::Message> ZaberStage::transact(const std::string& command, int axis) {
  if (axis < 0) axis = config_.axis;
  int id = next_id_.fetch_add(1) % 100;
  if (auto s = writeLine(zaber::encodeCommand(config_.device, axis, id, command, config_.checksum)); !s) {
    return s.error();
  }
  // I/O deadlines are wall time (steady clock), whatever clock timestamps the readings.
  auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(config_.timeout_ms);
  std::string foreign;
  for (;;) {
    auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    // Past the deadline: one last non-blocking look, so a stream of foreign lines cannot extend the wait.
    bool last = left.count() <= 0;
    auto line = lines_->readLine(last ? 0 : static_cast<int>(left.count()));
    if (line && last) {
      auto parsed = zaber::parseMessage(line.value(), true, config_.checksum);
      const auto& m = parsed.message;
      if (!(m && m->type == '@' && m->device == config_.device && m->id == id)) {
        line = DeviceError{Errc::kTimeout, "deadline passed"};
      }
    }
    if (!line) {
      if (line.error().code == Errc::kTimeout) {
        if (!foreign.empty())
          return DeviceError{Errc::kProtocol, "'" + command + "': only foreign replies: " + foreign};
        return DeviceError{Errc::kTimeout, "'" + command + "': no reply from device " +
                                               std::to_string(config_.device) + " within " +
                                               std::to_string(config_.timeout_ms) + " ms"};
      }
      if (line.error().code == Errc::kProtocol) continue;  // overlong garbage: skipped, keep waiting
      return line.error();
    }
    auto parsed = zaber::parseMessage(line.value(), true, config_.checksum);
    if (!parsed.message) {
      foreign = "'" + line.value() + "' (" + parsed.problem + ")";
      continue;
    }
    const zaber::Message& m = *parsed.message;
    if (m.type != '@') continue;  // info and alerts
    if (m.device != config_.device || (m.axis != axis && m.axis != 0) || m.id != id) {
      foreign = "'" + line.value() + "'";
      continue;  // a stale reply (e.g. to stop()) or another device on the chain
    }
    if (m.rejected) return rejection(command, m);
    return m;
  }
}

void ZaberStage::doOpen() {
  stream_ = opener_();
  lines_ = std::make_unique<transport::LineReader>(*stream_, "\n", "\r", 256);
  lines_->clear();
  auto r = transact("get pos");
  if (!r) {
    std::string why = r.error().describe();
    lines_.reset();
    stream_.reset();
    throw DeviceSetupError("zaber device " + std::to_string(config_.device) + " axis " +
                           std::to_string(config_.axis) + ": no valid reply to 'get pos' (" + why +
                           "); check port, 115200 baud, address");
  }
  // Its serial number, for the calibration certificates: the device-scope setting system.serial (axis 0).
  // Firmware that does not know it rejects the command; then the config's `serial` stands.
  if (auto serial = transact("get system.serial", 0); serial) {
    const std::string& digits = serial.value().data;
    bool number = !digits.empty() && digits.find_first_not_of("0123456789") == std::string::npos;
    if (number && digits != "0") setReportedSerial(digits);
  }
}

void ZaberStage::doClose() noexcept {
  stop();
  lines_.reset();
  std::lock_guard lock(write_mutex_);
  stream_.reset();
}

Status ZaberStage::home() {
  if (auto s = requireReady(); !s) return s;
  auto r = transact("home");
  if (!r) return r.error();
  return okStatus();
}

Status ZaberStage::moveTo(double position_mm, double speed_mm_s) {
  if (auto s = requireReady(); !s) return s;
  if (auto s = motion::checkMove(travel(), position_mm, speed_mm_s); !s) return s;
  auto st = status();
  if (!st) return st.error();
  if (st.value().alarm) return DeviceError{Errc::kFault, "stage reports " + st.value().alarm_text};
  if (!st.value().homed) return DeviceError{Errc::kNotReady, "stage is not homed (WR): home it first"};
  long long steps = std::llround(position_mm / config_.mm_per_step);
  long long speed = std::llround(speed_mm_s / config_.mm_per_step * zaber::kSpeedUnitsPerMicrostepPerS);
  if (speed < 1) speed = 1;
  if (auto r = transact("set maxspeed " + std::to_string(speed)); !r) return r.error();
  if (auto r = transact("move abs " + std::to_string(steps)); !r) return r.error();
  return okStatus();
}

Status ZaberStage::moveBy(double delta_mm, double speed_mm_s) {
  if (auto s = requireReady(); !s) return s;
  auto st = status();
  if (!st) return st.error();
  return moveTo(st.value().position_mm + delta_mm, speed_mm_s);
}

void ZaberStage::stop() noexcept {
  // Any state: a stop must always be attempted. The reply is matched by nobody and skipped later.
  int id = next_id_.fetch_add(1) % 100;
  (void)writeLine(zaber::encodeCommand(config_.device, config_.axis, id, "stop", config_.checksum));
}

Status ZaberStage::clearWarnings() {
  if (auto s = requireReady(); !s) return s;
  auto r = transact("warnings clear");
  if (!r) return r.error();
  return okStatus();
}

Result<StageStatus> ZaberStage::status() {
  if (auto s = requireReady(); !s) return s.error();
  auto r = transact("get pos");
  if (!r) return r.error();
  const zaber::Message& m = r.value();
  long long steps = 0;
  auto [p, ec] = std::from_chars(m.data.data(), m.data.data() + m.data.size(), steps);
  if (ec != std::errc() || p != m.data.data() + m.data.size()) {
    return DeviceError{Errc::kProtocol, "position '" + m.data + "' is not an integer"};
  }
  StageStatus st;
  st.position_mm = static_cast<double>(steps) * config_.mm_per_step;
  st.moving = m.busy;
  st.homed = true;
  st.t = {clock_.now_s(), clock_.wall_ms()};
  if (m.warning != "--") {
    // The reply shows only the highest-priority flag: fetch them all.
    std::vector<std::string> flags{m.warning};
    if (auto w = transact("warnings"); w) {
      auto all = zaber::parseWarningList(w.value().data);
      if (!all.empty()) flags = all;
    }
    for (const auto& f : flags) {
      if (zaber::isNotHomed(f)) st.homed = false;
      if (zaber::isFault(f)) {
        st.alarm = true;
        st.alarm_text += (st.alarm_text.empty() ? "" : "; ") + zaber::describeFlag(f);
      }
    }
  }
  last_position_mm_ = st.position_mm;
  return st;
}

std::unique_ptr<Device> createZaber(const std::string& role, config::Section& o, const DriverContext& ctx) {
  ZaberConfig c;
  c.serial = transport::readSerialOptions(o, 115200);
  c.device = static_cast<int>(o.integer("device", 1, 1, 99));
  c.axis = static_cast<int>(o.integer("axis", 1, 1, 9));
  c.mm_per_step = o.number("mm_per_step", c.mm_per_step, 1e-9, 1);
  c.min_mm = o.number("min_mm", c.min_mm, -10000, 10000);
  c.max_mm = o.number("max_mm", c.max_mm, -10000, 10000);
  if (c.max_mm <= c.min_mm) throw o.error("max_mm", "must be greater than min_mm");
  c.max_speed_mm_s = o.number("max_speed_mm_s", c.max_speed_mm_s, 1e-4, 10000);
  c.checksum = o.boolean("checksum", false);
  c.timeout_ms = static_cast<int>(o.integer("timeout_ms", c.timeout_ms, 10, 10000));
  auto serial = c.serial;
  return std::make_unique<ZaberStage>(role, c, ctx.clock, [serial] { return transport::openSerial(serial); });
}

}  // namespace metabench::drivers
