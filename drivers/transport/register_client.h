// The register-client transport seam: Modbus holding/input registers over RTU or TCP, with 32-bit
// conversions. Drivers of Modbus devices (Oriental AZ, weighing indicators) only ever see this interface.
#pragma once

#include <cstdint>
#include <cstring>
#include <memory>
#include <string>

#include "drivers/result.h"
#include "drivers/transport/byte_stream.h"

namespace metabench::drivers::transport {

// Addresses are 0-based PDU addresses (manual register 40008 is address 7).
// Threads: every call is serialised by an internal lock (a libmodbus context is not thread-safe), so
// stop() from another thread waits for at most one transaction (the response timeout).
// Errors: kTimeout (no reply, or a reply to another unit id), kProtocol (exception reply such as
// "illegal data address", CRC error, malformed reply), kIo (connection lost; reconnect with close + open).
class RegisterClient {
 public:
  virtual ~RegisterClient() = default;
  virtual Status readHolding(int address, int count, std::uint16_t* out) = 0;
  virtual Status readInput(int address, int count, std::uint16_t* out) = 0;
  virtual Status writeRegister(int address, std::uint16_t value) = 0;                      // FC 06
  virtual Status writeRegisters(int address, const std::uint16_t* values, int count) = 0;  // FC 16
  virtual std::string describe() const = 0;
};

// Order of the two 16-bit words of a 32-bit value.
enum class WordOrder {
  kHighFirst,  // upper word at the lower address (Oriental AZ, Laumas)
  kLowFirst,   // lower word at the lower address
};

inline std::uint32_t joinWords(const std::uint16_t* regs, WordOrder order) {
  std::uint32_t hi = order == WordOrder::kHighFirst ? regs[0] : regs[1];
  std::uint32_t lo = order == WordOrder::kHighFirst ? regs[1] : regs[0];
  return (hi << 16) | lo;
}
inline void splitWords(std::uint32_t value, WordOrder order, std::uint16_t* regs) {
  auto hi = static_cast<std::uint16_t>(value >> 16);
  auto lo = static_cast<std::uint16_t>(value & 0xFFFF);
  regs[0] = order == WordOrder::kHighFirst ? hi : lo;
  regs[1] = order == WordOrder::kHighFirst ? lo : hi;
}
inline std::int32_t joinInt32(const std::uint16_t* regs, WordOrder order) {
  return static_cast<std::int32_t>(joinWords(regs, order));
}
inline float joinFloat(const std::uint16_t* regs, WordOrder order) {
  std::uint32_t bits = joinWords(regs, order);
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

struct ModbusOptions {
  bool tcp = false;
  std::string host = "127.0.0.1";  // TCP
  int port = 502;                  // TCP
  SerialOptions serial;            // RTU: path, baud, parity (the AZ default is 8E1), stop bits
  int unit = 1;                    // slave id
  int response_timeout_ms = 500;
  int byte_timeout_ms = 100;
  bool rs485 = false;  // MODBUS_RTU_RS485 mode (fails on ptys and plain RS-232 adapters)
};

// Connects (TCP) or opens the port (RTU). Throws DeviceSetupError naming the endpoint and the reason.
// Defined only with METABENCH_WITH_MODBUS.
std::unique_ptr<RegisterClient> openModbus(const ModbusOptions& options);

// Parses "HOST:PORT" (port defaults to `default_port`). Returns false on a malformed address.
bool parseHostPort(const std::string& text, std::string& host, int& port, int default_port = 502);

}  // namespace metabench::drivers::transport
