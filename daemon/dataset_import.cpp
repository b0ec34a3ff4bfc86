// Dataset files: parsed and checked (dataset_import.h), then stored as an imported run of a registered
// specimen, the specimen registered first where it is not yet: all of it or nothing.
#include "daemon/dataset_import.h"

#include <sqlite3.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <sstream>

#include "daemon/methods/fold_method.h"
#include "daemon/service.h"
#include "sim/fold/fold_model.h"

namespace metabench::daemon {

namespace {

class Checker {
 public:
  explicit Checker(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void fail(const std::string& where, const std::string& what) const {
    throw ApiError(422, "bad-input", file_ + ": " + (where.empty() ? "" : where + ": ") + what);
  }

  // Every key of `object` among `known`; `where` names the object in messages.
  void keys(const nlohmann::json& object, const std::string& where,
            const std::vector<std::string>& known) const {
    if (!object.is_object()) fail(where, "expected an object");
    for (const auto& [k, v] : object.items()) {
      if (std::find(known.begin(), known.end(), k) != known.end()) continue;
      std::string names;
      for (const auto& n : known) names += (names.empty() ? "" : ", ") + n;
      fail(path(where, k), "unknown key (known: " + names + ")");
    }
  }

  std::string text(const nlohmann::json& object, const std::string& where, const std::string& key,
                   bool required) const {
    if (!object.contains(key)) {
      if (required) fail(path(where, key), "missing");
      return {};
    }
    const auto& v = object[key];
    if (!v.is_string() || v.get<std::string>().empty()) fail(path(where, key), "expected a non-empty string");
    return v.get<std::string>();
  }

  void texts(const nlohmann::json& object, const std::string& where, const std::string& key) const {
    if (!object.contains(key)) return;
    const auto& v = object[key];
    if (!v.is_array()) fail(path(where, key), "expected a list of strings");
    for (std::size_t i = 0; i < v.size(); ++i)
      if (!v[i].is_string()) fail(path(where, key) + "[" + std::to_string(i) + "]", "expected a string");
  }

  double number(const nlohmann::json& object, const std::string& where, const std::string& key) const {
    const auto& v = object[key];
    if (!v.is_number() || !std::isfinite(v.get<double>())) fail(path(where, key), "expected a number");
    return v.get<double>();
  }

  static std::string path(const std::string& where, const std::string& key) {
    return where.empty() ? key : where + "." + key;
  }

 private:
  std::string file_;
};

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

Dataset parseDataset(std::string_view text, const std::string& file) {
  const Checker c(file);
  const auto doc = nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  if (doc.is_discarded()) c.fail("", "not a JSON document");
  c.keys(doc, "", {"metabench_dataset", "title", "source", "specimen", "run"});
  if (!doc.contains("metabench_dataset"))
    c.fail("metabench_dataset", "missing (the format version: 1); is this a metabench dataset?");
  if (!doc["metabench_dataset"].is_number_integer() || doc["metabench_dataset"].get<int>() != 1)
    c.fail("metabench_dataset",
           "version " + doc["metabench_dataset"].dump() + " is not supported (known: 1)");
  Dataset d;
  d.file = file;
  d.title = c.text(doc, "", "title", true);

  if (!doc.contains("source")) c.fail("source", "missing (where the numbers come from)");
  const auto& source = doc["source"];
  c.keys(source, "source", {"citation", "where", "quote", "doi", "given", "not_given", "assumed"});
  c.text(source, "source", "citation", true);
  c.text(source, "source", "where", true);
  c.text(source, "source", "quote", false);
  c.text(source, "source", "doi", false);
  for (const char* k : {"given", "not_given", "assumed"}) c.texts(source, "source", k);
  d.source = source;

  if (!doc.contains("specimen")) c.fail("specimen", "missing");
  try {
    d.specimen = checkSpecimen(doc["specimen"]);
  } catch (const ApiError& e) {
    c.fail("specimen", e.what());
  }
  if (d.specimen.label.empty())
    c.fail("specimen.label", "missing (the dataset's specimen is found again by its label)");

  if (!doc.contains("run")) c.fail("run", "missing");
  const auto& run = doc["run"];
  c.keys(run, "run", {"method", "folds"});
  d.method = c.text(run, "run", "method", true);
  if (d.method != "fold")
    c.fail("run.method", "'" + d.method + "': only fold runs can be imported from a dataset");
  if (const sim::CellType* type = sim::findCellType(d.specimen.type)) {
    const auto m = type->methods();
    if (std::find(m.begin(), m.end(), d.method) == m.end())
      c.fail("run.method", "the " + d.method + " method does not test a " + d.specimen.type + " specimen");
  }
  if (!run.contains("folds")) c.fail("run.folds", "missing");
  const auto& folds = run["folds"];
  if (!folds.is_array() || folds.empty())
    c.fail("run.folds", "expected a non-empty list of folds in the order they happened");
  const auto& hinges = d.specimen.lists.at(sim::kHingeThicknessKey);
  std::set<int> cells;
  double last_position = -1;
  for (std::size_t i = 0; i < folds.size(); ++i) {
    const std::string where = "run.folds[" + std::to_string(i) + "]";
    const auto& f = folds[i];
    c.keys(f, where, {"cell", "force_n", "position_mm", "hinge_thickness_mm"});
    DatasetFold fold;
    if (!f.contains("cell")) c.fail(where + ".cell", "missing");
    if (!f["cell"].is_number_integer() || f["cell"].get<long long>() < 0 ||
        f["cell"].get<long long>() >= static_cast<long long>(hinges.size()))
      c.fail(where + ".cell", f["cell"].dump() + " is not a cell of the row (0 to " +
                                  std::to_string(hinges.size() - 1) + ", from the left)");
    fold.cell = f["cell"].get<int>();
    if (!cells.insert(fold.cell).second)
      c.fail(where + ".cell", "cell " + std::to_string(fold.cell) + " folds twice");
    if (!f.contains("force_n")) c.fail(where + ".force_n", "missing");
    fold.force_n = c.number(f, where, "force_n");
    if (!(fold.force_n > 0)) c.fail(where + ".force_n", num(fold.force_n) + " N is not a positive force");
    if (f.contains("position_mm")) {
      fold.position_mm = c.number(f, where, "position_mm");
      if (!(*fold.position_mm > last_position) || *fold.position_mm < 0)
        c.fail(where + ".position_mm", num(*fold.position_mm) +
                                           " mm: the compressions must be at least 0 and increase from fold "
                                           "to fold");
      last_position = *fold.position_mm;
    }
    if (f.contains("hinge_thickness_mm")) {
      const double t = c.number(f, where, "hinge_thickness_mm");
      if (std::abs(t - hinges[fold.cell]) > 1e-9)
        c.fail(where + ".hinge_thickness_mm", num(t) + " mm, but cell " + std::to_string(fold.cell) +
                                                  " of the specimen has a " + num(hinges[fold.cell]) +
                                                  " mm hinge");
    }
    d.folds.push_back(fold);
  }
  return d;
}

namespace {

// Why a stored specimen is not the dataset's (empty: it is): its design (type, model, material, parameters)
// and, unless `design_only`, its printer and batch.
std::string differs(const SpecimenInfo& s, const SpecimenFields& f, bool design_only) {
  auto list = [](const std::vector<double>& v) { return nlohmann::json(v).dump(); };
  if (s.cell_type != f.type) return "it is a " + s.cell_type + ", the dataset's a " + f.type;
  if (s.model != f.model) return "its model is " + s.model + ", the dataset's " + f.model;
  if (s.material != f.material)
    return "its material is '" + s.material + "', the dataset's '" + f.material + "'";
  if (!design_only && s.printer != f.printer)
    return "its printer is '" + s.printer + "', the dataset's '" + f.printer + "'";
  if (!design_only && s.batch != f.batch)
    return "its batch is '" + s.batch + "', the dataset's '" + f.batch + "'";
  for (const auto& [k, v] : f.lists) {
    auto it = s.lists.find(k);
    if (it == s.lists.end() || it->second != v)
      return "its " + k + " is " + (it == s.lists.end() ? "not set" : list(it->second)) + ", the dataset's " +
             list(v);
  }
  for (const auto& [k, v] : f.params) {
    auto it = s.params.find(k);
    if (it == s.params.end() || std::abs(it->second - v) > 1e-12 * std::max(1.0, std::abs(v)))
      return "its " + k + " is " + (it == s.params.end() ? "not set" : num(it->second)) + ", the dataset's " +
             num(v);
  }
  return {};
}

}  // namespace

nlohmann::json Service::importDataset(const Dataset& d, std::int64_t specimen_id) {
  const Method* method = findMethod(d.method);
  if (!method) throw ApiError(422, "unknown-method", "unknown method '" + d.method + "'");
  // The specimen as the dataset describes it; a given one must be that.
  SpecimenInfo specimen;
  specimen.label = d.specimen.label;
  specimen.cell_type = d.specimen.type;
  specimen.model = d.specimen.model;
  specimen.material = d.specimen.material;
  specimen.printer = d.specimen.printer;
  specimen.batch = d.specimen.batch;
  specimen.params = d.specimen.params;
  specimen.lists = d.specimen.lists;
  if (specimen_id > 0) {
    SpecimenInfo given = loadSpecimen(specimen_id);
    if (std::string why = differs(given, d.specimen, true); !why.empty())
      throw ApiError(422, "refused",
                     d.file + ": specimen " + std::to_string(specimen_id) + " (" + given.label +
                         ") is not the dataset's specimen: " + why);
    specimen = given;
  }
  checkMethodApplies(d.method, specimen);
  std::vector<AttributedFold> folds;
  for (const auto& f : d.folds) {
    AttributedFold a;
    a.fold.force_n = f.force_n;
    a.fold.position_mm = f.position_mm.value_or(std::numeric_limits<double>::quiet_NaN());
    a.cell = f.cell;
    folds.push_back(a);
  }
  RecordingAnalysis analysed;
  try {
    analysed = foldResultsAnalysis(specimen, folds);
  } catch (const MethodError& e) {
    throw ApiError(422, "refused", d.file + ": " + e.what());
  }
  const std::string citation = d.source.value("citation", "");
  const std::string where = d.source.value("where", "");
  const nlohmann::json source_file{{"file", d.file},     {"kind", "dataset"},       {"title", d.title},
                                   {"source", d.source}, {"folds", d.folds.size()}, {"samples", 0}};
  std::vector<ResultRow> rows = analysed.predicted;
  rows.insert(rows.end(), analysed.measured.begin(), analysed.measured.end());
  const std::string now = nowIso();
  const nlohmann::json stored = request([&](sqlite3* db) {
    std::int64_t sid = specimen_id;
    bool registered = false;
    if (sid == 0) {
      // Found again by its label (and then it must be the dataset's), or registered now.
      Statement q(
          db, "SELECT id, cell_type, model, params, material, printer, batch FROM specimens WHERE label=?");
      q.bind(1, d.specimen.label);
      if (q.step()) {
        SpecimenInfo found;
        found.cell_type = q.text(1);
        found.model = q.text(2);
        found.material = q.text(4);
        found.printer = q.text(5);
        found.batch = q.text(6);
        const auto params = nlohmann::json::parse(q.text(3), nullptr, false);
        if (params.is_object()) {
          for (const auto& [k, v] : params.items()) {
            if (v.is_array() &&
                std::all_of(v.begin(), v.end(), [](const auto& x) { return x.is_number(); })) {
              found.lists[k] = v.get<std::vector<double>>();
            } else if (v.is_number()) {
              found.params[k] = v.get<double>();
            }
          }
        }
        if (std::string why = differs(found, d.specimen, false); !why.empty())
          throw ApiError(409, "conflict",
                         d.file + ": a specimen labelled '" + d.specimen.label + "' (id " +
                             std::to_string(q.integer(0)) + ") exists already and is not the dataset's: " +
                             why + "; pass --specimen for another one, or change the dataset's label");
        sid = q.integer(0);
      }
    }
    if (sid > 0) {
      // The same dataset twice would count its folds twice in a calibration.
      Statement q(db,
                  "SELECT id, source_file FROM runs WHERE specimen_id=? AND source='imported' ORDER BY id");
      q.bind(1, sid);
      while (q.step()) {
        const auto f = nlohmann::json::parse(q.text(1), nullptr, false);
        if (f.is_object() && f.value("kind", "") == "dataset" && f.value("file", "") == d.file)
          throw ApiError(409, "conflict",
                         d.file + " was imported already, as run " + std::to_string(q.integer(0)) +
                             " of specimen " + std::to_string(sid) + "; nothing was stored");
      }
    }
    if (sid == 0) {
      auto added = insertSpecimens(db, {d.specimen}, [&](int) { return d.file + ": specimen"; });
      sid = added[0]["id"].get<std::int64_t>();
      registered = true;
    }
    Statement ins(db,
                  "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, "
                  "created_at, started_at, ended_at, sample_count, stop_reason, source, source_file) "
                  "VALUES(?,?,?,'','{}','completed',?,?,?,0,'imported','imported',?)");
    ins.bind(1, sid).bind(2, d.method).bind(3, analysed.params.dump());
    ins.bind(4, now).bind(5, now).bind(6, now).bind(7, source_file.dump());
    ins.step();
    const std::int64_t id = sqlite3_last_insert_rowid(db);
    Statement event(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?,?,?,?)");
    event.bind(1, id).bind(2, 0.0).bind(3, std::string("import"));
    event.bind(4, d.file + ": dataset '" + d.title + "', " + std::to_string(d.folds.size()) +
                      " folds measured, no samples; from " + citation + ", " + where);
    event.step();
    insertResults(db, id, rows);
    if (!analysed.predicted_curve.is_null()) {
      Statement pred(db, "INSERT INTO predictions(run_id, curve) VALUES(?,?)");
      pred.bind(1, id).bind(2, analysed.predicted_curve.dump());
      pred.step();
    }
    return nlohmann::json{{"run", id}, {"specimen", sid}, {"registered", registered}};
  });
  nlohmann::json out = getRun(stored["run"].get<std::int64_t>());
  out["specimen_registered"] = stored["registered"];
  out["specimen_label"] = specimen_id > 0 ? specimen.label : d.specimen.label;
  return out;
}

}  // namespace metabench::daemon
