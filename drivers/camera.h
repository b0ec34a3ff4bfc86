// The camera contract: grab a frame with a timestamp; resolution.
#pragma once

#include <opencv2/core.hpp>

#include "drivers/device.h"

namespace metabench::drivers {

struct Frame {
  cv::Mat image;        // 8-bit, grey (CV_8UC1) or BGR (CV_8UC3)
  Timestamp t;          // device time where available, else bench monotonic time at grab
  long long index = 0;  // frame number from 0
};

// Threads: grab() from one thread at a time.
class Camera : public Device {
 public:
  using Device::Device;
  // The next frame. Errors: kTimeout, kIo (device gone, end of a file source is kIo "end of stream"),
  // kNotReady.
  virtual Result<Frame> grab() = 0;
  virtual cv::Size resolution() const = 0;
  // Nominal frame rate in Hz (0 when unknown).
  virtual double frameRateHz() const = 0;
  // Whether Frame::t.mono_s is on the bench's monotonic clock (the device's own exposure stamp, or the
  // grab time): a run then places each frame at that instant. False for sources with their own time base
  // (a video file's presentation times).
  virtual bool stampsOnBenchClock() const { return true; }
};

}  // namespace metabench::drivers
