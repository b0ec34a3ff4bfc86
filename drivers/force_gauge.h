// The force-gauge contract: read a force with its timestamp and status, tare, capacity.
#pragma once

#include "drivers/device.h"

namespace metabench::drivers {

struct ForceSample {
  double force_n = 0;  // compression (push on the specimen) positive, tension negative
  Timestamp t;
  bool overload = false;  // the gauge reports its capacity exceeded
};

// Threads: read() and tare() from one thread at a time (the run's sampler); capacityN() from any thread.
class ForceGauge : public Device {
 public:
  using Device::Device;
  // One current reading. Errors: kTimeout, kIo, kProtocol, kNotReady.
  virtual Result<ForceSample> read() = 0;
  // Zeroes the reading at the present load. Errors as read().
  virtual Status tare() = 0;
  // Rated capacity in newtons (both directions).
  virtual double capacityN() const = 0;
  // Fastest useful read rate in Hz.
  virtual double maxRateHz() const = 0;
};

}  // namespace metabench::drivers
