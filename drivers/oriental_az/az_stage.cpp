// Oriental AZ stage glue: direct-data moves, ZHOME, STOP input, status/alarm registers.
#include "drivers/oriental_az/az_stage.h"

#include <algorithm>
#include <cmath>

#include "drivers/motion/arrival.h"
#include "drivers/transport/options.h"

namespace metabench::drivers {

AzStage::AzStage(std::string role, AzConfig config, sim::Clock& clock, Opener opener)
    : LinearStage(std::move(role), "oriental-az"),
      config_(std::move(config)),
      clock_(clock),
      opener_(std::move(opener)) {}

TravelLimits AzStage::travel() const {
  return {config_.min_mm, config_.max_mm, config_.max_speed_mm_s};
}

void AzStage::doOpen() {
  {
    auto client = opener_();
    std::lock_guard lock(lifetime_mutex_);
    client_ = std::move(client);
  }
  std::uint16_t regs[2];
  if (auto s = client_->readHolding(az::kOutputStatus, 2, regs); !s) {
    std::string why = s.error().describe();
    std::lock_guard lock(lifetime_mutex_);
    client_.reset();
    throw DeviceSetupError("AZ driver: cannot read output status (" + why +
                           "); check address, unit id, 8E1/baud");
  }
  (void)releaseInputs();
}

void AzStage::doClose() noexcept {
  stop();
  std::lock_guard lock(lifetime_mutex_);
  client_.reset();
}

Status AzStage::releaseInputs() {
  auto s = client_->writeRegister(az::kInputCommandLow, 0);
  if (s) stop_latched_ = false;
  return s;
}

Status AzStage::home() {
  if (auto s = requireReady(); !s) return s;
  if (auto s = releaseInputs(); !s) return s;
  // ZHOME is edge-triggered: pulse it.
  if (auto s = client_->writeRegister(az::kInputCommandLow, az::kInZhome); !s) return s;
  return client_->writeRegister(az::kInputCommandLow, 0);
}

Status AzStage::moveTo(double position_mm, double speed_mm_s) {
  if (auto s = requireReady(); !s) return s;
  if (auto s = motion::checkMove(travel(), position_mm, speed_mm_s); !s) return s;
  double steps = position_mm * config_.steps_per_mm;
  double hz = speed_mm_s * config_.steps_per_mm;
  if (std::abs(steps) > 2147483647.0 || hz > 4000000.0) {
    return DeviceError{Errc::kOutOfRange, "position or speed does not fit the AZ 32-bit range"};
  }
  auto st = status();
  if (!st) return st.error();
  if (st.value().alarm)
    return DeviceError{Errc::kFault, "drive in " + st.value().alarm_text + "; reset the alarm first"};
  if (stop_latched_) {
    if (auto s = releaseInputs(); !s) return s;
  }
  az::DirectData d;
  d.type = az::kAbsolute;
  d.position_steps = static_cast<std::int32_t>(std::llround(steps));
  d.speed_hz = static_cast<std::int32_t>(std::max<long long>(1, std::llround(hz)));
  long long accel = std::llround(config_.accel_mm_s2 * config_.steps_per_mm);
  d.accel = d.decel = static_cast<std::int32_t>(std::clamp<long long>(accel, 1, 1000000000));
  d.current_permille = config_.current_percent * 10;
  d.trigger = 1;
  auto regs = az::encodeDirectData(d);
  return client_->writeRegisters(az::kDirectDataStart, regs.data(), az::kDirectDataCount);
}

void AzStage::stop() noexcept {
  std::lock_guard lock(lifetime_mutex_);
  if (!client_) return;
  stop_latched_ = true;
  (void)client_->writeRegister(az::kInputCommandLow, az::kInStop);
}

Status AzStage::resetAlarm() {
  if (auto s = requireReady(); !s) return s;
  std::uint16_t one[2], zero[2];
  az::splitHighFirst(1, one);
  az::splitHighFirst(0, zero);
  if (auto s = client_->writeRegisters(az::kAlarmReset, one, 2); !s) return s;
  if (auto s = client_->writeRegisters(az::kAlarmReset, zero, 2); !s) return s;
  // Verify: the drive clears ALM-A once the cause is gone; an alarm that persists is reported.
  double deadline = clock_.now_s() + 0.5;
  for (;;) {
    auto st = status();
    if (!st) return st.error();
    if (!st.value().alarm) return okStatus();
    if (clock_.now_s() >= deadline)
      return DeviceError{Errc::kFault, "alarm persists after reset: " + st.value().alarm_text};
    clock_.sleepFor(0.002);
  }
}

Result<StageStatus> AzStage::status() {
  if (auto s = requireReady(); !s) return s.error();
  std::uint16_t regs[4];  // output status (2), present alarm (2)
  if (auto s = client_->readHolding(az::kOutputStatus, 4, regs); !s) return s.error();
  std::uint16_t pos[2];
  if (auto s = client_->readHolding(config_.feedback_position_register, 2, pos); !s) return s.error();
  az::DriveStatus d = az::decodeStatus(regs[1]);
  StageStatus st;
  st.position_mm = az::joinHighFirst(pos) / config_.steps_per_mm;
  st.moving = d.moving;
  st.homed = true;  // the ABZO sensor keeps the absolute position across power cycles
  int alarm_code = az::joinHighFirst(regs + 2);
  st.alarm = d.alarm || alarm_code != 0;
  if (st.alarm) st.alarm_text = az::describeAlarm(alarm_code);
  st.t = {clock_.now_s(), clock_.wall_ms()};
  last_in_position_ = d.in_position;
  return st;
}

std::unique_ptr<Device> createOrientalAz(const std::string& role, config::Section& o,
                                         const DriverContext& ctx) {
  AzConfig c;
  c.modbus = transport::readModbusOptions(o, 115200, transport::Parity::kEven);
  c.steps_per_mm = o.requireNumber("steps_per_mm", 1e-3, 1e7);
  c.min_mm = o.number("min_mm", c.min_mm, -100000, 100000);
  c.max_mm = o.number("max_mm", c.max_mm, -100000, 100000);
  if (c.max_mm <= c.min_mm) throw o.error("max_mm", "must be greater than min_mm");
  c.max_speed_mm_s = o.number("max_speed_mm_s", c.max_speed_mm_s, 1e-4, 100000);
  c.accel_mm_s2 = o.number("accel_mm_s2", c.accel_mm_s2, 1e-3, 1e7);
  c.current_percent = static_cast<int>(o.integer("current_percent", 100, 1, 100));
  c.feedback_position_register =
      static_cast<int>(o.integer("feedback_position_register", az::kDefaultFeedbackPosition, 0, 0xFFFE));
  auto m = c.modbus;
  return std::make_unique<AzStage>(role, c, ctx.clock, [m] { return transport::openModbus(m); });
}

}  // namespace metabench::drivers
