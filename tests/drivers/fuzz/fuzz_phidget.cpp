// libFuzzer target: PhidgetBridge input-report decoder. Invariant: decoded gains are valid factors.
#include <cstdint>
#include <cstdlib>

#include "drivers/phidget_bridge/phidget_protocol.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace metabench::drivers::phidget;
  auto r = decodeInput(data, size);
  if (r) {
    for (int i = 0; i < kChannels; ++i) {
      if (!gainCode(r->gain[i])) std::abort();
      if (r->raw[i] < 0 || r->raw[i] > 0xFFFFFF) std::abort();
      (void)saturated(r->raw[i], r->gain[i]);
    }
  }
  return 0;
}
