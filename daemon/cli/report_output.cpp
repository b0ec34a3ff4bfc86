// Report pictures and batch tables from the daemon's run data (rendered by analysis/report).
#include <cmath>
#include <filesystem>
#include <fstream>

#include "analysis/report/spring_report.h"
#include "analysis/spring/spring_features.h"
#include "daemon/cli/client.h"
#include "daemon/cli/output.h"
#include "sim/spring/spring_model.h"

namespace metabench::cli {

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

void writeText(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out) throw CliError("cannot write '" + path.string() + "'");
}

}  // namespace

void writeRunReport(const nlohmann::json& data, const std::string& path) {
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
  try {
    analysis::writeForceDisplacementReport(report, path);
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

nlohmann::json writeBatchReport(const nlohmann::json& entries, const std::string& dir) {
  std::vector<analysis::SweepResult> results;
  bool any_measured = false;
  for (const auto& e : entries) {
    analysis::SweepResult r;
    r.specimen_id = e["specimen"].value("id", std::int64_t{0});
    r.label = e["specimen"].value("label", "");
    r.run_id = e["run"].value("id", std::int64_t{0});
    for (const auto& [k, v] : e["specimen"]["params"].items()) r.params[k] = v.get<double>();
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
