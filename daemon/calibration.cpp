// Calibrations: fits from stored runs, versioned records, the active calibration of a specimen's scope, and
// predictions of stored runs made again (README "Calibration").
#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include <sqlite3.h>

#include "analysis/calibration/fit.h"
#include "daemon/calibration_kinds.h"
#include "daemon/format.h"
#include "daemon/service.h"
#include "sim/cells/cell_type.h"
#include "sim/stop/rigid_stop.h"

#include <spdlog/spdlog.h>

namespace metabench::daemon {

namespace {

// The cell type whose predictor `model` is, or ApiError 422 naming the models there are.
const sim::CellType& typeOfModel(const std::string& model) {
  std::string known;
  for (const auto* t : sim::cellTypes()) {
    if (t->calibrationParams("").empty()) continue;
    for (const auto& m : t->models()) {
      if (m == model) return *t;
      known += (known.empty() ? "" : ", ") + m;
    }
  }
  throw ApiError(422, "bad-model", "no calibratable model '" + model + "' (known: " + known + ")");
}

std::string unitOf(const std::string& name) {
  if (name.size() > 3 && name.compare(name.size() - 3, 3, "_mm") == 0) return "mm";
  return "";
}

// A list of run ids from the body: [3, 5, 6] (the CLI expands "3,5-9").
std::vector<std::int64_t> idList(const nlohmann::json& body, const char* key, bool required) {
  std::vector<std::int64_t> out;
  if (!body.contains(key)) {
    if (required)
      throw ApiError(400, "bad-request", std::string("'") + key + "' is required: a list of run ids");
    return out;
  }
  const auto& v = body[key];
  if (!v.is_array())
    throw ApiError(400, "bad-request", std::string("'") + key + "' must be a list of run ids");
  if (v.size() > 10000) throw ApiError(400, "bad-request", std::string("'") + key + "': at most 10000 runs");
  std::set<std::int64_t> seen;
  for (const auto& e : v) {
    if (!e.is_number_integer() || e.get<std::int64_t>() <= 0)
      throw ApiError(400, "bad-request", std::string("'") + key + "' must hold positive run ids");
    if (seen.insert(e.get<std::int64_t>()).second) out.push_back(e.get<std::int64_t>());
  }
  if (required && out.empty()) throw ApiError(422, "bad-runs", std::string("'") + key + "' is empty");
  return out;
}

struct Scope {
  std::string material, printer, batch;
  std::string text() const {
    std::string out;
    auto add = [&](const char* k, const std::string& v) {
      if (!v.empty()) out += std::string(out.empty() ? "" : ",") + k + "=" + v;
    };
    add("material", material);
    add("printer", printer);
    add("batch", batch);
    return out.empty() ? "any" : out;
  }
  bool matches(const SpecimenInfo& s) const {
    return (material.empty() || material == s.material) && (printer.empty() || printer == s.printer) &&
           (batch.empty() || batch == s.batch);
  }
  nlohmann::json json() const { return {{"material", material}, {"printer", printer}, {"batch", batch}}; }
};

double percentError(double predicted, double measured) {
  return (predicted - measured) / std::abs(measured) * 100.0;
}

}  // namespace

const CalibrationKind* springCalibrationKind();
const CalibrationKind* foldCalibrationKind();
const CalibrationKind* frameCalibrationKind();
const CalibrationKind* mechanismCalibrationKind();

const CalibrationKind* calibrationKind(const std::string& cell_type) {
  if (cell_type == "bistable_spring") return springCalibrationKind();
  if (cell_type == "fold_row") return foldCalibrationKind();
  if (cell_type == "rigid_stop") return frameCalibrationKind();
  if (cell_type == "mechanism") return mechanismCalibrationKind();
  return nullptr;
}

void Service::applyCalibration(SpecimenInfo& specimen, std::int64_t pinned, bool nominal) {
  specimen.calibration_id = 0;
  specimen.calibration.clear();
  if (nominal) return;
  const sim::CellType* type = sim::findCellType(specimen.cell_type);
  if (!type || type->calibrationParams(specimen.model).empty()) {
    if (pinned > 0)
      throw ApiError(422, "bad-calibration",
                     "a " + specimen.cell_type + " specimen's predictor takes no calibration");
    return;
  }
  const int version = type->modelVersion(specimen.model);
  struct Found {
    std::int64_t id = 0;
    std::string params, cell_type, model, state;
    int version = 0;
  };
  Found f = storage_->read([&](sqlite3* db) {
    Found out;
    if (pinned > 0) {
      Statement q(db,
                  "SELECT id, params, cell_type, model, model_version, state FROM calibrations WHERE id=?");
      q.bind(1, pinned);
      if (q.step())
        out = {q.integer(0), q.text(1), q.text(2), q.text(3), q.text(5), static_cast<int>(q.integer(4))};
      return out;
    }
    // At each scope level this bench's own active calibration, then the lab-wide one (README "Many
    // benches"); a lab-wide calibration retired here is not applied here.
    Statement q(db,
                "SELECT id, params, cell_type, model, model_version, state FROM calibrations "
                "WHERE cell_type=? AND model=? AND model_version=? "
                "AND (state='active' OR (lab_state='active' AND state<>'retired')) "
                "AND (batch='' OR batch=?) AND (printer='' OR printer=?) AND (material='' OR material=?) "
                "ORDER BY (batch<>'') DESC, (printer<>'') DESC, (material<>'') DESC, (state='active') DESC, "
                "id DESC LIMIT 1");
    q.bind(1, specimen.cell_type).bind(2, specimen.model).bind(3, static_cast<std::int64_t>(version));
    q.bind(4, specimen.batch).bind(5, specimen.printer).bind(6, specimen.material);
    if (q.step())
      out = {q.integer(0), q.text(1), q.text(2), q.text(3), q.text(5), static_cast<int>(q.integer(4))};
    return out;
  });
  if (f.id == 0) {
    if (pinned > 0) throw ApiError(404, "not-found", "no calibration " + std::to_string(pinned));
    return;
  }
  if (f.cell_type != specimen.cell_type || f.model != specimen.model)
    throw ApiError(422, "bad-calibration",
                   "calibration " + std::to_string(f.id) + " is of the " + f.model + " model (" +
                       f.cell_type + "); specimen " + specimen.label + " is predicted by " + specimen.model);
  if (f.version != version)
    throw ApiError(422, "bad-calibration",
                   "calibration " + std::to_string(f.id) + " was fitted for version " +
                       std::to_string(f.version) + " of the " + f.model +
                       " model; this metabench has version " + std::to_string(version));
  if (f.state == "retired")
    throw ApiError(422, "bad-calibration",
                   "calibration " + std::to_string(f.id) + " is retired; `metabench calibration activate " +
                       std::to_string(f.id) + "` first if it should be used");
  auto params = nlohmann::json::parse(f.params, nullptr, false);
  if (!params.is_object())
    throw ApiError(500, "storage", "calibration " + std::to_string(f.id) + " has unreadable parameters");
  for (const auto& [name, v] : params.items())
    if (v.is_object() && v.contains("value") && v["value"].is_number())
      specimen.calibration[name] = v["value"];
  try {
    specimen.calibration = sim::resolveCalibration(*type, specimen.model, specimen.calibration);
  } catch (const sim::ParamError& e) {
    throw ApiError(422, "bad-calibration", "calibration " + std::to_string(f.id) + ": " + e.what());
  }
  specimen.calibration_id = f.id;
}

namespace {

// What a fit and its validation need of a stored run; throws ApiError for one that cannot be used at all,
// returns an empty optional with `why` for one excluded with a note.
struct RunCheck {
  std::optional<CalibrationRun> run;
  std::string why;
};

}  // namespace

CalibrationRun Service::storedCalibrationRun(std::int64_t id, std::string& state) {
  struct Row {
    bool found = false;
    std::int64_t specimen = 0;
    std::string method, state, source, params;
    std::map<std::string, double> measured;
  };
  Row row = storage_->read([id](sqlite3* db) {
    Row r;
    Statement q(db, "SELECT specimen_id, method, state, source, method_params FROM runs WHERE id=?");
    q.bind(1, id);
    if (!q.step()) return r;
    r = {true, q.integer(0), q.text(1), q.text(2), q.text(3), q.text(4), {}};
    Statement m(db, "SELECT name, value FROM results WHERE run_id=? AND source='measured'");
    m.bind(1, id);
    while (m.step())
      if (!m.isNull(1)) r.measured[m.text(0)] = m.real(1);
    return r;
  });
  if (!row.found) throw ApiError(422, "bad-runs", "no run " + std::to_string(id));
  CalibrationRun run;
  run.id = id;
  run.specimen = loadSpecimen(row.specimen);
  run.method_name = row.method;
  run.method = findMethod(row.method);
  run.params = nlohmann::json::parse(row.params, nullptr, false);
  run.imported = row.source == "imported";
  run.measured = row.measured;
  run.specimen.calibration.clear();
  run.specimen.calibration_id = 0;
  state = row.state;
  return run;
}

nlohmann::json Service::calibrate(const nlohmann::json& body) {
  if (!body.is_object()) throw ApiError(400, "bad-request", "expected a JSON object");
  for (const auto& [k, v] : body.items()) {
    static const std::set<std::string> known = {"model",         "runs",  "params", "scope",
                                                "validate_runs", "kfold", "note",   "activate"};
    if (!known.count(k)) throw ApiError(400, "bad-request", "unknown field '" + k + "'");
  }
  const std::string model = stringField(body, "model", "");
  if (model.empty()) throw ApiError(400, "bad-request", "'model' is required (e.g. bit-cell)");
  const sim::CellType& type = typeOfModel(model);
  const CalibrationKind* kind = calibrationKind(type.name());
  if (!kind) throw ApiError(422, "bad-model", "the " + type.name() + " cell type cannot be calibrated yet");
  const auto run_ids = idList(body, "runs", true);
  const auto validate_ids = idList(body, "validate_runs", false);
  for (auto v : validate_ids)
    if (std::find(run_ids.begin(), run_ids.end(), v) != run_ids.end())
      throw ApiError(422, "bad-runs", "run " + std::to_string(v) + " is both fitted and used for validation");
  int kfold = 0;
  if (body.contains("kfold")) {
    if (!body["kfold"].is_number_integer() || body["kfold"].get<int>() < 2)
      throw ApiError(400, "bad-request", "'kfold' must be a whole number >= 2");
    kfold = body["kfold"].get<int>();
  }
  const std::string note = stringField(body, "note", "");
  const bool activate = body.value("activate", true);

  // The parameters to fit.
  const auto specs = type.calibrationParams(model);
  std::vector<std::string> fit_names;
  if (body.contains("params") && !body["params"].is_null()) {
    if (!body["params"].is_array() || body["params"].empty())
      throw ApiError(400, "bad-request", "'params' must be a non-empty list of parameter names");
    for (const auto& p : body["params"]) {
      if (!p.is_string()) throw ApiError(400, "bad-request", "'params' must hold parameter names");
      const std::string name = p.get<std::string>();
      bool found = false;
      for (const auto& s : specs) found = found || s.name == name;
      if (!found) {
        std::string names;
        for (const auto& s : specs) names += (names.empty() ? "" : ", ") + s.name;
        throw ApiError(
            422, "bad-parameter",
            "the " + model + " model has no calibration parameter '" + name + "' (it has: " + names + ")");
      }
      if (std::find(fit_names.begin(), fit_names.end(), name) == fit_names.end()) fit_names.push_back(name);
    }
  } else {
    for (const auto& s : specs) fit_names.push_back(s.name);
  }

  // The runs: checked one by one; those that did not complete are excluded with a note.
  nlohmann::json excluded = nlohmann::json::array();
  auto load = [&](std::int64_t id) -> std::optional<CalibrationRun> {
    std::string state;
    CalibrationRun run = storedCalibrationRun(id, state);
    if (run.specimen.cell_type != type.name() || run.specimen.model != model)
      throw ApiError(422, "bad-runs",
                     "run " + std::to_string(id) + " is of specimen " + run.specimen.label + ", a " +
                         run.specimen.cell_type + " predicted by " + run.specimen.model + ", not by " +
                         model);
    const auto fitted_methods = kind->methods();
    if (!run.method ||
        std::find(fitted_methods.begin(), fitted_methods.end(), run.method_name) == fitted_methods.end())
      throw ApiError(422, "bad-runs",
                     "run " + std::to_string(id) + " is a " + run.method_name + " run; a " + model +
                         " calibration is fitted from " + fitted_methods[0] + " runs (" + kind->fits() + ")");
    if (state != "completed") {
      excluded.push_back({{"run", id}, {"why", "it is " + state + ", not completed"}});
      return std::nullopt;
    }
    return run;
  };
  std::vector<CalibrationRun> runs, validation;
  for (auto id : run_ids)
    if (auto r = load(id)) runs.push_back(std::move(*r));
  for (auto id : validate_ids)
    if (auto r = load(id)) validation.push_back(std::move(*r));

  // The scope: given, or what the runs' specimens share.
  Scope scope;
  if (body.contains("scope") && !body["scope"].is_null()) {
    const auto& sc = body["scope"];
    if (!sc.is_object()) throw ApiError(400, "bad-request", "'scope' must be an object");
    for (const auto& [k, v] : sc.items()) {
      if (!v.is_string()) throw ApiError(400, "bad-request", "scope '" + k + "' must be a string");
      if (k == "material") {
        scope.material = v;
      } else if (k == "printer") {
        scope.printer = v;
      } else if (k == "batch") {
        scope.batch = v;
      } else {
        throw ApiError(400, "bad-request", "unknown scope key '" + k + "' (known: material, printer, batch)");
      }
    }
    std::vector<std::string> outside;
    for (const auto& r : runs)
      if (!scope.matches(r.specimen))
        outside.push_back("run " + std::to_string(r.id) + " (" + r.specimen.label + ": material '" +
                          r.specimen.material + "', printer '" + r.specimen.printer + "', batch '" +
                          r.specimen.batch + "')");
    if (!outside.empty() && outside.size() == runs.size())
      throw ApiError(422, "bad-scope",
                     "the scope " + scope.text() + " matches none of the runs: " + outside[0] +
                         (outside.size() > 1 ? " and " + std::to_string(outside.size() - 1) + " more" : ""));
    if (!outside.empty())
      throw ApiError(422, "bad-scope",
                     "the scope " + scope.text() + " does not cover " + outside[0] +
                         (outside.size() > 1 ? " and " + std::to_string(outside.size() - 1) + " more" : "") +
                         "; leave those runs out or widen the scope");
  } else if (!runs.empty()) {
    scope = {runs[0].specimen.material, runs[0].specimen.printer, runs[0].specimen.batch};
    for (const auto& r : runs) {
      if (r.specimen.material != scope.material) scope.material.clear();
      if (r.specimen.printer != scope.printer) scope.printer.clear();
      if (r.specimen.batch != scope.batch) scope.batch.clear();
    }
  }
  if (runs.empty()) throw ApiError(422, "bad-runs", "no usable run left to fit: " + excluded.dump());

  // What the fit reads of each run.
  std::vector<std::any> data;
  for (const auto& r : runs) data.push_back(kind->load(*storage_, r));

  auto fitOn = [&](const std::vector<std::any>& d) {
    analysis::FitOptions options;
    options.extra_starts = 2;
    try {
      auto problem = kind->problem(d, fit_names);
      // An instrument's runs are never clusters; a kind whose runs are prints may still decide per problem
      // (a fold row with fewer rows than parameters + 1: its folds are the observations).
      if (!kind->runsArePrints()) {
        problem.blocks_are_clusters = false;
        problem.clusters_are = "none: the runs measure one instrument, not prints";
      }
      return analysis::fitLeastSquares(problem, options);
    } catch (const std::invalid_argument& e) {  // sim::ParamError included
      throw ApiError(422, "cannot-fit", std::string("cannot fit: ") + e.what());
    }
  };
  const analysis::FitResult fit = fitOn(data);
  if (std::count(fit.held.begin(), fit.held.end(), true) == static_cast<long>(fit.held.size()))
    throw ApiError(422, "cannot-identify",
                   "the " + std::to_string(runs.size()) + " usable run" + (runs.size() == 1 ? "" : "s") +
                       " cannot identify any of the " + std::to_string(fit_names.size()) +
                       " parameters apart from one print's own scatter: fit at least " +
                       std::to_string(fit_names.size() + 1) + " runs, or fewer --params; nothing stored");
  sim::ParamValues fitted = sim::resolveCalibration(type, model, {});
  for (std::size_t j = 0; j < fit.names.size(); ++j) fitted[fit.names[j]] = fit.value[j];

  // The calibration it supersedes: the active one of exactly this scope.
  const int version = type.modelVersion(model);
  const std::int64_t superseded = storage_->read([&](sqlite3* db) -> std::int64_t {
    Statement q(
        db,
        "SELECT id FROM calibrations WHERE cell_type=? AND model=? AND model_version=? AND material=? AND "
        "printer=? AND batch=? AND state='active' ORDER BY id DESC LIMIT 1");
    q.bind(1, type.name()).bind(2, model).bind(3, static_cast<std::int64_t>(version));
    q.bind(4, scope.material).bind(5, scope.printer).bind(6, scope.batch);
    return q.step() ? q.integer(0) : 0;
  });

  // Per-quantity errors of predictions on runs: before (what was applied to the run's specimen without this
  // calibration: the active one of its scope, or the nominal model) and after (with this one).
  // `on_data`: what load() read of each of them, for a kind with data errors (else empty).
  auto quantityErrors = [&](const std::vector<CalibrationRun>& on, const sim::ParamValues& after_params,
                            const std::vector<std::any>& on_data) {
    nlohmann::json per_run = nlohmann::json::array();
    std::map<std::string, std::vector<double>> before_abs, after_abs;
    // Data errors, in their units: name -> (unit, before values, after values).
    std::vector<std::string> data_names;
    std::map<std::string, std::string> data_units;
    std::map<std::string, std::vector<double>> data_before, data_after;
    for (std::size_t i = 0; i < on.size(); ++i) {
      const auto& r = on[i];
      SpecimenInfo before = r.specimen, after = r.specimen;
      applyCalibration(before, 0, false);
      after.calibration = after_params;
      nlohmann::json q = nlohmann::json::object();
      try {
        const auto pb = r.method->repredict(before, r.params, r.imported).predicted;
        const auto pa = r.method->repredict(after, r.params, r.imported).predicted;
        for (const auto& name : kind->quantities()) {
          auto m = r.measured.find(name);
          if (m == r.measured.end() || std::abs(m->second) < 1e-12) continue;
          auto value = [&](const std::vector<ResultRow>& rows) -> std::optional<double> {
            for (const auto& row : rows)
              if (row.name == name) return row.value;
            return std::nullopt;
          };
          auto b = value(pb), a = value(pa);
          nlohmann::json e{{"measured", m->second}};
          if (b) {
            e["before"] = *b;
            e["before_error_pct"] = percentError(*b, m->second);
            before_abs[name].push_back(std::abs(percentError(*b, m->second)));
          }
          if (a) {
            e["after"] = *a;
            e["after_error_pct"] = percentError(*a, m->second);
            after_abs[name].push_back(std::abs(percentError(*a, m->second)));
          }
          q[name] = e;
        }
      } catch (const MethodError& e) {
        q["error"] = e.what();
      }
      if (i < on_data.size()) {
        try {
          const auto eb = kind->dataErrors(on_data[i], before.calibration);
          const auto ea = kind->dataErrors(on_data[i], after_params);
          for (std::size_t k = 0; k < eb.size() && k < ea.size(); ++k) {
            const std::string& name = eb[k].name;
            if (!data_units.count(name)) data_names.push_back(name);
            data_units[name] = eb[k].unit;
            data_before[name].push_back(eb[k].value);
            data_after[name].push_back(ea[k].value);
            q[name] = {{"before", eb[k].value}, {"after", ea[k].value}, {"unit", eb[k].unit}};
          }
        } catch (const std::invalid_argument& e) {  // sim::ParamError included
          q["error"] = e.what();
        }
      }
      per_run.push_back({{"run", r.id},
                         {"specimen", r.specimen.label},
                         {"before_calibration", before.calibration_id},
                         {"quantities", q}});
    }
    nlohmann::json summary = nlohmann::json::object();
    for (const auto& name : kind->quantities()) {
      auto stats = [](const std::vector<double>& v) -> nlohmann::json {
        if (v.empty()) return nullptr;
        double sum = 0, mx = 0;
        for (double x : v) {
          sum += x;
          mx = std::max(mx, x);
        }
        return {{"mean_abs_pct", sum / v.size()}, {"max_abs_pct", mx}, {"runs", v.size()}};
      };
      if (!before_abs.count(name) && !after_abs.count(name)) continue;
      summary[name] = {{"before", stats(before_abs[name])}, {"after", stats(after_abs[name])}};
    }
    for (const auto& name : data_names) {
      auto stats = [&](const std::vector<double>& v) -> nlohmann::json {
        double sum = 0, mx = 0;
        for (double x : v) {
          sum += x;
          mx = std::max(mx, x);
        }
        return {{"mean", sum / v.size()}, {"max", mx}, {"runs", v.size()}, {"unit", data_units[name]}};
      };
      summary[name] = {{"before", stats(data_before[name])}, {"after", stats(data_after[name])}};
    }
    return nlohmann::json{{"summary", summary}, {"runs", per_run}};
  };

  nlohmann::json validation_json;
  std::vector<std::any> validation_data;
  if (kind->hasDataErrors())
    for (const auto& r : validation) validation_data.push_back(kind->load(*storage_, r));
  if (!validation.empty()) validation_json["held_out"] = quantityErrors(validation, fitted, validation_data);
  if (kfold > 0) {
    if (kfold > static_cast<int>(runs.size()))
      throw ApiError(422, "bad-runs",
                     "kfold " + std::to_string(kfold) + " needs at least as many usable runs (" +
                         std::to_string(runs.size()) + ")");
    std::vector<CalibrationRun> held_all;
    nlohmann::json fold_runs = nlohmann::json::array();
    std::map<std::string, std::vector<double>> dummy;
    nlohmann::json folds = nlohmann::json::array();
    for (int k = 0; k < kfold; ++k) {
      std::vector<std::any> train, held_data;
      std::vector<CalibrationRun> held;
      for (std::size_t i = 0; i < runs.size(); ++i) {
        if (static_cast<int>(i % kfold) == k) {
          held.push_back(runs[i]);
          if (kind->hasDataErrors()) held_data.push_back(data[i]);
        } else {
          train.push_back(data[i]);
        }
      }
      const auto f = fitOn(train);
      sim::ParamValues p = sim::resolveCalibration(type, model, {});
      for (std::size_t j = 0; j < f.names.size(); ++j) p[f.names[j]] = f.value[j];
      folds.push_back({{"fold", k}, {"params", p}, {"errors", quantityErrors(held, p, held_data)}});
    }
    validation_json["kfold"] = {{"k", kfold}, {"folds", folds}};
  }
  const nlohmann::json in_sample =
      quantityErrors(runs, fitted, kind->hasDataErrors() ? data : std::vector<std::any>{});

  // The record.
  nlohmann::json params = nlohmann::json::object();
  for (const auto& s : specs) {
    auto it = std::find(fit.names.begin(), fit.names.end(), s.name);
    nlohmann::json p{{"value", fitted[s.name]}, {"unit", unitOf(s.name)}};
    if (it == fit.names.end()) {
      p["sigma"] = nullptr;
      p["status"] = "not fitted";
    } else {
      const std::size_t j = it - fit.names.begin();
      p["sigma"] = std::isfinite(fit.sigma[j]) ? nlohmann::json(fit.sigma[j]) : nlohmann::json();
      p["status"] = fit.held[j] ? "held (not identified)" : fit.at_bound[j] ? "at bound" : "fitted";
    }
    params[s.name] = p;
  }
  nlohmann::json unidentified = nlohmann::json::array();
  for (const auto& d : fit.unidentified) {
    nlohmann::json w = nlohmann::json::object();
    for (const auto& [n, x] : d.weights) w[n] = x;
    unidentified.push_back({{"direction", w},
                            {"sigma", std::isfinite(d.sigma) ? nlohmann::json(d.sigma) : nlohmann::json()},
                            {"held", d.held}});
  }
  nlohmann::json correlation = nlohmann::json::array();
  for (Eigen::Index a = 0; a < fit.correlation.rows(); ++a) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index b = 0; b < fit.correlation.cols(); ++b) row.push_back(fit.correlation(a, b));
    correlation.push_back(row);
  }
  nlohmann::json per_run = nlohmann::json::array();
  for (std::size_t i = 0; i < runs.size(); ++i)
    per_run.push_back({{"run", runs[i].id},
                       {"specimen", runs[i].specimen.label},
                       {"residuals", kind->residualCount(data[i])},
                       {"rms_before", fit.block_rms_start[i]},
                       {"rms_after", fit.block_rms[i]}});
  nlohmann::json fit_json{{"fitted", fit.names},
                          {"correlation", {{"names", fit.names}, {"matrix", correlation}}},
                          {"unidentified", unidentified},
                          {"per_run", per_run},
                          {"excluded", excluded},
                          {"quantities", in_sample},
                          {"iterations", fit.iterations},
                          {"evaluations", fit.evaluations},
                          {"starts", fit.starts},
                          {"converged", fit.converged},
                          {"residuals", fit.residual_count},
                          {"clusters", {{"count", fit.clusters}, {"are", fit.clusters_are}}},
                          {"seconds", fit.seconds},
                          {"seconds_per_evaluation", fit.seconds_per_evaluation},
                          {"loss", "huber"},
                          {"scope_from", body.contains("scope") ? "given" : "shared by the runs"}};
  nlohmann::json runs_json = nlohmann::json::array();
  for (const auto& r : runs) runs_json.push_back(r.id);
  const std::string created = nowIso();
  const std::string state = activate ? "active" : "inactive";
  const std::int64_t id =
      request([&](sqlite3* db) {
        if (activate && superseded > 0) {
          Statement u(db, "UPDATE calibrations SET state='inactive' WHERE id=?");
          u.bind(1, superseded);
          u.step();
        }
        Statement ins(db,
                      "INSERT INTO calibrations(cell_type, material, printer, params, residual, "
                      "runs, supersedes, created_at, model, model_version, batch, state, "
                      "residual_start, unit, fit, validation, note) "
                      "VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)");
        ins.bind(1, type.name()).bind(2, scope.material).bind(3, scope.printer);
        ins.bind(4, params.dump()).bind(5, fit.rms).bind(6, runs_json.dump());
        if (superseded > 0) {
          ins.bind(7, superseded);
        } else {
          ins.bindNull(7);
        }
        ins.bind(8, created).bind(9, model).bind(10, static_cast<std::int64_t>(version));
        ins.bind(11, scope.batch).bind(12, state).bind(13, fit.rms_start);
        ins.bind(14, kind->residualUnit()).bind(15, fit_json.dump());
        if (validation_json.is_null()) {
          ins.bindNull(16);
        } else {
          ins.bind(16, validation_json.dump());
        }
        ins.bind(17, note);
        ins.step();
        return nlohmann::json(sqlite3_last_insert_rowid(db));
      }).get<std::int64_t>();
  if (type.name() == "rigid_stop") loadFrameCalibration();
  return getCalibration(id);
}

void Service::loadFrameCalibration() {
  struct Active {
    std::int64_t id = 0;
    double value = 0;
  };
  const Active a = storage_->read([](sqlite3* db) {
    Active out;
    Statement q(
        db,
        "SELECT id, params FROM calibrations WHERE cell_type='rigid_stop' AND state='active' ORDER BY id "
        "DESC LIMIT 1");
    if (q.step()) {
      const auto params = nlohmann::json::parse(q.text(1), nullptr, false);
      if (params.is_object() && params.contains("frame_compliance_mm_per_n") &&
          params["frame_compliance_mm_per_n"].value("value", nlohmann::json()).is_number()) {
        out = {q.integer(0), params["frame_compliance_mm_per_n"]["value"].get<double>()};
      }
    }
    return out;
  });
  bench_->setFrameCalibration(a.id, a.value);
  if (a.id > 0) spdlog::info("frame compliance {} mm/N from calibration {}", a.value, a.id);
}

nlohmann::json Service::calibrateFrame(const nlohmann::json& body) {
  if (!body.is_object()) throw ApiError(400, "bad-request", "expected a JSON object");
  for (const auto& [k, v] : body.items())
    if (k != "params" && k != "stiffness_n_per_mm" && k != "note")
      throw ApiError(400, "bad-request", "unknown field '" + k + "'");
  constexpr const char* kLabel = "load-frame-stop";
  // Everything the request says is checked before the rigid stop is registered or anything moves: the
  // run's parameters against the frame method's (submitRun checks them again, with the plan).
  FrameCalibration frame;
  if (body.contains("note")) frame.note = stringField(body, "note", "");
  nlohmann::json run_body{{"method", "frame"}, {"specimen", kLabel}};
  if (body.contains("params")) run_body["params"] = body["params"];
  const Method* method = findMethod("frame");
  if (!method) throw ApiError(500, "internal", "the frame method is not registered");
  checkRunParams(*method, parseRunRequest(run_body));
  if (body.contains("stiffness_n_per_mm") &&
      !(body["stiffness_n_per_mm"].is_number() && body["stiffness_n_per_mm"].get<double>() > 0))
    throw ApiError(422, "bad-parameter", "stiffness_n_per_mm must be a positive number (N/mm)");
  // The rigid stop: the one registered under its label, else a new one.
  std::int64_t specimen = storage_->read([&](sqlite3* db) -> std::int64_t {
    Statement q(db, "SELECT id, cell_type FROM specimens WHERE label=?");
    q.bind(1, std::string(kLabel));
    if (!q.step()) return 0;
    if (q.text(1) != "rigid_stop")
      throw ApiError(
          409, "conflict",
          std::string("specimen '") + kLabel + "' exists but is a " + q.text(1) + ", not a rigid_stop");
    return q.integer(0);
  });
  if (specimen == 0) {
    nlohmann::json add{{"type", "rigid_stop"},
                       {"label", kLabel},
                       {"notes", "the block the frame method pushes to calibrate the load frame"}};
    if (body.contains("stiffness_n_per_mm"))
      add["params"] = {{"stiffness_n_per_mm", body["stiffness_n_per_mm"]}};
    specimen = addSpecimen(add)["id"];
  }
  run_body["specimen"] = specimen;
  return frameCalibration(queueRun(run_body, &frame));
}

namespace {

// Why the frame calibration of `run` (its record, ended but not completed) stores nothing.
std::string frameRunFailed(const nlohmann::json& run) {
  const std::string error = run.value("error", std::string());
  return "the frame run " + run["id"].dump() + " ended " + run["state"].get<std::string>() +
         (error.empty() ? "" : ": " + error) + "; no frame calibration stored";
}

}  // namespace

nlohmann::json Service::frameCalibration(std::int64_t run_id) {
  FrameCalibration frame;
  {
    std::lock_guard lock(mutex_);
    auto it = frame_calibrations_.find(run_id);
    if (it == frame_calibrations_.end())
      throw ApiError(404, "not-found",
                     "no frame calibration with run " + std::to_string(run_id) + " since the daemon started");
    frame = it->second;
  }
  const nlohmann::json run = getRun(run_id);
  nlohmann::json out{{"run", run},
                     {"calibration", nullptr},
                     {"error", nullptr},
                     {"location", "/api/v1/calibrations/frame/" + std::to_string(run_id)}};
  const std::string run_state = run["state"];
  if (frame.done && frame.calibration_id > 0) {
    out["state"] = "completed";
    out["calibration"] = getCalibration(frame.calibration_id);
  } else if (frame.done) {
    out["state"] = "failed";
    out["error"] = frame.error;
  } else if (run_state == "queued" || run_state == "running") {
    out["state"] = run_state;
  } else if (run_state == "completed") {
    out["state"] = "fitting";  // the worker fits it next
  } else {
    // Ended otherwise (an abort before it started never reaches the worker).
    out["state"] = "failed";
    out["error"] = frameRunFailed(run);
  }
  return out;
}

void Service::finishFrameCalibration(std::int64_t run_id) {
  std::optional<std::string> note;
  {
    std::lock_guard lock(mutex_);
    auto it = frame_calibrations_.find(run_id);
    if (it == frame_calibrations_.end()) return;
    note = it->second.note;
  }
  std::int64_t calibration_id = 0;
  std::string error;
  try {
    const nlohmann::json run = getRun(run_id);
    if (run["state"] != "completed") {
      error = frameRunFailed(run);
    } else {
      nlohmann::json cal{{"model", sim::kRigidStopModel}, {"runs", {run_id}}};
      cal["note"] = note.value_or("metabench calibrate-frame: run " + std::to_string(run_id) +
                                  " against the rigid stop load-frame-stop");
      calibration_id = calibrate(cal)["id"];
    }
  } catch (const std::exception& e) {
    error = "the frame calibration of run " + std::to_string(run_id) + " was not stored: " + e.what();
  }
  if (!error.empty()) spdlog::warn("calibrate-frame: {}", error);
  std::lock_guard lock(mutex_);
  FrameCalibration& frame = frame_calibrations_[run_id];
  frame.done = true;
  frame.calibration_id = calibration_id;
  frame.error = error;
}

namespace {

constexpr const char* kCalibrationColumns =
    "id, cell_type, model, model_version, material, printer, batch, state, params, residual_start, residual, "
    "unit, runs, supersedes, created_at, note, fit, validation, origin_bench, origin_local_id, "
    "origin_global_id, "
    "lab_state";

nlohmann::json calibrationRow(Statement& q, bool full) {
  auto parse = [](const std::string& t) { return nlohmann::json::parse(t, nullptr, false); };
  nlohmann::json out{
      {"id", q.integer(0)},
      {"cell_type", q.text(1)},
      {"model", q.text(2)},
      {"model_version", q.integer(3)},
      {"scope", {{"material", q.text(4)}, {"printer", q.text(5)}, {"batch", q.text(6)}}},
      {"state", q.text(7)},
      {"params", parse(q.text(8))},
      {"residual",
       {{"before", q.isNull(9) ? nlohmann::json() : nlohmann::json(q.real(9))},
        {"after", q.isNull(10) ? nlohmann::json() : nlohmann::json(q.real(10))},
        {"unit", q.text(11)}}},
      {"runs", parse(q.text(12))},
      {"supersedes", q.isNull(13) ? nlohmann::json() : nlohmann::json(q.integer(13))},
      {"created_at", q.text(14)},
      {"note", q.text(15)},
      // Pulled from the lab database: the bench it was fitted on and its ids there; null: here.
      {"origin", q.isNull(18) ? nlohmann::json()
                              : nlohmann::json{{"bench", q.text(18)},
                                               {"local_id", q.integer(19)},
                                               {"global_id", q.integer(20)}}},
      {"lab_state", q.isNull(21) ? nlohmann::json() : nlohmann::json(q.text(21))}};
  if (full) {
    out["fit"] = parse(q.text(16));
    out["validation"] = q.isNull(17) ? nlohmann::json() : parse(q.text(17));
  }
  return out;
}

}  // namespace

nlohmann::json Service::listCalibrations() {
  return storage_->read([](sqlite3* db) {
    nlohmann::json out = nlohmann::json::array();
    Statement q(db,
                (std::string("SELECT ") + kCalibrationColumns + " FROM calibrations ORDER BY id").c_str());
    while (q.step()) out.push_back(calibrationRow(q, false));
    return out;
  });
}

nlohmann::json Service::getCalibration(std::int64_t id) {
  auto out = storage_->read([id](sqlite3* db) {
    Statement q(db, (std::string("SELECT ") + kCalibrationColumns + " FROM calibrations WHERE id=?").c_str());
    q.bind(1, id);
    if (!q.step()) return nlohmann::json();
    auto c = calibrationRow(q, true);
    // Which calibrations it was superseded by, and how many runs predicted with it.
    Statement s(db, "SELECT id FROM calibrations WHERE supersedes=? ORDER BY id");
    s.bind(1, id);
    c["superseded_by"] = nlohmann::json::array();
    while (s.step()) c["superseded_by"].push_back(s.integer(0));
    Statement u(db, "SELECT count(*) FROM runs WHERE calibration_id=?");
    u.bind(1, id);
    u.step();
    c["used_by_runs"] = u.integer(0);
    return c;
  });
  if (out.is_null()) throw ApiError(404, "not-found", "no calibration " + std::to_string(id));
  return out;
}

nlohmann::json Service::setCalibrationState(std::int64_t id, const std::string& state) {
  if (state != "active" && state != "retired")
    throw ApiError(400, "bad-request", "a calibration can be made 'active' or 'retired'");
  auto current = getCalibration(id);
  request([&](sqlite3* db) {
    if (state == "active") {
      // The one active calibration of its scope.
      Statement u(
          db,
          "UPDATE calibrations SET state='inactive' WHERE state='active' AND id<>? AND cell_type=? AND "
          "model=? AND material=? AND printer=? AND batch=?");
      u.bind(1, id)
          .bind(2, current["cell_type"].get<std::string>())
          .bind(3, current["model"].get<std::string>());
      u.bind(4, current["scope"]["material"].get<std::string>());
      u.bind(5, current["scope"]["printer"].get<std::string>());
      u.bind(6, current["scope"]["batch"].get<std::string>());
      u.step();
    }
    Statement s(db, "UPDATE calibrations SET state=? WHERE id=?");
    s.bind(1, state).bind(2, id);
    s.step();
    return nlohmann::json();
  });
  if (current["cell_type"] == "rigid_stop") loadFrameCalibration();
  return getCalibration(id);
}

nlohmann::json Service::repredict(const nlohmann::json& body) {
  if (!body.is_object()) throw ApiError(400, "bad-request", "expected a JSON object");
  for (const auto& [k, v] : body.items())
    if (k != "runs" && k != "calibration") throw ApiError(400, "bad-request", "unknown field '" + k + "'");
  const auto ids = idList(body, "runs", true);
  std::int64_t pinned = 0;
  bool nominal = false;
  if (!body.contains("calibration"))
    throw ApiError(400, "bad-request", "'calibration' is required: a calibration id or \"none\"");
  const auto& c = body["calibration"];
  if (c.is_string() && c.get<std::string>() == "none") {
    nominal = true;
  } else if (c.is_number_integer() && c.get<std::int64_t>() > 0) {
    pinned = c.get<std::int64_t>();
  } else {
    throw ApiError(400, "bad-request", "'calibration' must be a calibration id or \"none\"");
  }
  struct Work {
    std::int64_t run;
    std::vector<ResultRow> rows;
  };
  std::vector<Work> work;
  for (auto id : ids) {
    auto run = runRecord(id);
    if (run.is_null()) throw ApiError(404, "not-found", "no run " + std::to_string(id));
    const Method* method = findMethod(run["method"].get<std::string>());
    if (!method) throw ApiError(422, "bad-runs", "run " + std::to_string(id) + ": unknown method");
    SpecimenInfo specimen = loadSpecimen(run["specimen"].get<std::int64_t>());
    applyCalibration(specimen, pinned, nominal);
    try {
      work.push_back({id, method->repredict(specimen, run["params"], run["source"] == "imported").predicted});
    } catch (const MethodError& e) {
      throw ApiError(422, "cannot-predict", "run " + std::to_string(id) + ": " + e.what());
    } catch (const sim::ParamError& e) {
      throw ApiError(422, "cannot-predict", "run " + std::to_string(id) + ": " + e.what());
    }
  }
  const std::int64_t cal = nominal ? 0 : pinned;
  const std::string created = nowIso();
  request([&](sqlite3* db) {
    Statement ins(
        db,
        "INSERT OR REPLACE INTO repredictions(run_id, calibration_id, name, value, unit, created_at) "
        "VALUES(?,?,?,?,?,?)");
    for (const auto& w : work) {
      for (const auto& r : w.rows) {
        ins.reset();
        ins.bind(1, w.run).bind(2, cal).bind(3, r.name);
        if (r.value) {
          ins.bind(4, *r.value);
        } else {
          ins.bindNull(4);
        }
        ins.bind(5, r.unit).bind(6, created);
        ins.step();
      }
    }
    return nlohmann::json();
  });
  nlohmann::json out = nlohmann::json::array();
  for (const auto& w : work) {
    nlohmann::json rows = nlohmann::json::object();
    for (const auto& r : w.rows)
      rows[r.name] = {{"value", r.value ? nlohmann::json(*r.value) : nlohmann::json()}, {"unit", r.unit}};
    out.push_back({{"run", w.run}, {"calibration_id", cal}, {"predicted", rows}});
  }
  return out;
}

}  // namespace metabench::daemon
