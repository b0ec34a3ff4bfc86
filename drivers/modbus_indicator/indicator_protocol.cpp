// Weighing-indicator register decoding.
#include "drivers/modbus_indicator/indicator_protocol.h"

namespace metabench::drivers::indicator {

std::optional<RegisterMap> preset(const std::string& name) {
  RegisterMap m;
  if (name == "laumas-w100") {
    m.weight_address = 7;
    m.format = Format::kInt32;
    m.word_order = transport::WordOrder::kHighFirst;
    m.command_address = 5;
    m.tare_command = 130;
    return m;
  }
  if (name == "hardy-hi6200") {
    m.weight_address = 6;
    m.format = Format::kFloat32;
    m.word_order = transport::WordOrder::kHighFirst;
    return m;
  }
  if (name == "custom") return m;
  return std::nullopt;
}

int registerCount(Format format) {
  return format == Format::kInt16 || format == Format::kUint16 ? 1 : 2;
}

double decode(const std::uint16_t* regs, Format format, transport::WordOrder order) {
  switch (format) {
    case Format::kInt16:
      return static_cast<std::int16_t>(regs[0]);
    case Format::kUint16:
      return regs[0];
    case Format::kInt32:
      return transport::joinInt32(regs, order);
    case Format::kUint32:
      return transport::joinWords(regs, order);
    case Format::kFloat32:
      return transport::joinFloat(regs, order);
  }
  return 0;
}

std::optional<Format> parseFormat(const std::string& t) {
  if (t == "int16") return Format::kInt16;
  if (t == "uint16") return Format::kUint16;
  if (t == "int32") return Format::kInt32;
  if (t == "uint32") return Format::kUint32;
  if (t == "float32") return Format::kFloat32;
  return std::nullopt;
}

}  // namespace metabench::drivers::indicator
