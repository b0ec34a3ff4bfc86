// Specimen records from outside: one request body, or a whole import (CSV text or JSON rows), checked
// completely before anything is stored.
//
// CSV: UTF-8 (a leading byte-order mark is skipped), RFC 4180 quoting (a quoted cell may hold commas, quotes
// as "" and line breaks), a header line naming the columns. Columns label, type, model, material, printer,
// batch, notes are fields; every other column is a numeric model parameter. Empty cells take the default.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "sim/params.h"

namespace metabench::daemon {

// One checked specimen, ready to insert. An empty label is replaced by S-NNNN (the id) when stored.
struct SpecimenFields {
  std::string label;
  std::string type = "bistable_spring";
  std::string model;  // empty: the cell type's default
  std::string material, printer, batch, notes;
  sim::ParamValues params;  // resolved: defaults overlaid with the given values
  sim::ParamLists lists;    // list parameters (a fold row's hinge per cell), stored as JSON arrays in params
  std::string design;       // the design document of types that need one (a mechanism's JSON file)
  int line = 0;             // CSV line (or JSON row index + 1) it came from, for messages
};

// The keys a specimen request body may carry.
const std::vector<std::string>& specimenKeys();

// Checks a POST /specimens body. Throws ApiError: 400 (not an object, unknown key, wrong type), 422
// (unsupported cell type, unknown or out-of-range parameter).
SpecimenFields checkSpecimen(const nlohmann::json& body);

// Most problems one import reports (the message says how many more there were).
inline constexpr std::size_t kMaxImportErrors = 20;

// Parses and checks specimen CSV text; `file` names the source in messages ("FILE:LINE: column 'C': ...").
// Every row is checked, labels included (no label twice in the file). Throws ApiError 422 "bad-input"
// listing the problems (up to kMaxImportErrors), and 400 for text that is not UTF-8 or has no header.
std::vector<SpecimenFields> parseSpecimenCsv(std::string_view text, const std::string& file);

// Checks {"specimens": [body, ...]}: each element as checkSpecimen, messages "specimens[I]: ...".
std::vector<SpecimenFields> checkSpecimenRows(const nlohmann::json& body);

}  // namespace metabench::daemon
