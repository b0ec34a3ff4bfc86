// The text of `metabench calibration list` (and of its --lab form) from the daemon's calibration records.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace metabench::cli {

// "material=PLA,batch=B" from a calibration's scope (its keys in the order material, printer, batch); "any"
// for an empty one.
std::string scopeText(const nlohmann::json& scope);

// The local calibrations (GET /calibrations) as a table within 100 columns: id, model, scope (in the room the
// others leave; when one does not fit, every scope with its keys cut to a letter, "m=PLA,b=B", and cut with
// "…" where that still does not), state, residual RMS before and after with its unit, the calibration it
// replaces and when it was created (UTC, to the minute); under a row, its lab-wide state and where a pulled
// copy came from. Fields missing from a record print as "-".
std::string calibrationListText(const nlohmann::json& calibrations);

// Every bench's calibrations from the lab database (GET /lab/calibrations), the same way: global id, bench,
// local id, model, scope, state, lab-wide state, created.
std::string labCalibrationListText(const nlohmann::json& calibrations);

}  // namespace metabench::cli
