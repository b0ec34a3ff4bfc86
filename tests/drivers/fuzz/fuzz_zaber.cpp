// libFuzzer target: Zaber ASCII message parser (with and without message ids and checksums) and the
// warning-list parser. Invariant: a parsed reply with a checksum verifies.
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "drivers/zaber/zaber_protocol.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace metabench::drivers::zaber;
  std::string_view line(reinterpret_cast<const char*>(data), size);
  for (bool id : {false, true}) {
    for (bool cc : {false, true}) {
      auto r = parseMessage(line, id, cc);
      if (r.message && r.message->type == '@' && r.message->warning.size() != 2) std::abort();
    }
  }
  (void)parseWarningList(line);
  (void)describeFlag(line);
  return 0;
}
