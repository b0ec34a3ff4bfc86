// The data of a calibration's report picture: some of its fitted and validation runs, each measured beside
// its prediction before (the nominal model) and after (this calibration) (README "Calibration").
#include <algorithm>

#include "daemon/calibration_kinds.h"
#include "daemon/service.h"
#include "sim/cells/cell_type.h"

namespace metabench::daemon {

nlohmann::json thinPoints(const nlohmann::json& points, std::size_t max_points) {
  if (!points.is_array() || points.size() <= max_points || max_points < 2) return points;
  nlohmann::json out = nlohmann::json::array();
  const double step = static_cast<double>(points.size() - 1) / static_cast<double>(max_points - 1);
  for (std::size_t i = 0; i < max_points; ++i)
    out.push_back(points[std::min(points.size() - 1, static_cast<std::size_t>(i * step + 0.5))]);
  return out;
}

namespace {

// How many runs of each role the picture shows: a spring's or a mechanism's panels (3 across, 2 down), a
// fold row's folds (a few rows of each), a frame's curves.
struct Shown {
  std::size_t fitted, validation, total;
};
Shown shownRuns(const std::string& picture) {
  if (picture == "spring" || picture == "motion") return {3, 3, 6};
  if (picture == "fold") return {6, 6, 12};
  return {4, 0, 4};
}

}  // namespace

nlohmann::json Service::calibrationReportData(std::int64_t id) {
  const nlohmann::json cal = getCalibration(id);
  const std::string cell_type = cal.value("cell_type", "");
  const CalibrationKind* kind = calibrationKind(cell_type);
  const sim::CellType* type = sim::findCellType(cell_type);
  if (!kind || !type)
    throw ApiError(
        422, "bad-input",
        "calibration " + std::to_string(id) + " is of a " + cell_type + ", which has no report picture");
  const std::string picture = kind->methods().front();  // spring, fold, frame, motion

  // Its runs: the fitted ones, then those it was validated on.
  std::vector<std::int64_t> fitted, validation;
  if (cal["runs"].is_array())
    for (const auto& r : cal["runs"])
      if (r.is_number_integer()) fitted.push_back(r.get<std::int64_t>());
  const nlohmann::json& v = cal["validation"];
  if (v.is_object() && v.contains("held_out") && v["held_out"].is_object() &&
      v["held_out"]["runs"].is_array())
    for (const auto& r : v["held_out"]["runs"])
      if (r.is_object() && r.contains("run") && r["run"].is_number_integer())
        validation.push_back(r["run"].get<std::int64_t>());
  if (fitted.empty() && validation.empty())
    throw ApiError(422, "bad-input",
                   "calibration " + std::to_string(id) + " names no runs: there is nothing to draw");

  // A few of each role; runs of one role fill the places the other leaves empty.
  const Shown shown = shownRuns(picture);
  std::size_t take_validation = std::min(validation.size(), shown.validation);
  const std::size_t take_fitted = std::min(fitted.size(), shown.total - take_validation);
  take_validation = std::min(validation.size(), shown.total - take_fitted);
  std::vector<std::pair<std::int64_t, const char*>> picked;
  for (std::size_t i = 0; i < take_fitted; ++i) picked.push_back({fitted[i], "fitted"});
  for (std::size_t i = 0; i < take_validation; ++i) picked.push_back({validation[i], "validation"});

  // The calibration's values as the predictor takes them.
  sim::ParamValues values;
  if (cal["params"].is_object())
    for (const auto& [name, p] : cal["params"].items())
      if (p.is_object() && p.contains("value") && p["value"].is_number()) values[name] = p["value"];
  sim::ParamValues calibration;
  try {
    calibration = sim::resolveCalibration(*type, cal.value("model", ""), values);
  } catch (const sim::ParamError& e) {
    throw ApiError(422, "bad-input", "calibration " + std::to_string(id) + ": " + e.what());
  }

  nlohmann::json runs = nlohmann::json::array();
  for (const auto& [run_id, role] : picked) {
    nlohmann::json entry{{"run", run_id}, {"role", role}};
    try {
      std::string state;
      const CalibrationRun run = storedCalibrationRun(run_id, state);
      entry["specimen"] = run.specimen.label;
      entry["state"] = state;
      if (!run.method) throw MethodError("its method " + run.method_name + " is not known to this metabench");
      SpecimenInfo calibrated = run.specimen;
      calibrated.calibration = calibration;
      calibrated.calibration_id = id;
      const nlohmann::json data = kind->reportRun(*storage_, run, calibrated);
      if (data.is_null())
        throw ApiError(422, "bad-input", "a " + cell_type + " calibration has no report picture");
      entry.update(data);
    } catch (const MethodError& e) {
      entry["error"] = e.what();
    } catch (const sim::ParamError& e) {
      entry["error"] = e.what();
    } catch (const ApiError& e) {
      if (e.code() != "bad-runs") throw;
      entry["error"] = e.what();  // a run no longer there, or of no use to the picture
    }
    runs.push_back(entry);
  }
  return {{"kind", picture},
          {"calibration", cal},
          {"runs", runs},
          {"runs_total", fitted.size() + validation.size()}};
}

}  // namespace metabench::daemon
