// libFuzzer target: Imada display-data parser.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "drivers/imada/imada_protocol.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto r = metabench::drivers::imada::parseReply(std::string_view(reinterpret_cast<const char*>(data), size));
  if (r.kind == metabench::drivers::imada::Reply::Kind::kReading && !std::isfinite(r.reading.value))
    std::abort();
  return 0;
}
