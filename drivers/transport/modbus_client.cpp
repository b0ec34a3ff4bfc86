// The libmodbus register client (RTU and TCP); maps libmodbus errno values onto drivers::Errc.
#include <modbus/modbus.h>

#include <cerrno>
#include <mutex>

#include "drivers/device.h"
#include "drivers/transport/register_client.h"

namespace metabench::drivers::transport {
namespace {

DeviceError modbusError(const std::string& where, int err) {
  std::string text = where + ": " + modbus_strerror(err);
  if (err == ETIMEDOUT) return {Errc::kTimeout, text + " (no reply; check unit id, wiring, baud)"};
  if (err > MODBUS_ENOBASE && err <= EMBXGTAR) return {Errc::kProtocol, text + " (exception reply)"};
  if (err >= EMBBADCRC && err <= EMBMDATA) return {Errc::kProtocol, text};
  return {Errc::kIo, text};
}

class LibmodbusClient final : public RegisterClient {
 public:
  LibmodbusClient(modbus_t* ctx, std::string name) : ctx_(ctx), name_(std::move(name)) {}
  ~LibmodbusClient() override {
    modbus_close(ctx_);
    modbus_free(ctx_);
  }

  Status readHolding(int address, int count, std::uint16_t* out) override {
    std::lock_guard lock(mutex_);
    int rc = modbus_read_registers(ctx_, address, count, out);
    if (rc != count) return fail("read holding " + range(address, count), rc);
    return okStatus();
  }
  Status readInput(int address, int count, std::uint16_t* out) override {
    std::lock_guard lock(mutex_);
    int rc = modbus_read_input_registers(ctx_, address, count, out);
    if (rc != count) return fail("read input " + range(address, count), rc);
    return okStatus();
  }
  Status writeRegister(int address, std::uint16_t value) override {
    std::lock_guard lock(mutex_);
    int rc = modbus_write_register(ctx_, address, value);
    if (rc != 1) return fail("write " + range(address, 1), rc);
    return okStatus();
  }
  Status writeRegisters(int address, const std::uint16_t* values, int count) override {
    std::lock_guard lock(mutex_);
    int rc = modbus_write_registers(ctx_, address, count, values);
    if (rc != count) return fail("write " + range(address, count), rc);
    return okStatus();
  }
  std::string describe() const override { return name_; }

 private:
  static std::string range(int address, int count) {
    char buf[48];
    std::snprintf(buf, sizeof buf, "0x%04X..0x%04X", address, address + count - 1);
    return buf;
  }
  DeviceError fail(const std::string& what, int rc) {
    int err = rc < 0 ? errno : EMBBADDATA;
    DeviceError e = modbusError(name_ + " " + what, err);
    // A stale partial reply must not be taken for the next answer.
    if (e.code != Errc::kIo) modbus_flush(ctx_);
    return e;
  }

  std::mutex mutex_;
  modbus_t* ctx_;
  std::string name_;
};

}  // namespace

bool parseHostPort(const std::string& text, std::string& host, int& port, int default_port) {
  auto colon = text.rfind(':');
  host = colon == std::string::npos ? text : text.substr(0, colon);
  port = default_port;
  if (host.empty()) return false;
  if (colon != std::string::npos) {
    std::string p = text.substr(colon + 1);
    if (p.empty() || p.size() > 5 || p.find_first_not_of("0123456789") != std::string::npos) return false;
    port = std::stoi(p);
    if (port < 1 || port > 65535) return false;
  }
  return true;
}

std::unique_ptr<RegisterClient> openModbus(const ModbusOptions& o) {
  modbus_t* ctx = nullptr;
  std::string name;
  if (o.tcp) {
    ctx = modbus_new_tcp(o.host.c_str(), o.port);
    name = "modbus-tcp " + o.host + ":" + std::to_string(o.port) + " unit " + std::to_string(o.unit);
  } else {
    char parity = o.serial.parity == Parity::kNone ? 'N' : o.serial.parity == Parity::kEven ? 'E' : 'O';
    ctx = modbus_new_rtu(o.serial.path.c_str(), o.serial.baud, parity, o.serial.data_bits, o.serial.stop_bits);
    name = "modbus-rtu " + o.serial.path + " unit " + std::to_string(o.unit);
  }
  if (!ctx) throw DeviceSetupError(name + ": cannot create context: " + modbus_strerror(errno));
  auto fail = [&](const std::string& what) {
    std::string text = name + ": " + what + ": " + modbus_strerror(errno);
    modbus_free(ctx);
    throw DeviceSetupError(text);
  };
  if (modbus_set_slave(ctx, o.unit) != 0) fail("bad unit id " + std::to_string(o.unit));
  auto ms = [](int v) { return std::pair<uint32_t, uint32_t>(v / 1000, (v % 1000) * 1000); };
  auto [rs, rus] = ms(o.response_timeout_ms);
  auto [bs, bus] = ms(o.byte_timeout_ms);
  if (modbus_set_response_timeout(ctx, rs, rus) != 0) fail("bad response timeout");
  if (modbus_set_byte_timeout(ctx, bs, bus) != 0) fail("bad byte timeout");
  if (modbus_connect(ctx) != 0) fail("cannot connect");
  if (!o.tcp && o.rs485 && modbus_rtu_set_serial_mode(ctx, MODBUS_RTU_RS485) != 0) {
    std::string text = name + ": cannot enable RS-485 mode (not supported by this port): " + modbus_strerror(errno);
    modbus_close(ctx);
    modbus_free(ctx);
    throw DeviceSetupError(text);
  }
  return std::make_unique<LibmodbusClient>(ctx, name);
}

}  // namespace metabench::drivers::transport
