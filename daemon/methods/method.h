// A test method: its parameters, how it turns a specimen into a checked plan (with the prediction), how it
// mounts the virtual specimen on a simulated bench, and how it computes results from the recorded samples.
#pragma once

#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/bench.h"
#include "daemon/observer.h"
#include "daemon/plan.h"
#include "sim/cells/cell_type.h"
#include "sim/params.h"

struct sqlite3;

namespace metabench::daemon {

// Refusal before anything moves: bad parameters, limits beyond the bench, a dry run that would trip.
class MethodError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct SpecimenInfo {
  std::int64_t id = 0;
  std::string label;
  std::string cell_type;
  std::string model;
  sim::ParamValues params;
  sim::ParamLists lists;  // list parameters (a fold row's hinge thickness per cell)
  std::string material;
  std::string design;  // the design document (a mechanism's JSON file), empty for types without one
  std::string printer;
  std::string batch;
  // The calibration its predictions use (resolved by the service: the run's pin, else the active one of the
  // most specific matching scope); 0 and empty values: the nominal model.
  std::int64_t calibration_id = 0;
  sim::ParamValues calibration;
  // As the simulator sees it, with the calibration its predictor applies.
  sim::CellSpec cell() const { return {cell_type, model, material, params, lists, design, calibration}; }
};

struct Prepared {
  Plan plan;
  nlohmann::json params;             // resolved method parameters, frozen into the run
  std::vector<ResultRow> predicted;  // the simulator's prediction for the nominal specimen
  std::vector<ResultRow> truth;      // simulated bench only: the virtual specimen's hidden truth
  // The predicted curve behind `predicted`, stored once with the run (table predictions) for reports:
  // {"push": [[d_mm, f_n], ...], "return": [...] in the order travelled, "key_points": {...}}; null if none.
  nlohmann::json predicted_curve;
  nlohmann::json dry_run;  // what the dry run checked, for the run record
};

struct RunSamples {
  std::vector<double> deflection_mm, force_n, position_mm;
  std::vector<int> phase;
  std::vector<double> t_s;  // filled for recordings (analyseRecording)
};

// A recording made elsewhere, analysed as a run of this method: the parameters it was analysed with, the
// prediction for the specimen over the recorded stroke, and the measured results and events.
struct RecordingAnalysis {
  nlohmann::json params = nlohmann::json::object();
  std::vector<ResultRow> predicted;
  nlohmann::json predicted_curve;
  std::vector<ResultRow> measured;
  std::vector<EventRecord> events;  // run_id left 0
};

// A stored run's prediction made again (another calibration, metabench repredict).
struct Repredicted {
  std::vector<ResultRow> predicted;
  nlohmann::json predicted_curve;
};

class Method {
 public:
  virtual ~Method() = default;
  virtual std::string name() const = 0;
  virtual std::string summary() const = 0;
  virtual const std::vector<sim::ParamSpec>& params() const = 0;
  // A parameter given as a word rather than a number (e.g. raw_every=log): its number, or nullopt.
  virtual std::optional<double> paramWord(const std::string& name, const std::string& word) const {
    return std::nullopt;
  }
  // Resolves parameters, builds the plan, checks it against the bench (dry run on the simulator).
  // Throws MethodError with the reason. Any thread; the bench is only read.
  virtual Prepared prepare(const SpecimenInfo& specimen, const sim::ParamValues& given,
                           Bench& bench) const = 0;
  // On a simulated bench, before execution: mount the virtual specimen for this specimen (`resume`: a resumed
  // run, whose specimen has already been through resume->next_cycle cycles).
  virtual void mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench,
                     const ResumePoint* resume) const = 0;
  // After a completed execution: measured results from the recorded samples (methods without an observer;
  // their runs are short enough to be read back whole).
  virtual std::vector<ResultRow> analyse(const SpecimenInfo& specimen, const Prepared& prepared,
                                         const RunSamples& samples) const = 0;
  // A method that watches its run online: a fresh observer per execution (nullptr: none). Its results
  // replace analyse().
  virtual std::unique_ptr<RunObserver> observer(const SpecimenInfo& specimen,
                                                const Prepared& prepared) const {
    return nullptr;
  }
  // Whether an interrupted run of this method can be resumed (it cycles and checkpoints).
  virtual bool resumable() const { return false; }
  // Analyses a recording made on another instrument exactly as a live run's samples (deflection from contact,
  // phase push/return split at the deepest point). Throws MethodError when the method cannot (the default)
  // or the recording does not hold what it needs.
  virtual RecordingAnalysis analyseRecording(const SpecimenInfo& specimen, const RunSamples& samples) const {
    throw MethodError("the " + name() + " method cannot analyse recordings made elsewhere");
  }
  // The prediction of a stored run made again for `specimen` with its calibration: `params` are the run's
  // frozen parameters (as resolved at submission), `imported` says the run is a recording made elsewhere
  // (predicted along its recorded stroke, as analyseRecording did). Needs no bench; nothing moves. Throws
  // MethodError when the method cannot (the default).
  virtual Repredicted repredict(const SpecimenInfo& specimen, const nlohmann::json& params,
                                bool imported) const {
    throw MethodError("the " + name() + " method cannot predict stored runs again");
  }
};

// The method table.
const std::vector<std::unique_ptr<Method>>& methods();
const Method* findMethod(const std::string& name);

}  // namespace metabench::daemon
