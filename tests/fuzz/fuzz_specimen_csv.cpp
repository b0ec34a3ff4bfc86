// libFuzzer target: the specimen CSV parser behind POST /specimens/import (`metabench specimen import`), fed
// the raw bytes as the daemon receives them.
// Invariants: only ApiError escapes, with a 4xx status and a message naming the file; every accepted row has
// finite parameters within their specs' ranges and a label used once.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <set>
#include <string>
#include <string_view>

#include "daemon/request_body.h"
#include "daemon/specimen_import.h"
#include "sim/spring/spring_model.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace metabench::daemon;
  std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    std::set<std::string> labels;
    for (const auto& row : parseSpecimenCsv(text, "fuzz.csv")) {
      if (!row.label.empty() && !labels.insert(row.label).second) std::abort();
      for (const auto& spec : metabench::sim::springParamSpecs(row.model)) {
        auto it = row.params.find(spec.name);
        if (it == row.params.end() || !std::isfinite(it->second) || it->second < spec.min ||
            it->second > spec.max)
          std::abort();
      }
    }
  } catch (const ApiError& e) {
    if (e.status() < 400 || e.status() > 499) std::abort();
    if (std::string(e.what()).find("fuzz.csv") == std::string::npos) std::abort();
  }
  return 0;
}
