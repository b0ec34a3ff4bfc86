// What a calibration of one cell type needs from the daemon: which runs it fits, what it reads of each run,
// its residuals, and the quantities its validation compares. One per calibratable cell type
// (daemon/calibration_*.cpp); the service (daemon/calibration.cpp) does the rest the same way for all.
#pragma once

#include <any>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "analysis/calibration/fit.h"
#include "daemon/methods/method.h"
#include "daemon/storage.h"

namespace metabench::daemon {

// A stored run as a calibration reads it.
struct CalibrationRun {
  std::int64_t id = 0;
  std::string method_name;
  const Method* method = nullptr;
  SpecimenInfo specimen;  // its calibration cleared
  nlohmann::json params;  // the run's frozen method parameters
  bool imported = false;
  std::map<std::string, double> measured;  // results, source measured
};

// A comparison of a calibration's prediction with one run's own recorded data, in the measured unit (a
// mechanism's tracked paths: their RMS distance from the predicted ones, in mm).
struct DataError {
  std::string name;
  std::string unit;
  double value = 0;
};

class CalibrationKind {
 public:
  virtual ~CalibrationKind() = default;
  // The runs of these methods can be fitted (the first is named in refusals).
  virtual std::vector<std::string> methods() const = 0;
  // What a fit reads of this kind of run, in words ("push and return curves").
  virtual std::string fits() const = 0;
  // The results the validation compares, measured against predicted.
  virtual std::vector<std::string> quantities() const = 0;
  // The unit of the residuals ("N").
  virtual std::string residualUnit() const = 0;
  // What the fit needs of one run, read from storage; throws ApiError 422 when the run lacks it.
  virtual std::any load(Storage& storage, const CalibrationRun& run) const = 0;
  // How many residuals that is (for the per-run table).
  virtual std::size_t residualCount(const std::any& data) const = 0;
  // Whether each run is a print of its own (its residuals one cluster: fewer runs than parameters + 1 cannot
  // tell the batch from one print). False for an instrument's calibration: its blocks are never clusters.
  // True leaves it to problem() (FitProblem::blocks_are_clusters: a fold row's folds are the observations
  // when there are too few rows to be clusters).
  virtual bool runsArePrints() const { return true; }
  // Whether dataErrors() gives anything (the validation then loads its runs too).
  virtual bool hasDataErrors() const { return false; }
  // The errors of the prediction under `calibration` (values of the model's calibration parameters; missing:
  // the identity) on `data` (what load() read of one run), beside the results quantities() compares.
  virtual std::vector<DataError> dataErrors(const std::any& data, const sim::ParamValues& calibration) const {
    return {};
  }
  // The residuals over `data` (in run order, one block per run) for fitting `names`.
  virtual analysis::FitProblem problem(const std::vector<std::any>& data,
                                       const std::vector<std::string>& names) const = 0;
  // What the calibration report draws of one of its runs (Service::calibrationReportData): the measurement
  // and the predictions before (`run.specimen`, without calibration) and after (`calibrated`, with this
  // calibration), as JSON. Null (the default): this kind has no report picture. Throws MethodError when the
  // run cannot be predicted again.
  virtual nlohmann::json reportRun(Storage& storage, const CalibrationRun& run,
                                   const SpecimenInfo& calibrated) const {
    return nullptr;
  }
};

// At most `max_points` points of `points` ([[x, y], ...]) spread evenly over it, the last one kept: for
// report data.
nlohmann::json thinPoints(const nlohmann::json& points, std::size_t max_points);

// nullptr for a cell type that cannot be calibrated (yet).
const CalibrationKind* calibrationKind(const std::string& cell_type);

}  // namespace metabench::daemon
