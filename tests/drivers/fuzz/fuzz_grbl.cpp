// libFuzzer target: GRBL 1.1 line parser (status reports, ok/error/ALARM, messages).
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "drivers/grbl/grbl_protocol.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto l = metabench::drivers::grbl::parseLine(std::string_view(reinterpret_cast<const char*>(data), size));
  if (l.kind == metabench::drivers::grbl::Line::Kind::kStatus) {
    for (double p : l.status.position_mm) {
      if (!std::isfinite(p)) std::abort();
    }
  }
  return 0;
}
