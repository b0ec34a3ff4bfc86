// Runtime results of device calls: a value or a short, typed error.
#pragma once

#include <string>
#include <utility>
#include <variant>

namespace metabench::drivers {

// What went wrong in a runtime device call. Setup failures throw instead (see device.h).
enum class Errc {
  kTimeout,     // no (complete) reply in time
  kIo,          // the transport failed: read/write error, disconnect
  kProtocol,    // a reply that does not parse, a wrong address, a checksum error
  kOutOfRange,  // an argument outside the device's limits; nothing was sent
  kNotReady,    // the device is not open, or is faulted, or not homed
  kFault,       // the device itself reports a fault (alarm, overload, stall)
};

const char* errcName(Errc code);

struct DeviceError {
  Errc code;
  std::string detail;
  // "code: detail" as printable ASCII: bytes a driver quotes from its device (noise, a garbled reply) are
  // escaped as \xNN, so that the message is text wherever it goes (JSON, the database, the log).
  std::string describe() const;
};

struct Unit {};

template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : data_(std::move(value)) {}            // NOLINT(google-explicit-constructor)
  Result(DeviceError error) : data_(std::move(error)) {}  // NOLINT(google-explicit-constructor)
  Result(Errc code, std::string detail) : data_(DeviceError{code, std::move(detail)}) {}

  bool ok() const { return data_.index() == 0; }
  explicit operator bool() const { return ok(); }
  // Preconditions: ok() for value(), !ok() for error().
  const T& value() const& { return std::get<0>(data_); }
  T& value() & { return std::get<0>(data_); }
  T&& value() && { return std::get<0>(std::move(data_)); }
  const DeviceError& error() const { return std::get<1>(data_); }

 private:
  std::variant<T, DeviceError> data_;
};

using Status = Result<Unit>;
inline Status okStatus() {
  return Unit{};
}

}  // namespace metabench::drivers
