// Report pictures and batch tables from the daemon's run data (rendered by analysis/report).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <tuple>

#include "analysis/report/calibration_report.h"
#include "analysis/report/durability_report.h"
#include "analysis/report/fold_batch.h"
#include "analysis/report/fold_report.h"
#include "analysis/report/motion_report.h"
#include "analysis/report/spring_report.h"
#include "analysis/spring/spring_features.h"
#include "daemon/cli/client.h"
#include "daemon/cli/output.h"
#include "sim/spring/spring_model.h"

namespace metabench::cli {

// Here rather than in output.cpp: the run reports name the certificates too, and they are built into the
// dashboard as well as the CLI.
std::string certificateText(const nlohmann::json& run, const std::string& separator) {
  std::string out;
  auto add = [&](const std::string& part) { out += (out.empty() ? "" : separator) + part; };
  if (run.contains("certificates") && run["certificates"].is_array()) {
    for (const auto& c : run["certificates"]) {
      const std::string device = c.value("device", std::string("?"));
      const std::string serial = c.value("serial", std::string());
      const std::string who = device + (serial.empty() ? ", no serial number" : ", serial " + serial);
      if (!c.contains("id")) {
        add("no instrument certificate (" + who + ")");
        continue;
      }
      add("certificate " + c.value("id", std::string()) + " (" + who + ", " +
          c.value("standard", std::string()) + " class " + c.value("class", std::string()) + ", due " +
          c.value("due", std::string()) + (c.value("expired", false) ? ", expired" : "") + ")");
    }
  }
  if (run.contains("cert_override") && run["cert_override"].is_string())
    add("certificate override: " + run["cert_override"].get<std::string>());
  return out;
}

namespace {

constexpr int kPhasePush = 2;
constexpr int kPhaseReturn = 3;

int phaseCode(const nlohmann::json& v) {
  if (v.is_number()) return v.get<int>();
  std::string s = v.get<std::string>();
  return s == "push" ? kPhasePush : s == "return" ? kPhaseReturn : -1;
}

std::optional<analysis::SpringQuantities> quantitiesFrom(const nlohmann::json& results, const char* source) {
  if (!results.contains("bistable") || !results["bistable"].contains(source)) return std::nullopt;
  auto get = [&](const char* name) -> double {
    if (!results.contains(name) || !results[name].contains(source) || results[name][source].is_null())
      return NAN;
    return results[name][source].get<double>();
  };
  analysis::SpringQuantities q;
  q.bistable = get("bistable") != 0;
  q.charge_force_n = get("charge_force_n");
  q.trigger_force_n = get("trigger_force_n");
  q.stroke_mm = get("stroke_mm");
  q.charge_energy_mj = get("charge_energy_mj");
  q.trigger_energy_mj = get("trigger_energy_mj");
  q.output_energy_mj = get("output_energy_mj");
  return q;
}

std::vector<analysis::CurvePoint> curveFrom(const nlohmann::json& points) {
  std::vector<analysis::CurvePoint> out;
  out.reserve(points.size());
  for (const auto& p : points) out.push_back({p[0].get<double>(), p[1].get<double>()});
  return out;
}

analysis::SpringKeyPoints keyPointsFrom(const nlohmann::json& k) {
  auto get = [&](const char* name) {
    return k.contains(name) && k[name].is_number() ? k[name].get<double>() : NAN;
  };
  return {get("start_mm"),  get("charge_peak_mm"), get("charge_peak_n"), get("unstable_mm"),
          get("stable_mm"), get("valley_mm"),      get("valley_n"),      get("return_unstable_mm")};
}

// A number of a JSON object, NaN when the key is absent, null or not a number.
double numberOr(const nlohmann::json& object, const char* key) {
  if (!object.is_object() || !object.contains(key) || !object[key].is_number()) return NAN;
  return object[key].get<double>();
}

std::string textOr(const nlohmann::json& object, const char* key) {
  if (!object.is_object() || !object.contains(key) || !object[key].is_string()) return "";
  return object[key].get<std::string>();
}

// The durability report from /runs/{id}/report-data of a durability run: the per-cycle table by column name
// (a column the daemon does not send stays empty), the raw curves, and the stop criterion.
analysis::DurabilityReportData durabilityReportFrom(const nlohmann::json& data) {
  const auto& run = data.at("run");
  analysis::DurabilityReportData r;
  r.run_id = run.at("id").get<std::int64_t>();
  if (data.contains("specimen")) r.specimen = textOr(data["specimen"], "label");
  if (run.contains("cycles") && run["cycles"].is_object()) {
    const auto& c = run["cycles"];
    if (c.contains("last_completed") && c["last_completed"].is_number_integer())
      r.last_cycle = c["last_completed"].get<std::int64_t>();
    if (c.contains("total") && c["total"].is_number_integer())
      r.cycles_total = c["total"].get<std::int64_t>();
  }
  r.stop_reason = textOr(data, "stop_reason");
  if (r.stop_reason.empty()) r.stop_reason = textOr(run, "stop_reason");
  // A mechanism's run: the peak handle force takes the charge force's place, and the path error has a
  // threshold of its own.
  r.mechanism = textOr(data, "specimen_kind") == "mechanism";
  r.reference_charge_force_n =
      numberOr(data, r.mechanism ? "reference_handle_force_n" : "reference_charge_force_n");
  r.stop_path_rms_mm = numberOr(data, "stop_path_rms_mm");
  r.stop_threshold_n = numberOr(data, "stop_threshold_n");
  r.stop_drop_pct = numberOr(data, "stop_drop_pct");

  const auto& cycles = data.at("cycles");
  std::map<std::string, std::size_t> column;
  const auto& columns = cycles.at("columns");
  for (std::size_t i = 0; i < columns.size(); ++i) column[columns.at(i).get<std::string>()] = i;
  if (!column.count("cycle")) throw CliError("the daemon's cycle table has no 'cycle' column");
  auto value = [&](const nlohmann::json& row, const char* name) -> const nlohmann::json* {
    auto it = column.find(name);
    return it == column.end() || it->second >= row.size() ? nullptr : &row[it->second];
  };
  auto number = [&](const nlohmann::json& row, const char* name) {
    const nlohmann::json* v = value(row, name);
    return v && v->is_number() ? v->get<double>() : NAN;
  };
  for (const auto& row : cycles.at("rows")) {
    analysis::DurabilityCycle c;
    c.cycle = row.at(column["cycle"]).get<std::int64_t>();
    c.t_s = number(row, "t_s");
    c.charge_force_n = number(row, "charge_force_n");
    c.trigger_force_n = number(row, "trigger_force_n");
    c.energy_in_mj = number(row, "energy_in_mj");
    c.energy_out_mj = number(row, "energy_out_mj");
    c.hysteresis_mj = number(row, "hysteresis_mj");
    c.path_rms_mm = number(row, "path_rms_mm");
    c.path_max_mm = number(row, "path_max_mm");
    c.handle_force_max_n = number(row, "handle_force_max_n");
    const double markers = number(row, "markers_tracked");
    c.markers_tracked = std::isfinite(markers) ? static_cast<int>(markers) : -1;
    if (const nlohmann::json* snapped = value(row, "snapped")) {
      if (snapped->is_boolean()) c.snapped = snapped->get<bool>();
      if (snapped->is_number()) c.snapped = snapped->get<double>() != 0;
    }
    r.cycles.push_back(c);
  }
  std::sort(r.cycles.begin(), r.cycles.end(), [](auto& a, auto& b) { return a.cycle < b.cycle; });

  if (data.contains("raw") && data["raw"].is_array()) {
    for (const auto& raw : data["raw"]) {
      analysis::DurabilityRawCycle curve;
      curve.cycle = raw.at("cycle").get<std::int64_t>();
      curve.label = textOr(raw, "label");
      const auto& d = raw.at("deflection_mm");
      const auto& f = raw.at("force_n");
      for (std::size_t i = 0; i < std::min(d.size(), f.size()); ++i)
        curve.points.push_back(
            {d[i].is_number() ? d[i].get<double>() : NAN, f[i].is_number() ? f[i].get<double>() : NAN});
      r.raw.push_back(std::move(curve));
    }
  }

  // Where the run was resumed: the cycle the daemon names, else the first cycle that ended after each resume
  // event.
  if (data.contains("resumes") && data["resumes"].is_array()) {
    r.resumed_exact = true;
    for (const auto& e : data["resumes"])
      if (e.contains("cycle") && e["cycle"].is_number_integer())
        r.resumed_at.push_back(e["cycle"].get<std::int64_t>());
  } else if (run.contains("events") && run["events"].is_array()) {
    for (const auto& e : run["events"]) {
      if (textOr(e, "kind") != "resume" || !std::isfinite(numberOr(e, "t_s"))) continue;
      const double t = numberOr(e, "t_s");
      auto it = std::find_if(r.cycles.begin(), r.cycles.end(), [&](auto& c) { return c.t_s >= t; });
      if (it != r.cycles.end()) r.resumed_at.push_back(it->cycle);
    }
  }

  r.subtitle = textOr(run, "state");
  if (!textOr(run, "started_at").empty()) r.subtitle += ", started " + textOr(run, "started_at");
  if (!textOr(run, "ended_at").empty()) r.subtitle += ", ended " + textOr(run, "ended_at");
  if (!textOr(run, "error").empty()) r.note = "error: " + textOr(run, "error");
  if (std::string certs = certificateText(run); !certs.empty())
    r.note += (r.note.empty() ? "" : "; ") + certs;
  return r;
}

// The picture of a run, as an SVG document when `path` is empty (returned), else written to `path`.
std::string writeSpringReport(const nlohmann::json& data, const std::string& path) {
  const auto& run = data["run"];
  const auto& specimen = data["specimen"];
  if (run["method"] != "spring")
    throw CliError("reports exist for spring runs; run " + run["id"].dump() + " is a " +
                   run["method"].get<std::string>() + " run");
  // Measured: the stored samples (curve and key points); predicted: what the daemon stored when the run was
  // submitted (curve, key points, quantities), never a new prediction. The table shows the stored results,
  // the same numbers as `metabench show`.
  std::vector<analysis::CurvePoint> push, back;
  for (const auto& s : data["samples"]) {
    int phase = phaseCode(s[5]);
    if (phase == kPhasePush) push.push_back({s[4].get<double>(), s[3].get<double>()});
    if (phase == kPhaseReturn) back.push_back({s[4].get<double>(), s[3].get<double>()});
  }
  const auto& results = run["results"];
  auto measured_q = quantitiesFrom(results, "measured");
  auto predicted_q = quantitiesFrom(results, "predicted");
  std::optional<analysis::SpringPrediction> measured, predicted;
  if (push.size() >= 3) {
    auto a = analysis::analyzeSpring(push, back);
    measured = analysis::SpringPrediction{push, back, measured_q.value_or(a.quantities), a.points};
  }
  const bool stored_curve = data.contains("prediction") && data["prediction"].is_object();
  if (stored_curve) {
    const auto& c = data["prediction"];
    predicted = analysis::SpringPrediction{curveFrom(c["push"]), curveFrom(c["return"]),
                                           predicted_q.value_or(analysis::SpringQuantities{}),
                                           keyPointsFrom(c["key_points"])};
  }
  std::string title = specimen["label"].get<std::string>() + "   bistable spring   run " + run["id"].dump();
  std::string subtitle =
      specimen["model"].get<std::string>() + " model, " + run["state"].get<std::string>() + ", " +
      (run["started_at"].is_string() ? run["started_at"].get<std::string>() : std::string("not started")) +
      ", speed " + std::to_string(run["params"].value("speed_mm_s", 0.0)).substr(0, 5) + " mm/s";
  auto report = analysis::springReport(title, subtitle, measured ? &*measured : nullptr,
                                       predicted ? &*predicted : nullptr);
  // Only stored numbers in the table: without stored measured results (a run that did not complete) the
  // measured column stays empty, as in `show`.
  report.rows = analysis::springQuantityRows(measured_q ? &*measured_q : nullptr,
                                             predicted_q ? &*predicted_q : nullptr);
  report.note = std::to_string(data["samples"].size()) +
                " samples; deflection = stage position - contact - frame "
                "compliance x force";
  if (!stored_curve)
    report.note += "; no predicted curve stored with this run (recorded before schema version 2)";
  // First, so that the footer's two-line wrap never cuts the certificate off.
  if (std::string certs = certificateText(run); !certs.empty()) report.note = certs + "; " + report.note;
  if (path.empty()) return analysis::forceDisplacementSvg(report);
  try {
    analysis::writeForceDisplacementReport(report, path);
  } catch (const std::exception& e) {
    throw CliError(e.what(), 2);
  }
  return "";
}

// A fold run's picture: the measured curve (push and release) over the prediction stored with the run, the
// folds from the stored results (measured and predicted, the same numbers as `metabench show`).
std::string writeFoldRunReport(const nlohmann::json& data, const std::string& path) {
  const auto& run = data["run"];
  const auto& specimen = data["specimen"];
  const auto& results = run["results"];
  analysis::FoldReportData r;
  for (const auto& s : data["samples"]) {
    const int phase = phaseCode(s[5]);
    if (phase == kPhasePush || phase == kPhaseReturn)
      r.measured.push_back({s[4].get<double>(), s[3].get<double>()});
  }
  auto folds = [&](const char* source) {
    std::vector<analysis::FoldMark> out;
    const double count =
        numberOr(results.contains("fold_count") ? results["fold_count"] : nlohmann::json(), source);
    for (int k = 1; std::isfinite(count) && k <= static_cast<int>(count); ++k) {
      const std::string key = "fold_" + std::to_string(k) + "_";
      auto value = [&](const std::string& name) {
        return results.contains(name) ? numberOr(results[name], source) : NAN;
      };
      const double cell = value(key + "cell");
      out.push_back({std::isfinite(cell) ? static_cast<std::size_t>(cell) : 0, value(key + "force_n"),
                     value(key + "position_mm")});
    }
    return out;
  };
  r.measured_folds = folds("measured");
  r.folds = folds("predicted");
  const bool stored_curve = data.contains("prediction") && data["prediction"].is_object();
  if (stored_curve) r.curve = curveFrom(data["prediction"]["push"]);
  const auto& params = specimen["params"];
  std::string hinges;
  if (params.contains("hinge_thickness_mm") && params["hinge_thickness_mm"].is_array()) {
    r.hinge_thickness_mm = params["hinge_thickness_mm"].get<std::vector<double>>();
    for (double t : r.hinge_thickness_mm) {
      std::ostringstream v;
      v << t;
      hinges += (hinges.empty() ? "" : ", ") + v.str();
    }
  }
  const bool imported = run.value("source", "") == "imported";
  r.title = specimen["label"].get<std::string>() + "   fold row   run " + run["id"].dump() +
            (imported ? "   (imported)" : "");
  r.subtitle = specimen["material"].get<std::string>() + ", hinges " + hinges + " mm (cells 0.." +
               std::to_string(r.hinge_thickness_mm.empty() ? 0 : r.hinge_thickness_mm.size() - 1) +
               " from the left)";
  const nlohmann::json source_file = run.contains("source_file") && run["source_file"].is_object()
                                         ? run["source_file"]
                                         : nlohmann::json::object();
  if (source_file.value("kind", "") == "dataset" && source_file["source"].is_object()) {
    // Published results: no samples, perhaps no compressions; say where they come from.
    r.note = "no samples: the folds of dataset " + source_file.value("file", std::string("?")) + " (" +
             source_file["source"].value("where", std::string("")) + ")";
  } else {
    r.note = std::to_string(data["samples"].size()) + " samples; compression from contact" +
             std::string(imported ? " as recorded in " + source_file.value("file", std::string("the file"))
                                  : " (stage position - contact - frame compliance x force)");
  }
  if (!stored_curve) r.note += "; no predicted curve stored with this run";
  if (std::string certs = certificateText(run); !certs.empty()) r.note += "; " + certs;
  if (path.empty()) return analysis::foldReportSvg(r);
  try {
    analysis::writeFoldReport(r, path);
  } catch (const std::exception& e) {
    throw CliError(e.what(), 2);
  }
  return "";
}

// A number with up to `digits` significant figures, for titles and notes.
std::string shortNumber(double v, int digits = 4) {
  std::ostringstream out;
  out.precision(digits);
  out << v;
  return out.str();
}

// The motion report from /runs/{id}/report-data of a motion run: the stored prediction (rest outline, paths,
// force curve), the tracked paths the daemon carried into the prediction's frame, the measured force, and the
// stored results (the same numbers as `metabench show`).
analysis::MotionReportData motionReportFrom(const nlohmann::json& data) {
  const auto& run = data.at("run");
  const auto& specimen = data.at("specimen");
  const nlohmann::json results =
      run.contains("results") && run["results"].is_object() ? run["results"] : nlohmann::json::object();
  auto result = [&](const std::string& name, const char* source) {
    return results.contains(name) ? numberOr(results[name], source) : NAN;
  };
  auto points = [](const nlohmann::json& rows, bool with_s) {
    std::vector<analysis::MotionPathPoint> out;
    if (!rows.is_array()) return out;
    for (const auto& q : rows) {
      if (!q.is_array() || q.size() < (with_s ? 3u : 2u)) continue;
      auto at = [&](std::size_t i) { return q[i].is_number() ? q[i].get<double>() : NAN; };
      out.push_back(with_s ? analysis::MotionPathPoint{at(0), at(1), at(2)}
                           : analysis::MotionPathPoint{NAN, at(0), at(1)});
    }
    return out;
  };
  auto curve = [](const nlohmann::json& rows) {
    std::vector<analysis::CurvePoint> out;
    if (!rows.is_array()) return out;
    for (const auto& q : rows) {
      if (q.is_array() && q.size() >= 2 && q[0].is_number() && q[1].is_number())
        out.push_back({q[0].get<double>(), q[1].get<double>()});
    }
    return out;
  };

  analysis::MotionReportData r;
  const nlohmann::json prediction = data.contains("prediction") ? data["prediction"] : nlohmann::json();
  if (prediction.is_object()) {
    if (prediction.contains("outline") && prediction["outline"].is_array()) {
      for (const auto& cell : prediction["outline"]) {
        analysis::MotionCellOutline o;
        o.cell = textOr(cell, "cell");
        const std::string type = textOr(cell, "type");
        o.type = type.empty() ? 'R' : type[0];
        o.corners = points(cell.contains("corners") ? cell["corners"] : nlohmann::json(), false);
        r.outline.push_back(std::move(o));
      }
    }
    if (prediction.contains("push")) r.predicted_force = curve(prediction["push"]);
    if (prediction.contains("paths") && prediction["paths"].is_object()) {
      for (const auto& [vertex, entry] : prediction["paths"].items()) {
        analysis::MotionMarkerPaths m;
        m.vertex = vertex;
        const double id = numberOr(entry, "marker_id");
        m.marker_id = std::isfinite(id) ? static_cast<int>(id) : -1;
        m.predicted = points(entry.contains("path") ? entry["path"] : nlohmann::json(), true);
        m.rms_mm = result("marker_" + vertex + "_rms_mm", "measured");
        m.truth_rms_mm = result("marker_" + vertex + "_rms_mm", "sim_truth");
        r.markers.push_back(std::move(m));
      }
    }
  }
  // In the file's track order (the design's "track" list), not the JSON's key order; by marker id where the
  // design does not say.
  std::map<std::string, std::size_t> track_index;
  if (specimen.contains("design") && specimen["design"].is_object() && specimen["design"].contains("track") &&
      specimen["design"]["track"].is_array()) {
    const auto& track = specimen["design"]["track"];
    for (std::size_t k = 0; k < track.size(); ++k) {
      if (track[k].is_array() && track[k].size() == 2 && track[k][0].is_number_integer() &&
          track[k][1].is_number_integer())
        track_index[std::to_string(track[k][0].get<int>()) + "_" + std::to_string(track[k][1].get<int>())] =
            k;
    }
  }
  auto order = [&](const analysis::MotionMarkerPaths& m) {
    auto it = track_index.find(m.vertex);
    return std::pair<std::size_t, int>(it == track_index.end() ? track_index.size() : it->second,
                                       m.marker_id);
  };
  std::stable_sort(r.markers.begin(), r.markers.end(),
                   [&](const auto& a, const auto& b) { return order(a) < order(b); });
  std::size_t observations = 0;
  if (data.contains("tracked") && data["tracked"].is_object()) {
    const auto& t = data["tracked"];
    const double n = numberOr(t, "observations");
    observations = std::isfinite(n) ? static_cast<std::size_t>(n) : 0;
    if (t.contains("markers") && t["markers"].is_array()) {
      for (const auto& e : t["markers"]) {
        const std::string vertex = textOr(e, "vertex");
        auto it =
            std::find_if(r.markers.begin(), r.markers.end(), [&](auto& m) { return m.vertex == vertex; });
        if (it == r.markers.end()) continue;
        const double seen = numberOr(e, "observations");
        it->observations = std::isfinite(seen) ? static_cast<std::size_t>(seen) : 0;
        it->tracked = points(e.contains("points") ? e["points"] : nlohmann::json(), true);
      }
    }
  }
  if (data.contains("force") && data["force"].is_object()) {
    const auto& f = data["force"];
    if (f.contains("push")) r.push = curve(f["push"]);
    if (f.contains("return")) r.back = curve(f["return"]);
  }
  if (data.contains("alignment") && data["alignment"].is_object()) {
    const auto& a = data["alignment"];
    r.alignment.valid = true;
    r.alignment.scale = numberOr(a, "scale");
    r.alignment.rotation_deg = numberOr(a, "rotation_deg");
    if (a.contains("translation_mm") && a["translation_mm"].is_array() && a["translation_mm"].size() == 2) {
      r.alignment.tx_mm = a["translation_mm"][0].get<double>();
      r.alignment.ty_mm = a["translation_mm"][1].get<double>();
    }
    const double pairs = numberOr(a, "pairs");
    r.alignment.pairs = std::isfinite(pairs) ? static_cast<std::size_t>(pairs) : 0;
  }

  // The stored results, measured beside predicted and the simulated bench's truth.
  auto quantity = [&](const char* label, const char* name, const char* unit, int decimals = -1) {
    analysis::MotionQuantity q{
        label,   unit, result(name, "measured"), result(name, "predicted"), result(name, "sim_truth"),
        decimals};
    r.quantities.push_back(q);
  };
  quantity("path rms", "path_rms_mm", "mm");
  quantity("path max", "path_max_mm", "mm");
  quantity("path scale", "path_scale", "", 4);
  quantity("handle force max", "handle_force_max_n", "N");
  quantity(("markers tracked (of " + std::to_string(r.markers.size()) + ")").c_str(), "markers_tracked", "",
           0);
  if (results.contains("tracking_rms_mm")) quantity("tracking rms", "tracking_rms_mm", "mm");

  if (observations == 0) {
    r.no_tracks = "no marker of the mechanism was tracked in this run";
  } else if (!r.alignment.valid) {
    r.no_tracks = "too few tracked positions during the stroke to align them with the prediction";
  }
  const nlohmann::json design = specimen.contains("design") ? specimen["design"] : nlohmann::json();
  const std::string name = textOr(design, "name");
  r.title = textOr(specimen, "label") + "   mechanism motion   run " + run.at("id").dump();
  const nlohmann::json params = run.contains("params") ? run["params"] : nlohmann::json();
  const nlohmann::json sparams = specimen.contains("params") ? specimen["params"] : nlohmann::json();
  r.subtitle = (name.empty() ? std::string("mechanism") : name);
  if (std::isfinite(numberOr(sparams, "cell_size_mm")))
    r.subtitle += ", cells " + shortNumber(numberOr(sparams, "cell_size_mm")) + " mm";
  r.subtitle += "; " + textOr(run, "state");
  if (!textOr(run, "started_at").empty()) r.subtitle += ", started " + textOr(run, "started_at");
  if (std::isfinite(numberOr(params, "speed_mm_s")))
    r.subtitle += "; speed " + shortNumber(numberOr(params, "speed_mm_s")) + " mm/s";
  if (std::isfinite(numberOr(params, "stroke_mm")))
    r.subtitle += ", stroke " + shortNumber(numberOr(params, "stroke_mm")) + " mm";
  const double samples =
      data.contains("force") && data["force"].is_object() ? numberOr(data["force"], "samples") : NAN;
  r.note = (std::isfinite(samples) ? std::to_string(static_cast<long long>(samples)) : std::string("0")) +
           " push/return samples, " + std::to_string(observations) +
           " marker observations; x along the stage axis from the handle at rest; force > 0: the mechanism "
           "pushes back";
  if (!textOr(run, "error").empty()) r.note = "error: " + textOr(run, "error") + "; " + r.note;
  if (!prediction.is_object()) r.note += "; no prediction stored with this run";
  if (std::string certs = certificateText(run); !certs.empty()) r.note += "; " + certs;
  return r;
}

void writeText(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out) throw CliError("cannot write '" + path.string() + "'");
}

// writeRunReport, or with an empty `path` runReportSvg.
std::string renderRunReport(const nlohmann::json& data, const std::string& path) {
  // The daemon says which picture the data is for; data without "kind" is a spring run's.
  const std::string kind = data.contains("kind") && data["kind"].is_string() ? data["kind"].get<std::string>()
                                                                             : std::string("spring");
  if (kind == "spring") return writeSpringReport(data, path);
  if (kind == "fold") return writeFoldRunReport(data, path);
  if (kind == "motion") {
    try {
      auto report = motionReportFrom(data);
      if (path.empty()) return analysis::motionReportSvg(report);
      analysis::writeMotionReport(report, path);
    } catch (const nlohmann::json::exception& e) {
      throw CliError(std::string("the daemon's motion report data: ") + e.what());
    } catch (const std::exception& e) {
      throw CliError(e.what(), 2);
    }
    return "";
  }
  if (kind != "durability")
    throw CliError("no report picture for '" + kind +
                   "' runs (this metabench draws spring, fold, durability and motion runs)");
  auto report = durabilityReportFrom(data);
  if (path.empty()) return analysis::durabilityReportSvg(report);
  try {
    analysis::writeDurabilityReport(report, path);
  } catch (const std::exception& e) {
    throw CliError(e.what(), 2);
  }
  return "";
}

}  // namespace

void writeRunReport(const nlohmann::json& data, const std::string& path) {
  if (path.empty()) throw CliError("no file name for the report", 2);
  renderRunReport(data, path);
}

std::string runReportSvg(const nlohmann::json& data) {
  return renderRunReport(data, "");
}

namespace {

// "charge_force_n" -> "charge force [N]", "fold_2_position_mm" -> "fold 2 position [mm]".
std::string quantityName(const std::string& name) {
  static const std::vector<std::pair<std::string, std::string>> kUnits = {
      {"_n_per_mm", "N/mm"}, {"_mm_per_n", "mm/N"}, {"_mj", "mJ"}, {"_mm", "mm"}, {"_n", "N"}, {"_pct", "%"}};
  std::string base = name, unit;
  for (const auto& [suffix, u] : kUnits) {
    if (base.size() > suffix.size() &&
        base.compare(base.size() - suffix.size(), suffix.size(), suffix) == 0) {
      base = base.substr(0, base.size() - suffix.size());
      unit = u;
      break;
    }
  }
  std::replace(base.begin(), base.end(), '_', ' ');
  return unit.empty() ? base : base + " [" + unit + "]";
}

// The order quantities are listed in: a spring's as `calibration show` explains them, a fold row's by fold
// (force before compression), the rest after them by name.
std::tuple<int, int, std::string> quantityOrder(const std::string& name) {
  static const std::vector<std::string> kSpring = {"charge_force_n",    "trigger_force_n",
                                                   "stroke_mm",         "charge_energy_mj",
                                                   "trigger_energy_mj", "output_energy_mj"};
  auto it = std::find(kSpring.begin(), kSpring.end(), name);
  if (it != kSpring.end()) return {0, static_cast<int>(it - kSpring.begin()), name};
  if (name.rfind("fold_", 0) == 0) return {1, std::atoi(name.c_str() + 5), name};
  return {2, 0, name};
}

// Run ids as people write them: [3, 5, 6, 7] -> "3, 5-7".
std::string runRanges(std::vector<std::int64_t> ids) {
  std::sort(ids.begin(), ids.end());
  std::string out;
  for (std::size_t i = 0; i < ids.size();) {
    std::size_t j = i;
    while (j + 1 < ids.size() && ids[j + 1] == ids[j] + 1) ++j;
    out += (out.empty() ? "" : ", ") + std::to_string(ids[i]) + (j > i ? "-" + std::to_string(ids[j]) : "");
    i = j + 1;
  }
  return out;
}

std::vector<std::int64_t> idsOf(const nlohmann::json& list, const char* key = nullptr) {
  std::vector<std::int64_t> out;
  if (!list.is_array()) return out;
  for (const auto& e : list) {
    const nlohmann::json& v = key ? (e.is_object() && e.contains(key) ? e[key] : nlohmann::json()) : e;
    if (v.is_number_integer()) out.push_back(v.get<std::int64_t>());
  }
  return out;
}

// The error table of one set of runs (the `summary` of a calibration's errors), by quantity.
analysis::CalibrationErrorTable errorTable(const nlohmann::json& errors, const std::string& title) {
  analysis::CalibrationErrorTable t;
  if (!errors.is_object() || !errors.contains("summary") || !errors["summary"].is_object()) return t;
  std::vector<std::string> names;
  for (const auto& [name, s] : errors["summary"].items()) names.push_back(name);
  std::sort(names.begin(), names.end(),
            [](const std::string& a, const std::string& b) { return quantityOrder(a) < quantityOrder(b); });
  int runs = 0;
  for (const auto& name : names) {
    const auto& s = errors["summary"][name];
    const nlohmann::json none = nlohmann::json::object();
    const auto& before = s.contains("before") && s["before"].is_object() ? s["before"] : none;
    const auto& after = s.contains("after") && s["after"].is_object() ? s["after"] : none;
    const double n = std::max(numberOr(before, "runs"), numberOr(after, "runs"));
    runs = std::max(runs, std::isfinite(n) ? static_cast<int>(n) : 0);
    // A result's error in % of the measured value; a comparison with the run's own data (a mechanism's
    // path RMS) in its unit, as `calibration show` prints them.
    std::string unit = textOr(before, "unit");
    if (unit.empty()) unit = textOr(after, "unit");
    const char* mean = unit.empty() ? "mean_abs_pct" : "mean";
    const char* max = unit.empty() ? "max_abs_pct" : "max";
    t.rows.push_back({quantityName(name), numberOr(before, mean), numberOr(before, max),
                      numberOr(after, mean), numberOr(after, max), std::isfinite(n) ? static_cast<int>(n) : 0,
                      unit.empty() ? "%" : unit});
  }
  t.title = title + " (" + std::to_string(runs) + " run" + (runs == 1 ? "" : "s") + ")";
  return t;
}

// What "before" means in the error tables: the prediction each run had without this calibration when it was
// fitted (the active calibration of its scope then, or the nominal model).
std::string beforeMeaning(const nlohmann::json& cal) {
  std::vector<std::int64_t> others;
  for (const nlohmann::json* errors :
       {cal.contains("fit") && cal["fit"].is_object() && cal["fit"].contains("quantities")
            ? &cal["fit"]["quantities"]
            : nullptr,
        cal.contains("validation") && cal["validation"].is_object() && cal["validation"].contains("held_out")
            ? &cal["validation"]["held_out"]
            : nullptr}) {
    if (!errors || !errors->contains("runs")) continue;
    for (auto id : idsOf((*errors)["runs"], "before_calibration"))
      if (id > 0 && std::find(others.begin(), others.end(), id) == others.end()) others.push_back(id);
  }
  if (others.empty()) return "before: the nominal model";
  return "before (tables): calibration " + runRanges(others) +
         ", active for these runs when this one was fitted; before (plots): the nominal model";
}

analysis::CalibrationReportData calibrationReportFrom(const nlohmann::json& data) {
  const auto& cal = data.at("calibration");
  const std::string kind = textOr(data, "kind");
  const std::int64_t id = cal.at("id").get<std::int64_t>();
  analysis::CalibrationReportData r;
  r.kind = kind == "fold"     ? analysis::CalibrationReportKind::kFold
           : kind == "frame"  ? analysis::CalibrationReportKind::kFrame
           : kind == "motion" ? analysis::CalibrationReportKind::kMechanism
                              : analysis::CalibrationReportKind::kSpring;
  if (kind != "spring" && kind != "fold" && kind != "frame" && kind != "motion")
    throw CliError("no report picture for '" + kind +
                   "' calibrations (this metabench draws spring, fold, frame and mechanism calibrations)");
  r.calibrated_label = "calibration " + std::to_string(id);
  r.title = "calibration " + std::to_string(id) + "   " + textOr(cal, "model") + " (" +
            textOr(cal, "cell_type") + ")   " + textOr(cal, "state");
  std::string scope;
  if (cal.contains("scope") && cal["scope"].is_object())
    for (const char* k : {"material", "printer", "batch"})
      if (!textOr(cal["scope"], k).empty())
        scope += (scope.empty() ? "" : ",") + std::string(k) + "=" + textOr(cal["scope"], k);
  const auto fitted = idsOf(cal.contains("runs") ? cal["runs"] : nlohmann::json());
  const nlohmann::json validation =
      cal.contains("validation") && cal["validation"].is_object() && cal["validation"].contains("held_out")
          ? cal["validation"]["held_out"]
          : nlohmann::json();
  const auto validated = idsOf(
      validation.is_object() && validation.contains("runs") ? validation["runs"] : nlohmann::json(), "run");
  r.subtitle = "scope " + (scope.empty() ? std::string("any") : scope) + "   fitted on run" +
               (fitted.size() == 1 ? " " : "s ") + runRanges(fitted) +
               (validated.empty() ? std::string()
                                  : "   validated on run" + std::string(validated.size() == 1 ? " " : "s ") +
                                        runRanges(validated)) +
               "   created " + textOr(cal, "created_at");

  if (cal.contains("params") && cal["params"].is_object()) {
    for (const auto& [name, p] : cal["params"].items()) {
      // A unit the record leaves empty is read from the name's suffix (frame_compliance_mm_per_n: mm/N).
      std::string unit = textOr(p, "unit");
      const std::string named = quantityName(name);
      const auto open = named.rfind(" [");
      if (unit.empty() && open != std::string::npos) unit = named.substr(open + 2, named.size() - open - 3);
      r.params.push_back({name, numberOr(p, "value"), numberOr(p, "sigma"), unit, textOr(p, "status")});
    }
  }
  const nlohmann::json fit =
      cal.contains("fit") && cal["fit"].is_object() ? cal["fit"] : nlohmann::json::object();
  if (fit.contains("quantities")) {
    auto t = errorTable(fit["quantities"], "fitted runs");
    if (!t.rows.empty()) r.errors.push_back(t);
  }
  if (validation.is_object()) {
    auto t = errorTable(validation, "validation on runs not fitted");
    if (!t.rows.empty()) r.errors.push_back(t);
  }

  // The notes: what before and after mean, the residuals, what was left out.
  if (r.kind != analysis::CalibrationReportKind::kFrame)
    r.notes.push_back(beforeMeaning(cal) + "; after: " + r.calibrated_label + ".");
  if (cal.contains("residual") && cal["residual"].is_object()) {
    const auto& res = cal["residual"];
    r.notes.push_back(
        "residual RMS of the fit " + shortNumber(numberOr(res, "before"), 3) + " -> " +
        shortNumber(numberOr(res, "after"), 3) + " " + textOr(res, "unit") +
        (fit.contains("clusters") && fit["clusters"].is_object() && !textOr(fit["clusters"], "are").empty()
             ? "; clusters of the standard errors: " + textOr(fit["clusters"], "are")
             : std::string()));
  }
  if (fit.contains("excluded") && fit["excluded"].is_array())
    for (const auto& e : fit["excluded"])
      r.notes.push_back("excluded from the fit: run " +
                        (e.contains("run") ? e["run"].dump() : std::string("?")) + " (" + textOr(e, "why") +
                        ")");
  if (!textOr(cal, "note").empty()) r.notes.push_back("note: " + textOr(cal, "note"));

  const auto& runs = data.at("runs");
  const double total = numberOr(data, "runs_total");
  if (std::isfinite(total) && static_cast<std::size_t>(total) > runs.size())
    r.notes.push_back("drawn: " + std::to_string(runs.size()) + " of its " + shortNumber(total) +
                      " runs (the first fitted and the first validation runs)");
  bool previous_known = false;
  for (const auto& run : runs) {
    const std::string label = "run " + run.at("run").dump();
    if (run.contains("error")) {
      r.notes.push_back(label + " not drawn: " + textOr(run, "error"));
      continue;
    }
    const bool not_fitted = textOr(run, "role") == "validation";
    const nlohmann::json none = nlohmann::json::object();
    const auto& measured = run.contains("measured") ? run["measured"] : none;
    const auto& nominal = run.contains("nominal") ? run["nominal"] : none;
    const auto& calibrated = run.contains("calibrated") ? run["calibrated"] : none;
    auto part = [](const nlohmann::json& o, const char* key) {
      return o.is_object() && o.contains(key) && o[key].is_array() ? curveFrom(o[key])
                                                                   : std::vector<analysis::CurvePoint>{};
    };
    auto curvePanel = [&] {
      analysis::CalibrationCurvePanel p;
      p.title = label + "  " + textOr(run, "specimen");
      p.validation = not_fitted;
      p.measured_push = part(measured, "push");
      p.measured_return = part(measured, "return");
      p.nominal_push = part(nominal, "push");
      p.nominal_return = part(nominal, "return");
      p.calibrated_push = part(calibrated, "push");
      p.calibrated_return = part(calibrated, "return");
      return p;
    };
    if (r.kind == analysis::CalibrationReportKind::kSpring) {
      r.panels.push_back(curvePanel());
    } else if (r.kind == analysis::CalibrationReportKind::kMechanism) {
      analysis::CalibrationMechanismPanel m;
      m.force = curvePanel();
      // The tracked positions by column name: [d_mm, marker_id, x_mm, y_mm, nominal_x_mm, ...].
      const nlohmann::json& paths = run.contains("paths") && run["paths"].is_object() ? run["paths"] : none;
      std::vector<std::string> columns;
      if (paths.contains("columns") && paths["columns"].is_array())
        for (const auto& name : paths["columns"]) columns.push_back(name.get<std::string>());
      auto column = [&](const char* name) {
        const auto it = std::find(columns.begin(), columns.end(), name);
        if (it == columns.end())
          throw CliError(label + ": its tracked positions have no column '" + std::string(name) + "'");
        return static_cast<std::size_t>(it - columns.begin());
      };
      if (paths.contains("rows") && paths["rows"].is_array()) {
        const std::size_t d = column("d_mm"), id = column("marker_id"), x = column("x_mm"),
                          y = column("y_mm"), nx = column("nominal_x_mm"), ny = column("nominal_y_mm"),
                          cx = column("calibrated_x_mm"), cy = column("calibrated_y_mm");
        for (const auto& row : paths["rows"])
          m.paths.push_back({row.at(d).get<double>(), row.at(id).get<int>(), row.at(x).get<double>(),
                             row.at(y).get<double>(), row.at(nx).get<double>(), row.at(ny).get<double>(),
                             row.at(cx).get<double>(), row.at(cy).get<double>()});
      }
      const nlohmann::json& errors =
          run.contains("errors") && run["errors"].is_object() ? run["errors"] : none;
      const nlohmann::json& before = errors.contains("nominal") ? errors["nominal"] : none;
      const nlohmann::json& after = errors.contains("calibrated") ? errors["calibrated"] : none;
      m.nominal_path_rigid_rms_mm = numberOr(before, "path_rigid_rms_mm");
      m.calibrated_path_rigid_rms_mm = numberOr(after, "path_rigid_rms_mm");
      r.mechanism_runs.push_back(std::move(m));
    } else if (r.kind == analysis::CalibrationReportKind::kFold) {
      // Each measured fold beside the predicted fold of its cell (of its rank where it has no cell).
      auto byCell = [](const nlohmann::json& o) {
        std::vector<nlohmann::json> events;
        if (o.is_object() && o.contains("events") && o["events"].is_array())
          for (const auto& e : o["events"]) events.push_back(e);
        return events;
      };
      const auto nominal_events = byCell(nominal), calibrated_events = byCell(calibrated);
      auto find = [](const std::vector<nlohmann::json>& events, double cell,
                     std::size_t rank) -> nlohmann::json {
        for (const auto& e : events)
          if (std::isfinite(cell) && numberOr(e, "cell") == cell) return e;
        return !std::isfinite(cell) && rank < events.size() ? events[rank] : nlohmann::json::object();
      };
      const auto& folds =
          measured.is_object() && measured.contains("folds") ? measured["folds"] : nlohmann::json::array();
      for (std::size_t k = 0; k < folds.size(); ++k) {
        const auto& f = folds[k];
        const double cell = numberOr(f, "cell");
        const auto n = find(nominal_events, cell, k), c = find(calibrated_events, cell, k);
        analysis::CalibrationFold fold;
        fold.run = label;
        fold.validation = not_fitted;
        const double number = numberOr(f, "fold");
        fold.fold = std::isfinite(number) ? static_cast<int>(number) : static_cast<int>(k + 1);
        fold.cell = std::isfinite(cell) ? static_cast<int>(cell) : -1;
        fold.measured_force_n = numberOr(f, "force_n");
        fold.nominal_force_n = numberOr(n, "force_n");
        fold.calibrated_force_n = numberOr(c, "force_n");
        fold.measured_position_mm = numberOr(f, "position_mm");
        fold.nominal_position_mm = numberOr(n, "position_mm");
        fold.calibrated_position_mm = numberOr(c, "position_mm");
        r.folds.push_back(fold);
      }
    } else {
      analysis::CalibrationFrameRun f;
      f.label = label;
      f.points = part(run, "points");
      f.fit_from_n = numberOr(run, "fit_from_n");
      f.fit_to_n = numberOr(run, "fit_to_n");
      const double previous = numberOr(run, "previous_mm_per_n");
      if (!previous_known && std::isfinite(previous)) {
        r.previous_compliance_mm_per_n = previous;
        previous_known = true;
      }
      r.frame_runs.push_back(std::move(f));
    }
  }
  if (r.kind == analysis::CalibrationReportKind::kFrame) {
    if (!previous_known) r.previous_compliance_mm_per_n = NAN;
    const nlohmann::json p = cal.contains("params") && cal["params"].is_object() &&
                                     cal["params"].contains("frame_compliance_mm_per_n")
                                 ? cal["params"]["frame_compliance_mm_per_n"]
                                 : nlohmann::json::object();
    r.compliance_mm_per_n = numberOr(p, "value");
    r.compliance_sigma_mm_per_n = numberOr(p, "sigma");
    r.notes.insert(r.notes.begin(), "before: the compliance each run subtracted when it was measured (" +
                                        shortNumber(r.previous_compliance_mm_per_n) +
                                        " mm/N); after: " + r.calibrated_label + ".");
  }
  return r;
}

}  // namespace

void writeCalibrationReportFile(const nlohmann::json& data, const std::string& path) {
  analysis::CalibrationReportData report;
  try {
    report = calibrationReportFrom(data);
  } catch (const nlohmann::json::exception& e) {
    throw CliError(std::string("the daemon's calibration report data: ") + e.what());
  }
  try {
    analysis::writeCalibrationReport(report, path);
  } catch (const std::exception& e) {
    throw CliError(e.what(), 2);
  }
}

std::vector<nlohmann::json> thesisSweepSpecimens(const std::string& batch) {
  std::vector<nlohmann::json> out;
  int index = 0;
  for (const auto& params : sim::thesisSpringSweep()) {
    char label[64];
    std::snprintf(label, sizeof label, "SW-%02d-%02.0f", ++index, params.at("arm_angle_deg"));
    nlohmann::json p = params;
    out.push_back({{"type", "bistable_spring"},
                   {"model", "bit-cell"},
                   {"label", std::string(label) + "-" + batch},
                   {"batch", batch},
                   {"params", p}});
  }
  return out;
}

namespace {

double resultValue(const nlohmann::json& results, const std::string& name, const char* source) {
  if (!results.contains(name) || !results[name].contains(source) || !results[name][source].is_number())
    return std::numeric_limits<double>::quiet_NaN();
  return results[name][source].get<double>();
}

std::vector<analysis::FoldBatchFold> foldsFrom(const nlohmann::json& results, const char* source) {
  std::vector<analysis::FoldBatchFold> out;
  const double count = resultValue(results, "fold_count", source);
  for (int k = 1; std::isfinite(count) && k <= static_cast<int>(count); ++k) {
    const std::string key = "fold_" + std::to_string(k) + "_";
    const double cell = resultValue(results, key + "cell", source);
    out.push_back({resultValue(results, key + "force_n", source),
                   resultValue(results, key + "position_mm", source),
                   std::isfinite(cell) ? static_cast<int>(cell) : -1});
  }
  return out;
}

nlohmann::json writeFoldBatch(const nlohmann::json& entries, const std::string& dir) {
  std::vector<analysis::FoldBatchEntry> rows;
  for (const auto& e : entries) {
    analysis::FoldBatchEntry r;
    r.specimen_id = e["specimen"].value("id", std::int64_t{0});
    r.label = e["specimen"].value("label", "");
    r.run_id = e["run"].value("id", std::int64_t{0});
    r.state = e["run"].value("state", "");
    const auto& params = e["specimen"]["params"];
    if (params.contains("hinge_thickness_mm") && params["hinge_thickness_mm"].is_array())
      r.hinge_thickness_mm = params["hinge_thickness_mm"].get<std::vector<double>>();
    const auto& results = e["run"]["results"];
    if (r.state == "completed") r.measured = foldsFrom(results, "measured");
    r.predicted = foldsFrom(results, "predicted");
    r.stiffness_measured_n_per_mm = resultValue(results, "stiffness_n_per_mm", "measured");
    r.stiffness_predicted_n_per_mm = resultValue(results, "stiffness_n_per_mm", "predicted");
    const double order = resultValue(results, "order_matches", "measured");
    r.order_matches = r.state == "completed" && std::isfinite(order) ? static_cast<int>(order) : -1;
    rows.push_back(std::move(r));
  }
  std::filesystem::create_directories(dir);
  auto base = std::filesystem::path(dir);
  writeText(base / "table.md", analysis::foldBatchMarkdown(rows));
  writeText(base / "table.csv", analysis::foldBatchCsv(rows));
  const std::string title = "Fold forces, measured over predicted";
  writeText(base / "folds.svg", analysis::foldBatchSvg(rows, title));
  analysis::writeFoldBatchPicture(rows, title, (base / "folds.png").string());
  return {(base / "table.md").string(), (base / "table.csv").string(), (base / "folds.svg").string(),
          (base / "folds.png").string()};
}

}  // namespace

nlohmann::json writeBatchReport(const std::string& method, const nlohmann::json& entries,
                                const std::string& dir) {
  if (method == "fold") return writeFoldBatch(entries, dir);
  std::vector<analysis::SweepResult> results;
  bool any_measured = false;
  for (const auto& e : entries) {
    analysis::SweepResult r;
    r.specimen_id = e["specimen"].value("id", std::int64_t{0});
    r.label = e["specimen"].value("label", "");
    r.run_id = e["run"].value("id", std::int64_t{0});
    for (const auto& [k, v] : e["specimen"]["params"].items()) {
      if (v.is_number()) r.params[k] = v.get<double>();
    }
    r.measured = quantitiesFrom(e["run"]["results"], "measured");
    r.predicted = quantitiesFrom(e["run"]["results"], "predicted");
    any_measured = any_measured || r.measured.has_value();
    results.push_back(std::move(r));
  }
  std::filesystem::create_directories(dir);
  auto base = std::filesystem::path(dir);
  writeText(base / "table.md", analysis::sweepTableMarkdown(results));
  writeText(base / "table.csv", analysis::sweepTableCsv(results));
  writeText(base / "grid.svg",
            analysis::sweepGridSvg(results, any_measured,
                                   any_measured ? "measured spring quantities" : "predicted"));
  return {(base / "table.md").string(), (base / "table.csv").string(), (base / "grid.svg").string()};
}

}  // namespace metabench::cli
