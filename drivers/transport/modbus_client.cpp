// The libmodbus register client (RTU and TCP); maps libmodbus errno values onto drivers::Errc.
#include <modbus/modbus.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <mutex>
#include <vector>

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

// Requests go through modbus_send_raw_request / modbus_receive_confirmation so that the reply's unit id
// and function code are checked here: libmodbus 3.1.6 accepts an RTU reply from another unit id (its
// integrity check returns 0 and the read "succeeds") and never checks the unit of a TCP reply.
class LibmodbusClient final : public RegisterClient {
 public:
  LibmodbusClient(modbus_t* ctx, std::string name, int unit, bool tcp)
      : ctx_(ctx), name_(std::move(name)), unit_(unit), tcp_(tcp) {}
  ~LibmodbusClient() override {
    modbus_close(ctx_);
    modbus_free(ctx_);
  }

  Status readHolding(int address, int count, std::uint16_t* out) override {
    return read(0x03, address, count, out);
  }
  Status readInput(int address, int count, std::uint16_t* out) override {
    return read(0x04, address, count, out);
  }

  Status writeRegister(int address, std::uint16_t value) override {
    std::vector<std::uint8_t> pdu = {0x06, hi(address), lo(address), hi(value), lo(value)};
    auto r = transact(pdu, Op{"write", address, 1});
    if (!r) return r.error();
    if (r.value() != pdu) return mismatch(Op{"write", address, 1}, "echo differs from the request");
    return okStatus();
  }

  Status writeRegisters(int address, const std::uint16_t* values, int count) override {
    if (count < 1 || count > 123)
      return DeviceError{Errc::kOutOfRange, "write of " + std::to_string(count) + " registers"};
    std::vector<std::uint8_t> pdu = {0x10,      hi(address), lo(address),
                                     hi(count), lo(count),   static_cast<std::uint8_t>(2 * count)};
    for (int i = 0; i < count; ++i) {
      pdu.push_back(hi(values[i]));
      pdu.push_back(lo(values[i]));
    }
    auto r = transact(pdu, Op{"write", address, count});
    if (!r) return r.error();
    const auto& p = r.value();
    if (p.size() != 5 || !std::equal(p.begin(), p.end(), pdu.begin())) {
      return mismatch(Op{"write", address, count}, "reply does not confirm address and count");
    }
    return okStatus();
  }

  std::string describe() const override { return name_; }

 private:
  static std::uint8_t hi(int v) { return static_cast<std::uint8_t>((v >> 8) & 0xFF); }
  static std::uint8_t lo(int v) { return static_cast<std::uint8_t>(v & 0xFF); }
  static std::string range(int address, int count) {
    char buf[48];
    std::snprintf(buf, sizeof buf, "0x%04X..0x%04X", address, address + count - 1);
    return buf;
  }
  // What a request was, for error messages; the text is only built when something failed.
  struct Op {
    const char* verb;
    int address;
    int count;
    std::string text() const { return std::string(verb) + " " + range(address, count); }
  };

  DeviceError mismatch(const Op& op, const std::string& why) {
    modbus_flush(ctx_);
    return {Errc::kProtocol, name_ + " " + op.text() + ": " + why};
  }

  Status read(std::uint8_t fc, int address, int count, std::uint16_t* out) {
    Op what{fc == 3 ? "read holding" : "read input", address, count};
    if (count < 1 || count > 125) return DeviceError{Errc::kOutOfRange, what.text() + ": bad register count"};
    auto r = transact({fc, hi(address), lo(address), hi(count), lo(count)}, what);
    if (!r) return r.error();
    const auto& p = r.value();
    if (p.size() != static_cast<std::size_t>(2 + 2 * count) || p[1] != 2 * count) {
      return mismatch(what, "reply carries " + std::to_string(p.size() < 2 ? 0 : p[1]) +
                                " data bytes, expected " + std::to_string(2 * count));
    }
    for (int i = 0; i < count; ++i) out[i] = static_cast<std::uint16_t>((p[2 + 2 * i] << 8) | p[3 + 2 * i]);
    return okStatus();
  }

  // Sends one request PDU, returns the reply PDU (function code first). Errors as the class comment.
  Result<std::vector<std::uint8_t>> transact(const std::vector<std::uint8_t>& pdu, const Op& what) {
    std::lock_guard lock(mutex_);
    std::vector<std::uint8_t> req;
    req.reserve(pdu.size() + 1);
    req.push_back(static_cast<std::uint8_t>(unit_));
    req.insert(req.end(), pdu.begin(), pdu.end());
    if (modbus_send_raw_request(ctx_, req.data(), static_cast<int>(req.size())) < 0) return fail(what, errno);
    std::uint8_t rsp[MODBUS_TCP_MAX_ADU_LENGTH];
    int rc = modbus_receive_confirmation(ctx_, rsp);
    if (rc < 0) return fail(what, errno);
    if (rc == 0) return mismatch(what, "reply from another unit id (expected " + std::to_string(unit_) + ")");
    int header = tcp_ ? 6 : 0;
    int trailer = tcp_ ? 0 : 2;
    if (rc < header + 2 + trailer) return mismatch(what, "reply too short");
    if (rsp[header] != unit_) {
      return mismatch(
          what, "reply from unit " + std::to_string(rsp[header]) + ", expected " + std::to_string(unit_));
    }
    std::vector<std::uint8_t> reply(rsp + header + 1, rsp + rc - trailer);
    if (reply[0] == (pdu[0] | 0x80)) {
      int code = reply.size() > 1 ? reply[1] : 0;
      return DeviceError{Errc::kProtocol, name_ + " " + what.text() + ": " +
                                              modbus_strerror(MODBUS_ENOBASE + code) + " (exception reply " +
                                              std::to_string(code) + ")"};
    }
    if (reply[0] != pdu[0]) return mismatch(what, "reply to another function code");
    return reply;
  }

  DeviceError fail(const Op& what, int err) {
    DeviceError e = modbusError(name_ + " " + what.text(), err);
    // A stale partial reply must not be taken for the next answer.
    if (e.code != Errc::kIo) modbus_flush(ctx_);
    return e;
  }

  std::mutex mutex_;
  modbus_t* ctx_;
  std::string name_;
  int unit_;
  bool tcp_;
};

}  // namespace

std::unique_ptr<RegisterClient> openModbus(const ModbusOptions& o) {
  modbus_t* ctx = nullptr;
  std::string name;
  if (o.tcp) {
    ctx = modbus_new_tcp(o.host.c_str(), o.port);
    name = "modbus-tcp " + o.host + ":" + std::to_string(o.port) + " unit " + std::to_string(o.unit);
  } else {
    char parity = o.serial.parity == Parity::kNone ? 'N' : o.serial.parity == Parity::kEven ? 'E' : 'O';
    ctx =
        modbus_new_rtu(o.serial.path.c_str(), o.serial.baud, parity, o.serial.data_bits, o.serial.stop_bits);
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
    std::string text =
        name + ": cannot enable RS-485 mode (not supported by this port): " + modbus_strerror(errno);
    modbus_close(ctx);
    modbus_free(ctx);
    throw DeviceSetupError(text);
  }
  return std::make_unique<LibmodbusClient>(ctx, name, o.unit, o.tcp);
}

}  // namespace metabench::drivers::transport
