// The text of `metabench calibration list` (calibration_list.h).
#include "daemon/cli/calibration_list.h"

#include <sstream>
#include <vector>

#include "daemon/cli/text_table.h"

namespace metabench::cli {

namespace {

std::string text(const nlohmann::json& c, const char* key) {
  if (!c.is_object() || !c.contains(key)) return "-";
  const auto& v = c[key];
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_integer()) return v.dump();
  return "-";
}

// Three significant digits, the shortest form ("0.164", "3.07e-05"): at most 8 characters for an RMS.
std::string rms(const nlohmann::json& v) {
  if (!v.is_number()) return "-";
  std::ostringstream out;
  out.precision(3);
  out << v.get<double>();
  return out.str();
}

// "2026-12-20T08:09:25.975Z" -> "2026-12-20 08:09" (the records' times are UTC).
std::string createdText(const nlohmann::json& c) {
  std::string t = text(c, "created_at");
  if (t.size() >= 16 && t[10] == 'T') t = t.substr(0, 10) + " " + t.substr(11, 5);
  return t;
}

// The scope with its keys cut to their first letter ("m=PLA,b=B"), for a column too narrow for scopeText.
std::string shortScopeText(const nlohmann::json& scope) {
  std::string out;
  if (scope.is_object())
    for (const char* k : {"material", "printer", "batch"}) {
      const std::string v = scope.value(k, "");
      if (!v.empty()) out += std::string(out.empty() ? "" : ",") + k[0] + "=" + v;
    }
  return out.empty() ? "any" : out;
}

struct Row {
  std::vector<std::string> cells;
  std::string short_scope;
  std::string note;  // under the row ("" for none)
};

// The rows under `columns`; when a scope is wider than its column (`scope`, the flexible one) every scope in
// its short form, cut with "…" only where that is still too wide (the other columns' widths do not depend on
// the scopes').
std::string render(const std::vector<TextColumn>& columns, std::vector<Row> rows, std::size_t scope) {
  TextTable full(columns);
  bool shorten = false;
  for (const auto& r : rows) full.addRow(r.cells);
  const std::size_t room = full.widths()[scope];
  for (const auto& r : rows) shorten = shorten || displayWidth(r.cells[scope]) > room;
  TextTable table(columns);
  for (auto& r : rows) {
    if (shorten) r.cells[scope] = r.short_scope;
    table.addRow(r.cells);
    if (!r.note.empty()) table.addNote(r.note);
  }
  return table.str();
}

}  // namespace

std::string scopeText(const nlohmann::json& scope) {
  std::string out;
  if (scope.is_object())
    for (const char* k : {"material", "printer", "batch"}) {
      const std::string v = scope.value(k, "");
      if (!v.empty()) out += std::string(out.empty() ? "" : ",") + k + "=" + v;
    }
  return out.empty() ? "any" : out;
}

std::string calibrationListText(const nlohmann::json& calibrations) {
  const std::vector<TextColumn> columns = {
      {"id", true},        {"model", false, 12}, {"scope", false, 0, true},
      {"state", false, 8}, {"RMS before", true}, {"after", true},
      {"unit", false, 7},  {"replaces", true},   {"created (UTC)"}};
  std::vector<Row> rows;
  for (const auto& c : calibrations) {
    const auto residual = c.value("residual", nlohmann::json::object());
    const auto scope = c.value("scope", nlohmann::json());
    Row row{{text(c, "id"), text(c, "model"), scopeText(scope), text(c, "state"),
             rms(residual.value("before", nlohmann::json())), rms(residual.value("after", nlohmann::json())),
             text(residual, "unit"), text(c, "supersedes"), createdText(c)},
            shortScopeText(scope),
            ""};
    // A lab-wide state, and where a pulled copy came from, under the row.
    if (c.value("lab_state", nlohmann::json()).is_string())
      row.note = "lab-wide " + c["lab_state"].get<std::string>();
    const auto origin = c.value("origin", nlohmann::json());
    if (origin.is_object())
      row.note += (row.note.empty() ? "" : "; ") + std::string("pulled from bench '") +
                  text(origin, "bench") + "', its calibration " + text(origin, "local_id") + " (lab id " +
                  text(origin, "global_id") + ")";
    rows.push_back(std::move(row));
  }
  return render(columns, std::move(rows), 2);
}

std::string labCalibrationListText(const nlohmann::json& calibrations) {
  const std::vector<TextColumn> columns = {
      {"global", true},          {"bench", false, 16}, {"id", true},      {"model", false, 12},
      {"scope", false, 0, true}, {"state", false, 8},  {"lab", false, 8}, {"created (UTC)"}};
  std::vector<Row> rows;
  for (const auto& c : calibrations) {
    const auto scope = c.value("scope", nlohmann::json());
    rows.push_back({{text(c, "global_id"), text(c, "bench"), text(c, "local_id"), text(c, "model"),
                     scopeText(scope), text(c, "state"), text(c, "lab_state"), createdText(c)},
                    shortScopeText(scope),
                    ""});
  }
  return render(columns, std::move(rows), 4);
}

}  // namespace metabench::cli
