// Transport option readers.
#include "drivers/transport/options.h"

namespace metabench::drivers::transport {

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

SerialOptions readSerialOptions(config::Section& o, int default_baud, Parity default_parity) {
  SerialOptions s;
  s.path = o.requireString("port");
  s.baud = static_cast<int>(o.integer("baud", default_baud, 300, 4000000));
  s.data_bits = static_cast<int>(o.integer("data_bits", 8, 5, 8));
  std::string parity = o.choice("parity",
                                default_parity == Parity::kNone   ? "none"
                                : default_parity == Parity::kEven ? "even"
                                                                  : "odd",
                                {"none", "even", "odd"});
  s.parity = parity == "none" ? Parity::kNone : parity == "even" ? Parity::kEven : Parity::kOdd;
  s.stop_bits = static_cast<int>(o.integer("stop_bits", 1, 1, 2));
  s.rts_cts = o.boolean("rts_cts", false);
  std::string backend = o.choice("serial_backend", "auto", {"auto", "libserialport", "termios"});
  s.backend = backend == "auto"            ? SerialOptions::Backend::kAuto
              : backend == "libserialport" ? SerialOptions::Backend::kLibserialport
                                           : SerialOptions::Backend::kTermios;
  return s;
}

ModbusOptions readModbusOptions(config::Section& o, int default_baud, Parity default_parity) {
  ModbusOptions m;
  bool has_address = o.has("address");
  bool has_port = o.has("port");
  if (has_address == has_port) {
    throw o.error(
        has_address ? "address" : "port",
        "give exactly one of address = \"HOST:PORT\" (Modbus TCP) or port = \"/dev/...\" (Modbus RTU)");
  }
  if (has_address) {
    m.tcp = true;
    std::string text = o.requireString("address");
    if (!parseHostPort(text, m.host, m.port, 502))
      throw o.error("address", "expected HOST:PORT, got '" + text + "'");
  } else {
    m.serial = readSerialOptions(o, default_baud, default_parity);
    m.rs485 = o.boolean("rs485", false);
  }
  m.unit = static_cast<int>(o.integer("unit", 1, 1, 247));
  m.response_timeout_ms = static_cast<int>(o.integer("response_timeout_ms", 500, 1, 60000));
  m.byte_timeout_ms = static_cast<int>(o.integer("byte_timeout_ms", 100, 1, 60000));
  return m;
}

}  // namespace metabench::drivers::transport
