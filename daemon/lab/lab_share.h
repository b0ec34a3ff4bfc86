// What the lab database shares beyond replication (README "Many benches"): the lab-wide lists of specimens
// and calibrations, a calibration's lab-wide state, and specimens registered lab-wide without a bench.
//
// Threads: each function uses the connection it is given, on the caller's thread. Errors: LabRefused for a
// request the lab database cannot honour (an unknown row, a label in use), PgError from the connection.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/lab/pg.h"
#include "daemon/specimen_import.h"

namespace metabench::daemon::lab {

// The `bench` of specimens registered lab-wide (`metabench lab specimen import`); never a [bench] id, whose
// syntax allows it, because config::checkBenchId refuses it.
inline constexpr const char* kLabWideBench = "lab";

class LabRefused : public std::runtime_error {
 public:
  LabRefused(const std::string& what, bool not_found) : std::runtime_error(what), not_found_(not_found) {}
  bool notFound() const { return not_found_; }

 private:
  bool not_found_;
};

// Every bench's specimens (and the lab-wide ones), by global id: [{"global_id", "bench", "local_id",
// "label", "type", "model", "material", "printer", "batch", "created_at", "conflict"}]; `conflict` is true
// for a label that more than one row has.
nlohmann::json labSpecimens(PgConnection& c);

// Every bench's calibrations: [{"global_id", "bench", "local_id", "cell_type", "model", "model_version",
// "scope": {"material", "printer", "batch"}, "state" (on its bench), "lab_state" (null: never lab-wide),
// "residual", "unit", "created_at", "note"}].
nlohmann::json labCalibrations(PgConnection& c);

// Sets the lab-wide state ("active" or "retired") of calibration (bench, local_id) in one transaction;
// "active" makes the lab-active calibration of the same cell type, model, model version and scope
// "inactive". Returns {"global_id", "lab_state", "superseded": global id or null}. Throws LabRefused when
// the lab database has no such calibration.
nlohmann::json setLabCalibrationState(PgConnection& c, const std::string& bench, std::int64_t local_id,
                                      const std::string& state);

// Registers checked specimens lab-wide (bench kLabWideBench), all in one transaction or none: LabRefused
// names the labels some bench (or the lab) has already. Returns [{"global_id", "label"}, ...].
nlohmann::json importLabSpecimens(PgConnection& c, const std::vector<SpecimenFields>& rows);

}  // namespace metabench::daemon::lab
