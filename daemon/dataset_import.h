// Published measurements shipped as dataset files (config/datasets/*.json: a thesis's figure, a paper's
// table): the file's format, parsed and checked here; Service::importDataset stores one as an imported run of
// a registered specimen (README "Importing recordings", `metabench import --dataset`).
//
// A dataset is a JSON object:
//   {"metabench_dataset": 1, "title": "...",
//    "source": {"citation": "...", "where": "section, figure", "quote"?: "...", "doi"?: "...",
//               "given"?: ["..."], "not_given"?: ["..."], "assumed"?: ["..."]},
//    "specimen": {a POST /specimens body with a label},
//    "run": {"method": "fold", "folds": [{"cell", "force_n", "position_mm"?, "hinge_thickness_mm"?}, ...]}}
// with the folds in the order they happened. Only fold runs can be shipped so far.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/specimen_import.h"

namespace metabench::daemon {

// One fold as published: the cell (0-based from the left), its force and, where given, the compression from
// contact at which it folded.
struct DatasetFold {
  int cell = 0;
  double force_n = 0;
  std::optional<double> position_mm;
};

struct Dataset {
  std::string file;  // names it in messages and in the run's source_file
  std::string title;
  nlohmann::json source;    // as checked: citation, where and the optional keys
  SpecimenFields specimen;  // checked and resolved, label required
  std::string method;       // "fold"
  std::vector<DatasetFold> folds;
};

// Parses and checks a dataset's text. Throws ApiError 422 "bad-input" naming the file and the key ("FILE:
// run.folds[2].force_n: ..."): not JSON, an unknown or missing key, a wrong type, an unsupported version or
// method, a specimen the registry refuses or without a label, a fold of a cell the row has not (or twice),
// a force that is not positive, compressions that do not increase, a hinge thickness that is not the row's.
Dataset parseDataset(std::string_view text, const std::string& file);

}  // namespace metabench::daemon
