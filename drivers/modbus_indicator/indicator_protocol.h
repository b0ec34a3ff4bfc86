// Modbus weighing indicators / load-cell transmitters: register maps (presets), value formats, word order.
// No I/O. Vendors differ; every field can be overridden from config.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "drivers/transport/register_client.h"

namespace metabench::drivers::indicator {

enum class Format { kInt16, kUint16, kInt32, kUint32, kFloat32 };
enum class Table { kHolding, kInput };

struct RegisterMap {
  Table table = Table::kHolding;
  int weight_address = 0;  // 0-based PDU address (manual 40008 -> 7)
  Format format = Format::kInt32;
  transport::WordOrder word_order = transport::WordOrder::kHighFirst;
  int command_address = -1;        // -1: no tare command
  std::uint16_t tare_command = 0;  // value written to command_address to tare
};

// "laumas-w100": weight 40008-40009 int32 high word first, command register 40006, 130 = tare.
// "hardy-hi6200": net weight registers 6-7 (format per the unit's setup; float32 assumed, verify).
std::optional<RegisterMap> preset(const std::string& name);

int registerCount(Format format);
// The raw value of `regs` (registerCount(format) registers) as a double.
double decode(const std::uint16_t* regs, Format format, transport::WordOrder order);
std::optional<Format> parseFormat(const std::string& text);

}  // namespace metabench::drivers::indicator
