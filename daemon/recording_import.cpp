// Runs from recordings made elsewhere: a CSV export parsed, analysed by the method exactly as a live run's
// samples, and stored as a completed run with source `imported`; and from datasets of published results,
// stored the same way without samples, their specimen registered where it is not yet — all of it or nothing.
#include <sqlite3.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "daemon/methods/fold_method.h"
#include "daemon/service.h"
#include "daemon/storage.h"

namespace metabench::daemon {

RunSamples recordingSamples(const analysis::Recording& r) {
  RunSamples s;
  const std::size_t n = r.force_n.size();
  double peak = 0;
  for (double f : r.force_n) peak = std::max(peak, std::abs(f));
  if (!(peak > 0)) throw ApiError(422, "bad-input", "the recording has no force: every force value is 0");
  // Contact: the first sample whose force reaches 2 % of the peak; the compression is measured from the
  // sample before it (the last one without load).
  const double threshold = 0.02 * peak;
  std::size_t contact = 0;
  while (contact < n && std::abs(r.force_n[contact]) < threshold) ++contact;
  const double contact_mm = r.position_mm[contact > 0 ? contact - 1 : 0];
  // The deepest point after contact, in whichever direction the instrument counts its travel.
  std::size_t deepest = contact;
  for (std::size_t i = contact; i < n; ++i) {
    if (std::abs(r.position_mm[i] - contact_mm) > std::abs(r.position_mm[deepest] - contact_mm)) deepest = i;
  }
  const double sign = r.position_mm[deepest] >= contact_mm ? 1.0 : -1.0;
  s.t_s = r.t_s;
  s.position_mm = r.position_mm;
  s.force_n = r.force_n;
  s.deflection_mm.resize(n);
  s.phase.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    s.deflection_mm[i] = sign * (r.position_mm[i] - contact_mm);
    s.phase[i] = static_cast<int>(i < contact    ? Phase::kApproach
                                  : i <= deepest ? Phase::kPush
                                                 : Phase::kReturn);
  }
  return s;
}

nlohmann::json Service::importRecording(const RecordingImport& req) {
  const Method* method = findMethod(req.method);
  if (!method) {
    std::string names;
    for (const auto& m : methods()) names += (names.empty() ? "" : ", ") + m->name();
    throw ApiError(422, "unknown-method", "unknown method '" + req.method + "' (known: " + names + ")");
  }
  SpecimenInfo specimen = loadSpecimen(req.specimen);
  checkMethodApplies(req.method, specimen);
  analysis::Recording recording;
  try {
    recording = analysis::parseRecordingCsv(req.text, req.file, req.options);
  } catch (const analysis::RecordingError& e) {
    throw ApiError(422, "bad-input", e.what());
  }
  RunSamples samples = recordingSamples(recording);
  RecordingAnalysis analysed;
  try {
    analysed = method->analyseRecording(specimen, samples);
  } catch (const MethodError& e) {
    throw ApiError(422, "refused", req.file + ": " + e.what());
  } catch (const sim::ParamError& e) {
    throw ApiError(422, "bad-parameter", e.what());
  }
  nlohmann::json source{{"file", req.file},
                        {"rows", recording.rows},
                        {"separator", std::string(1, recording.separator)},
                        {"decimal_comma", recording.decimal_comma},
                        {"header_line", recording.header_line},
                        {"columns",
                         {{"force_n", recording.force_column},
                          {"position_mm", recording.position_column},
                          {"t_s", recording.time_column}}},
                        {"units",
                         {{"force", recording.force_unit},
                          {"position", recording.position_unit},
                          {"time", recording.time_unit}}},
                        {"metadata", recording.metadata}};
  if (req.options.rate_hz > 0) source["rate_hz"] = req.options.rate_hz;
  if (req.options.invert_force) source["invert_force"] = true;
  std::vector<ResultRow> rows = analysed.predicted;
  rows.insert(rows.end(), analysed.measured.begin(), analysed.measured.end());
  const std::string now = nowIso();
  auto run_id =
      request([&](sqlite3* db) {
        Statement ins(db,
                      "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, "
                      "created_at, started_at, ended_at, sample_count, stop_reason, source, source_file) "
                      "VALUES(?,?,?,'','{}','completed',?,?,?,?,'imported','imported',?)");
        ins.bind(1, req.specimen).bind(2, req.method).bind(3, analysed.params.dump());
        ins.bind(4, now).bind(5, now).bind(6, now);
        ins.bind(7, static_cast<std::int64_t>(samples.force_n.size())).bind(8, source.dump());
        ins.step();
        const std::int64_t id = sqlite3_last_insert_rowid(db);
        Statement sample(db,
                         "INSERT INTO samples(run_id, seq, t_s, position_mm, force_n, deflection_mm, cycle, "
                         "phase) VALUES(?,?,?,?,?,?,0,?)");
        for (std::size_t i = 0; i < samples.force_n.size(); ++i) {
          sample.bind(1, id).bind(2, static_cast<std::int64_t>(i)).bind(3, samples.t_s[i]);
          sample.bind(4, samples.position_mm[i])
              .bind(5, samples.force_n[i])
              .bind(6, samples.deflection_mm[i]);
          sample.bind(7, static_cast<std::int64_t>(samples.phase[i]));
          sample.step();
          sample.reset();
        }
        Statement event(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?,?,?,?)");
        auto addEvent = [&](double t_s, const std::string& kind, const std::string& detail) {
          event.bind(1, id).bind(2, t_s).bind(3, kind).bind(4, detail);
          event.step();
          event.reset();
        };
        addEvent(0, "import",
                 req.file + ": " + std::to_string(recording.rows) + " rows; force '" +
                     recording.force_column + "', position '" + recording.position_column + "', time '" +
                     (recording.time_column.empty() ? "(from the sample rate)" : recording.time_column) +
                     "'");
        for (const auto& e : analysed.events) addEvent(e.t_s, e.kind, e.detail);
        insertResults(db, id, rows);
        if (!analysed.predicted_curve.is_null()) {
          Statement pred(db, "INSERT INTO predictions(run_id, curve) VALUES(?,?)");
          pred.bind(1, id).bind(2, analysed.predicted_curve.dump());
          pred.step();
        }
        return nlohmann::json(id);
      }).get<std::int64_t>();
  return getRun(run_id);
}

namespace {

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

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
