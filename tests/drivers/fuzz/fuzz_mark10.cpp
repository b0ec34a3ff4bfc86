// libFuzzer target: Mark-10 reply parser. Invariant: a reading is finite and has a known unit or none.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "drivers/mark10/mark10_protocol.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string_view line(reinterpret_cast<const char*>(data), size);
  auto r = metabench::drivers::mark10::parseReply(line);
  if (r.kind == metabench::drivers::mark10::Reply::Kind::kReading) {
    if (!std::isfinite(r.value)) std::abort();
    if (r.unit) (void)metabench::drivers::mark10::newtonsPer(*r.unit);
  }
  return 0;
}
