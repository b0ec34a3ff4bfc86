// libFuzzer target: Modbus register decoding (weighing indicators, Oriental AZ). The first byte picks the
// indicator's value format and word order, the rest are register words as a device would return them.
// Invariants: integer formats decode exactly to their integer, float32 to the float with those bits; AZ
// direct data and 32-bit words survive a decode/encode round trip; every alarm code has a description.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "drivers/modbus_indicator/indicator_protocol.h"
#include "drivers/oriental_az/az_protocol.h"

namespace ind = metabench::drivers::indicator;
namespace az = metabench::drivers::az;
using metabench::drivers::transport::WordOrder;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::uint8_t selector = data[0];
  std::vector<std::uint16_t> regs((size - 1) / 2);
  for (std::size_t k = 0; k < regs.size(); ++k)
    regs[k] = static_cast<std::uint16_t>(data[1 + 2 * k] << 8 | data[2 + 2 * k]);

  // Text options of the register map, as a config would give them.
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  if (auto f = ind::parseFormat(text); f && ind::registerCount(*f) < 1) std::abort();
  (void)ind::preset(text);

  const auto format = static_cast<ind::Format>(selector % 5);
  const WordOrder order = selector & 0x80 ? WordOrder::kLowFirst : WordOrder::kHighFirst;
  const int n = ind::registerCount(format);
  if (n != 1 && n != 2) std::abort();
  if (static_cast<int>(regs.size()) >= n) {
    const double v = ind::decode(regs.data(), format, order);
    const std::uint32_t hi = order == WordOrder::kHighFirst ? regs[0] : (n == 2 ? regs[1] : 0);
    const std::uint32_t lo = n == 2 ? (order == WordOrder::kHighFirst ? regs[1] : regs[0]) : 0;
    const std::uint32_t bits = n == 2 ? (hi << 16 | lo) : regs[0];
    switch (format) {
      case ind::Format::kInt16:
        if (v != static_cast<std::int16_t>(bits)) std::abort();
        break;
      case ind::Format::kUint16:
        if (v != static_cast<double>(bits)) std::abort();
        break;
      case ind::Format::kInt32:
        if (v != static_cast<std::int32_t>(bits)) std::abort();
        break;
      case ind::Format::kUint32:
        if (v != static_cast<double>(bits)) std::abort();
        break;
      case ind::Format::kFloat32: {
        float f;
        std::memcpy(&f, &bits, sizeof f);
        if (std::isnan(f) ? !std::isnan(v) : v != static_cast<double>(f)) std::abort();
        break;
      }
    }
  }

  if (regs.size() >= static_cast<std::size_t>(az::kDirectDataCount)) {
    const az::DirectData d = az::decodeDirectData(regs.data());
    const auto back = az::encodeDirectData(d);
    if (std::memcmp(back.data(), regs.data(), sizeof back) != 0) std::abort();
  }
  if (regs.size() >= 2) {
    std::uint16_t again[2];
    az::splitHighFirst(az::joinHighFirst(regs.data()), again);
    if (again[0] != regs[0] || again[1] != regs[1]) std::abort();
    if (az::describeAlarm(static_cast<int>(az::joinHighFirst(regs.data()))).empty()) std::abort();
  }
  if (!regs.empty()) {
    const az::DriveStatus s = az::decodeStatus(regs[0]);
    if (s.ready != ((regs[0] & az::kOutReady) != 0) || s.alarm != ((regs[0] & az::kOutAlarm) != 0))
      std::abort();
  }
  return 0;
}
