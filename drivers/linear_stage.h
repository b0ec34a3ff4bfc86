// The linear-stage contract: home, move at a speed, stop (noexcept), status, travel limits.
#pragma once

#include <string>

#include "drivers/device.h"

namespace metabench::drivers {

struct StageStatus {
  double position_mm = 0;
  bool moving = false;
  bool homed = false;
  bool alarm = false;
  std::string alarm_text;
  Timestamp t;
};

struct TravelLimits {
  double min_mm = 0;
  double max_mm = 0;
  double max_speed_mm_s = 0;
  // How the stage comes to rest after stop(): deceleration and command latency; 0 = not known (the bench's
  // [safety] stop_decel_mm_s2 / stop_latency_ms are assumed instead).
  double stop_decel_mm_s2 = 0;
  double stop_latency_s = 0;
  bool contains(double position_mm) const { return position_mm >= min_mm && position_mm <= max_mm; }
};

// Only the safety supervisor and the run engine call the motion methods; every move is checked against
// travel() before it is sent (kOutOfRange, nothing sent). moveTo() starts a move and returns; arrival is
// verified by polling status(). Threads: one caller at a time, except stop(), which any thread may call
// at any time.
class LinearStage : public Device {
 public:
  using Device::Device;
  // Seeks the home reference; returns once started. Errors: kTimeout, kIo, kProtocol, kNotReady, kFault.
  virtual Status home() = 0;
  // Starts an absolute move. Errors: kOutOfRange (position or speed), kNotReady, kFault, transport errors.
  virtual Status moveTo(double position_mm, double speed_mm_s) = 0;
  // Stops motion as fast as the device allows. Never throws, never blocks longer than one write timeout.
  virtual void stop() noexcept = 0;
  virtual Result<StageStatus> status() = 0;
  virtual TravelLimits travel() const = 0;
};

}  // namespace metabench::drivers
