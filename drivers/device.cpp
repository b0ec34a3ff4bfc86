// Device lifecycle, enforced in one place.
#include "drivers/device.h"

namespace metabench::drivers {

const char* errcName(Errc code) {
  switch (code) {
    case Errc::kTimeout: return "timeout";
    case Errc::kIo: return "io";
    case Errc::kProtocol: return "protocol";
    case Errc::kOutOfRange: return "out-of-range";
    case Errc::kNotReady: return "not-ready";
    case Errc::kFault: return "fault";
  }
  return "unknown";
}

const char* deviceStateName(DeviceState state) {
  switch (state) {
    case DeviceState::kClosed: return "closed";
    case DeviceState::kReady: return "ready";
    case DeviceState::kFaulted: return "faulted";
  }
  return "unknown";
}

Device::Device(std::string name, std::string driver) : name_(std::move(name)), driver_(std::move(driver)) {}

std::string Device::lastError() const {
  std::lock_guard lock(error_mutex_);
  return last_error_;
}

std::string Device::serialNumber() const {
  std::lock_guard lock(error_mutex_);
  return reported_serial_.empty() ? configured_serial_ : reported_serial_;
}

void Device::setConfiguredSerial(std::string serial) {
  std::lock_guard lock(error_mutex_);
  configured_serial_ = std::move(serial);
}

void Device::setReportedSerial(std::string serial) {
  std::lock_guard lock(error_mutex_);
  reported_serial_ = std::move(serial);
}

void Device::open() {
  DeviceState s = state_.load();
  if (s == DeviceState::kReady) return;
  if (s == DeviceState::kFaulted) {
    throw DeviceSetupError(name_ + ": device is faulted (" + lastError() + "); close it before reopening");
  }
  try {
    doOpen();
  } catch (const DeviceSetupError&) {
    throw;
  } catch (const std::exception& e) {
    throw DeviceSetupError(name_ + " (" + driver_ + "): " + e.what());
  }
  std::string configured, reported;
  {
    std::lock_guard lock(error_mutex_);
    configured = configured_serial_;
    reported = reported_serial_;
  }
  if (!configured.empty() && !reported.empty() && configured != reported) {
    doClose();
    throw DeviceSetupError(name_ + " (" + driver_ + "): the instrument reports serial number '" + reported +
                           "', the config names '" + configured + "' (another instrument on this port?)");
  }
  state_ = DeviceState::kReady;
}

void Device::close() noexcept {
  if (state_.load() == DeviceState::kClosed) return;
  doClose();
  state_ = DeviceState::kClosed;
}

std::string DeviceError::describe() const {
  static const char* hex = "0123456789abcdef";
  std::string out = std::string(errcName(code)) + ": ";
  out.reserve(out.size() + detail.size());
  for (char ch : detail) {
    const auto b = static_cast<unsigned char>(ch);
    if (b >= 0x20 && b < 0x7f) {
      out += ch;
    } else {
      out += "\\x";
      out += hex[b >> 4];
      out += hex[b & 0xf];
    }
  }
  return out;
}

void Device::markFaulted(const DeviceError& error) noexcept {
  {
    std::lock_guard lock(error_mutex_);
    last_error_ = error.describe();
  }
  if (state_.load() == DeviceState::kReady) state_ = DeviceState::kFaulted;
}

Status Device::requireReady() const {
  DeviceState s = state_.load();
  if (s == DeviceState::kReady) return okStatus();
  return DeviceError{Errc::kNotReady, name_ + " is " + deviceStateName(s)};
}

}  // namespace metabench::drivers
