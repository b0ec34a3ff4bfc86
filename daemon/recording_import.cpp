// Runs from recordings made elsewhere: a CSV export parsed, analysed by the method exactly as a live run's
// samples, and stored as a completed run with source `imported` — all of it or nothing.
#include <sqlite3.h>

#include <algorithm>
#include <cmath>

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

}  // namespace metabench::daemon
