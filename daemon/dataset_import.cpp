// Dataset files: parsed and checked (dataset_import.h). Service::importDataset (recording_import.cpp) stores
// one.
#include "daemon/dataset_import.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <sstream>

#include "daemon/request_body.h"
#include "sim/cells/cell_type.h"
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

}  // namespace metabench::daemon
