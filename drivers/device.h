// The common base of every device: identity and an explicit lifecycle.
//
//        open()            runtime error (markFaulted)
//  Closed ──────► Ready ─────────────────────────► Faulted
//    ▲              │                                 │
//    └──── close() ─┴──────────── close() ────────────┘
//
// open() from Ready is a no-op; open() from Faulted is refused (close first: a reconnect is close + open).
// Runtime calls on a device that is not Ready return Errc::kNotReady without touching the hardware.
#pragma once

#include <atomic>
#include <mutex>
#include <stdexcept>
#include <string>

#include "drivers/result.h"

namespace metabench::drivers {

enum class DeviceState { kClosed, kReady, kFaulted };
const char* deviceStateName(DeviceState state);

// Thrown by open() and by factories: the device cannot be set up (port missing, no reply, bad options).
class DeviceSetupError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Times of a reading: monotonic seconds of the bench clock, and Unix wall time in milliseconds.
struct Timestamp {
  double mono_s = 0;
  long long wall_ms = 0;
};

class Device {
 public:
  Device(std::string name, std::string driver);
  virtual ~Device() = default;
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  const std::string& name() const { return name_; }      // the role in the bench config, e.g. "gauge"
  const std::string& driver() const { return driver_; }  // the registry name, e.g. "sim-gauge"
  DeviceState state() const { return state_.load(); }
  std::string lastError() const;
  // The instrument's serial number: the one the device reported when it was opened (an identification
  // command of its protocol), else the `serial` of its config section, else "". Any thread.
  std::string serialNumber() const;
  // The `serial = "..."` of the config section; set by the registry before open().
  void setConfiguredSerial(std::string serial);

  // Connects and configures the device. Throws DeviceSetupError with context. Any thread, not concurrently.
  void open();
  // Releases the device; never throws. Stages stop first. Any thread.
  void close() noexcept;
  // Takes the device offline after a runtime error; it stays Faulted until close() + open().
  void markFaulted(const DeviceError& error) noexcept;

 protected:
  virtual void doOpen() = 0;
  virtual void doClose() noexcept = 0;
  // For runtime methods: kNotReady unless Ready.
  Status requireReady() const;
  // From doOpen(), when the protocol reports the serial number. open() refuses a device whose reported
  // serial differs from the configured one (another instrument than the config names).
  void setReportedSerial(std::string serial);

 private:
  std::string name_;
  std::string driver_;
  std::atomic<DeviceState> state_{DeviceState::kClosed};
  mutable std::mutex error_mutex_;
  std::string last_error_;
  std::string configured_serial_;  // under error_mutex_
  std::string reported_serial_;    // under error_mutex_
};

}  // namespace metabench::drivers
