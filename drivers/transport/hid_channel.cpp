// The hidapi (hidraw) HID channel.
#include <hidapi/hidapi.h>

#include <cstdio>
#include <cwchar>
#include <mutex>

#include "drivers/device.h"
#include "drivers/transport/hid_channel.h"

namespace metabench::drivers::transport {
namespace {

std::string narrow(const wchar_t* w) {
  if (!w) return "unknown error";
  std::string out;
  for (; *w; ++w) out.push_back(*w < 128 ? static_cast<char>(*w) : '?');
  return out;
}

class HidapiChannel final : public HidChannel {
 public:
  HidapiChannel(hid_device* dev, std::string name) : dev_(dev), name_(std::move(name)) {}
  ~HidapiChannel() override { hid_close(dev_); }

  Status writeReport(const std::uint8_t* report, std::size_t size) override {
    int rc = hid_write(dev_, report, size);
    if (rc < 0) return DeviceError{Errc::kIo, name_ + ": write failed: " + narrow(hid_error(dev_))};
    return okStatus();
  }
  Result<std::size_t> readReport(std::uint8_t* buffer, std::size_t max, int timeout_ms) override {
    int rc = hid_read_timeout(dev_, buffer, max, timeout_ms < 1 ? 1 : timeout_ms);
    if (rc < 0) return DeviceError{Errc::kIo, name_ + ": " + narrow(hid_error(dev_))};
    if (rc == 0)
      return DeviceError{Errc::kTimeout, name_ + ": no report within " + std::to_string(timeout_ms) + " ms"};
    return static_cast<std::size_t>(rc);
  }
  std::string describe() const override { return name_; }

 private:
  hid_device* dev_;
  std::string name_;
};

}  // namespace

std::unique_ptr<HidChannel> openHid(const HidOptions& o) {
  static std::once_flag init;
  static int init_rc = 0;
  std::call_once(init, [] { init_rc = hid_init(); });
  if (init_rc != 0) throw DeviceSetupError("hidapi initialisation failed");
  hid_device* dev = nullptr;
  std::string name;
  if (!o.path.empty()) {
    name = "hid " + o.path;
    dev = hid_open_path(o.path.c_str());
  } else {
    char id[16];
    std::snprintf(id, sizeof id, "%04x:%04x", o.vendor_id, o.product_id);
    name = std::string("hid ") + id;
    std::wstring serial(o.serial.begin(), o.serial.end());
    dev = hid_open(o.vendor_id, o.product_id, o.serial.empty() ? nullptr : serial.c_str());
  }
  if (!dev) {
    throw DeviceSetupError(name + ": cannot open (" + narrow(hid_error(nullptr)) +
                           "); check that it is plugged in and that a udev rule grants access");
  }
  return std::make_unique<HidapiChannel>(dev, name);
}

}  // namespace metabench::drivers::transport
