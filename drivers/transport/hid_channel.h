// The HID transport seam: input and output reports of one USB HID device.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "drivers/result.h"

namespace metabench::drivers::transport {

// Threads: readReport() may run on its own thread; writes are serialised by the caller (hidapi rule).
// Errors: kTimeout (no report in time), kIo (device disconnected or write failed).
class HidChannel {
 public:
  virtual ~HidChannel() = default;
  // `report[0]` is the report id (0x00 for devices without numbered reports), followed by the payload.
  virtual Status writeReport(const std::uint8_t* report, std::size_t size) = 0;
  // One input report (without a report-id byte for unnumbered reports). Returns its length (> 0).
  virtual Result<std::size_t> readReport(std::uint8_t* buffer, std::size_t max, int timeout_ms) = 0;
  virtual std::string describe() const = 0;
};

struct HidOptions {
  std::string path;  // /dev/hidrawN; empty = find by vendor/product id
  std::uint16_t vendor_id = 0;
  std::uint16_t product_id = 0;
  std::string serial;  // optional serial-number match
};

// Opens the device (hidapi, hidraw backend). Throws DeviceSetupError (not found, no permission: see the
// udev rule in drivers/phidget_bridge/README.md). Defined only with METABENCH_WITH_HID.
std::unique_ptr<HidChannel> openHid(const HidOptions& options);

}  // namespace metabench::drivers::transport
