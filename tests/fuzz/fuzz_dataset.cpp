// libFuzzer target: the dataset file parser behind POST /runs/import-dataset (`metabench import --dataset`),
// fed the raw bytes as the daemon receives them.
// Invariants: only ApiError escapes, with a 4xx status and a message naming the file; an accepted dataset has
// a citation, a labelled fold_row specimen, and folds of distinct cells of the row with positive finite
// forces and finite compressions that increase.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <set>
#include <string>
#include <string_view>

#include "daemon/dataset_import.h"
#include "daemon/request_body.h"
#include "sim/fold/fold_model.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace metabench::daemon;
  std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const Dataset d = parseDataset(text, "fuzz.json");
    if (d.source.value("citation", "").empty() || d.specimen.label.empty() || d.folds.empty()) std::abort();
    if (d.specimen.type != "fold_row" || d.method != "fold") std::abort();
    const auto& hinges = d.specimen.lists.at(metabench::sim::kHingeThicknessKey);
    std::set<int> cells;
    double last = -1;
    for (const auto& f : d.folds) {
      if (f.cell < 0 || f.cell >= static_cast<int>(hinges.size()) || !cells.insert(f.cell).second)
        std::abort();
      if (!(f.force_n > 0) || !std::isfinite(f.force_n)) std::abort();
      if (f.position_mm) {
        if (!std::isfinite(*f.position_mm) || !(*f.position_mm > last)) std::abort();
        last = *f.position_mm;
      }
    }
  } catch (const ApiError& e) {
    if (e.status() < 400 || e.status() > 499) std::abort();
    if (std::string(e.what()).find("fuzz.json") == std::string::npos) std::abort();
  }
  return 0;
}
