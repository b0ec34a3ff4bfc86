// GRBL stage glue: send-and-wait-for-ok flow control, status polling, jog cancel / feed hold stops.
#include "drivers/grbl/grbl_stage.h"

#include <chrono>
#include <cmath>

#include "drivers/motion/arrival.h"
#include "drivers/transport/options.h"

namespace metabench::drivers {

GrblStage::GrblStage(std::string role, GrblConfig config, sim::Clock& clock, Opener opener)
    : LinearStage(std::move(role), "grbl"),
      config_(std::move(config)),
      clock_(clock),
      opener_(std::move(opener)) {}

TravelLimits GrblStage::travel() const {
  return {config_.min_mm, config_.max_mm, config_.max_speed_mm_s};
}

Status GrblStage::writeBytes(std::string_view bytes) {
  std::lock_guard lock(write_mutex_);
  if (!stream_) return DeviceError{Errc::kNotReady, "stage is not open"};
  return stream_->writeText(bytes, config_.timeout_ms);
}

void GrblStage::noteAsync(const grbl::Line& line) {
  if (line.kind == grbl::Line::Kind::kAlarm) {
    last_alarm_ = grbl::describeAlarm(line.code);
    homed_ = false;
    homing_ = false;
  }
  if (line.kind == grbl::Line::Kind::kError && homing_) {  // $H refused (error:5 homing disabled)
    last_alarm_ = "homing refused: " + grbl::describeError(line.code);
    homing_ = false;
  }
  if (line.kind == grbl::Line::Kind::kWelcome) homing_ = false;  // the controller was reset
}

Status GrblStage::command(const std::string& line) {
  if (auto s = writeBytes(line); !s) return s;
  std::string name = line.substr(0, line.size() - 1);
  // One overall deadline: pushed messages (status reports, [MSG:...]) must not keep the wait alive.
  auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(config_.timeout_ms);
  for (;;) {
    auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0)
      return DeviceError{Errc::kTimeout,
                         "'" + name + "': no ok within " + std::to_string(config_.timeout_ms) + " ms"};
    auto text = lines_->readLine(static_cast<int>(left.count()));
    if (!text) {
      if (text.error().code == Errc::kProtocol) continue;
      return DeviceError{text.error().code, "'" + name + "': " + text.error().detail};
    }
    grbl::Line l = grbl::parseLine(text.value());
    switch (l.kind) {
      case grbl::Line::Kind::kOk:
        return okStatus();
      case grbl::Line::Kind::kError: {
        Errc code = l.code == 15 ? Errc::kOutOfRange : (l.code == 9 ? Errc::kFault : Errc::kProtocol);
        return DeviceError{code, "'" + name + "' refused: " + grbl::describeError(l.code)};
      }
      case grbl::Line::Kind::kAlarm:
        noteAsync(l);
        return DeviceError{Errc::kFault, last_alarm_};
      default:
        noteAsync(l);
        break;  // status reports, messages, the welcome banner
    }
  }
}

Result<grbl::StatusReport> GrblStage::query() {
  if (auto s = writeBytes(std::string_view(&grbl::kStatusQuery, 1)); !s) return s.error();
  auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(config_.timeout_ms);
  std::string garbage;
  for (;;) {
    auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    auto text = lines_->readLine(static_cast<int>(left.count()));
    if (!text) {
      if (text.error().code == Errc::kProtocol) {
        garbage = text.error().detail;
        continue;
      }
      if (text.error().code == Errc::kTimeout) break;
      return text.error();
    }
    grbl::Line l = grbl::parseLine(text.value());
    if (l.kind == grbl::Line::Kind::kStatus) {
      last_state_ = l.status.state;
      return l.status;
    }
    if (l.kind == grbl::Line::Kind::kInvalid) garbage = "'" + text.value() + "' (" + l.text + ")";
    noteAsync(l);
  }
  if (!garbage.empty())
    return DeviceError{Errc::kProtocol, "no status report, only garbage such as " + garbage};
  return DeviceError{Errc::kTimeout, "no status report within " + std::to_string(config_.timeout_ms) + " ms"};
}

void GrblStage::doOpen() {
  if (grbl::axisIndex(config_.axis) < 0) throw DeviceSetupError("axis must be X, Y or Z");
  stream_ = opener_();
  lines_ = std::make_unique<transport::LineReader>(*stream_, "\n", "\r", 128);
  homed_ = !config_.homing_required;
  homing_ = false;
  last_alarm_.clear();
  // Opening the USB port resets most Arduino boards: the welcome banner may arrive now; skip it.
  lines_->clear();
  auto st = query();
  if (!st) {
    std::string why = st.error().describe();
    lines_.reset();
    stream_.reset();
    throw DeviceSetupError("GRBL: no status report in reply to '?' (" + why +
                           "); check port and 115200 baud");
  }
}

void GrblStage::doClose() noexcept {
  stop();
  lines_.reset();
  std::lock_guard lock(write_mutex_);
  stream_.reset();
}

Status GrblStage::home() {
  if (auto s = requireReady(); !s) return s;
  // $H answers ok only when homing is done: send it, and let status() follow the Home state.
  if (auto s = writeBytes("$H\n"); !s) return s;
  homing_ = true;
  homed_ = false;
  last_alarm_.clear();
  return okStatus();
}

Status GrblStage::moveTo(double position_mm, double speed_mm_s) {
  if (auto s = requireReady(); !s) return s;
  if (auto s = motion::checkMove(travel(), position_mm, speed_mm_s); !s) return s;
  if (!homed_) return DeviceError{Errc::kNotReady, "stage is not homed: run home() ($H) first"};
  auto st = query();
  if (!st) return st.error();
  if (st.value().state == "Alarm") return DeviceError{Errc::kFault, "controller in Alarm: " + last_alarm_};
  if (st.value().state == "Hold") {
    // A G1 move stopped by feed hold: flush the planner with a soft reset (position is kept when halted).
    if (auto s = writeBytes(std::string_view(&grbl::kSoftReset, 1)); !s) return s;
    clock_.sleepFor(0.05);
    lines_->clear();
  }
  double feed = speed_mm_s * 60.0;
  std::string line = config_.use_jog ? grbl::encodeJog(config_.axis, position_mm, feed)
                                     : grbl::encodeLinearMove(config_.axis, position_mm, feed);
  return command(line);
}

void GrblStage::stop() noexcept {
  if (config_.use_jog) {
    const char cancel = static_cast<char>(grbl::kJogCancel);
    (void)writeBytes(std::string_view(&cancel, 1));
  } else {
    (void)writeBytes(std::string_view(&grbl::kFeedHold, 1));
  }
}

Result<StageStatus> GrblStage::status() {
  if (auto s = requireReady(); !s) return s.error();
  auto r = query();
  if (!r) return r.error();
  const grbl::StatusReport& rep = r.value();
  StageStatus st;
  int i = grbl::axisIndex(config_.axis);
  st.position_mm = rep.position_mm[i];
  if (!rep.machine_position && rep.work_offset_mm) st.position_mm += (*rep.work_offset_mm)[i];
  const std::string& s = rep.state;
  st.moving = s == "Run" || s == "Jog" || s == "Home" || (s == "Hold" && rep.substate == 1);
  if (homing_ && s == "Idle") {
    homing_ = false;
    homed_ = true;
  }
  st.homed = homed_;
  st.alarm = s == "Alarm" || s == "Door";
  if (st.alarm)
    st.alarm_text = s == "Door" ? "safety door open" : (last_alarm_.empty() ? "Alarm state" : last_alarm_);
  st.t = {clock_.now_s(), clock_.wall_ms()};
  return st;
}

std::unique_ptr<Device> createGrbl(const std::string& role, config::Section& o, const DriverContext& ctx) {
  GrblConfig c;
  c.serial = transport::readSerialOptions(o, 115200);
  std::string axis = o.choice("axis", "X", {"X", "Y", "Z"});
  c.axis = axis[0];
  c.min_mm = o.number("min_mm", c.min_mm, -10000, 10000);
  c.max_mm = o.number("max_mm", c.max_mm, -10000, 10000);
  if (c.max_mm <= c.min_mm) throw o.error("max_mm", "must be greater than min_mm");
  c.max_speed_mm_s = o.number("max_speed_mm_s", c.max_speed_mm_s, 1e-4, 10000);
  c.use_jog = o.boolean("use_jog", true);
  c.homing_required = o.boolean("homing_required", true);
  c.timeout_ms = static_cast<int>(o.integer("timeout_ms", c.timeout_ms, 10, 10000));
  auto serial = c.serial;
  return std::make_unique<GrblStage>(role, c, ctx.clock, [serial] { return transport::openSerial(serial); });
}

}  // namespace metabench::drivers
