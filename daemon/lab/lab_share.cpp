// The lab's shared specimens and calibrations (daemon/lab/lab_share.h).
#include "daemon/lab/lab_share.h"

#include "daemon/lab/lab_schema.h"

namespace metabench::daemon::lab {

namespace {

constexpr const char* kIsoUtc = "'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"'";

nlohmann::json optionalReal(const PgResult& r, int row, int col) {
  return r.isNull(row, col) ? nlohmann::json() : nlohmann::json(r.real(row, col));
}

}  // namespace

nlohmann::json labSpecimens(PgConnection& c) {
  checkLabSchema(c);
  auto r = c.query(std::string("SELECT s.global_id, s.bench, s.local_id, s.label, s.cell_type, s.model, "
                               "s.material, s.printer, s.batch, to_char(s.created_at AT TIME ZONE 'UTC', ") +
                   kIsoUtc +
                   "), (SELECT count(*) FROM specimens o WHERE o.label = s.label) > 1 "
                   "FROM specimens s ORDER BY s.global_id");
  nlohmann::json out = nlohmann::json::array();
  for (int i = 0; i < r.rows(); ++i)
    out.push_back({{"global_id", r.integer(i, 0)},
                   {"bench", r.text(i, 1)},
                   {"local_id", r.integer(i, 2)},
                   {"label", r.text(i, 3)},
                   {"type", r.text(i, 4)},
                   {"model", r.text(i, 5)},
                   {"material", r.text(i, 6)},
                   {"printer", r.text(i, 7)},
                   {"batch", r.text(i, 8)},
                   {"created_at", r.text(i, 9)},
                   {"conflict", r.text(i, 10) == "t"}});
  return out;
}

nlohmann::json labCalibrations(PgConnection& c) {
  checkLabSchema(c);
  auto r =
      c.query(std::string("SELECT global_id, bench, local_id, cell_type, model, model_version, material, "
                          "printer, batch, state, lab_state, residual, unit, "
                          "to_char(created_at AT TIME ZONE 'UTC', ") +
              kIsoUtc + "), note FROM calibrations ORDER BY global_id");
  nlohmann::json out = nlohmann::json::array();
  for (int i = 0; i < r.rows(); ++i)
    out.push_back(
        {{"global_id", r.integer(i, 0)},
         {"bench", r.text(i, 1)},
         {"local_id", r.integer(i, 2)},
         {"cell_type", r.text(i, 3)},
         {"model", r.text(i, 4)},
         {"model_version", r.integer(i, 5)},
         {"scope", {{"material", r.text(i, 6)}, {"printer", r.text(i, 7)}, {"batch", r.text(i, 8)}}},
         {"state", r.text(i, 9)},
         {"lab_state", r.isNull(i, 10) ? nlohmann::json() : nlohmann::json(r.text(i, 10))},
         {"residual", optionalReal(r, i, 11)},
         {"unit", r.text(i, 12)},
         {"created_at", r.text(i, 13)},
         {"note", r.text(i, 14)}});
  return out;
}

nlohmann::json setLabCalibrationState(PgConnection& c, const std::string& bench, std::int64_t local_id,
                                      const std::string& state) {
  if (state != "active" && state != "retired")
    throw LabRefused("a lab-wide calibration state is active or retired, not '" + state + "'", false);
  checkLabSchema(c);
  PgTransaction tx(c);
  // One writer of lab-wide states at a time: two benches activating in one scope leave one active.
  c.exec("SELECT pg_advisory_xact_lock(7143702)");
  auto row = c.query(
      "SELECT global_id, cell_type, model, model_version, material, printer, batch FROM calibrations "
      "WHERE bench = $1 AND local_id = $2",
      {bench, std::to_string(local_id)});
  if (row.rows() == 0)
    throw LabRefused("the lab database has no calibration " + std::to_string(local_id) + " of bench '" +
                         bench + "' (not pushed yet?)",
                     true);
  const std::string global = row.text(0, 0);
  nlohmann::json superseded;
  if (state == "active") {
    auto old = c.query(
        "UPDATE calibrations SET lab_state = 'inactive', lab_state_at = now() WHERE lab_state = 'active' AND "
        "global_id <> $1 AND cell_type = $2 AND model = $3 AND model_version = $4 AND material = $5 AND "
        "printer = $6 AND batch = $7 RETURNING global_id",
        {global, row.text(0, 1), row.text(0, 2), row.text(0, 3), row.text(0, 4), row.text(0, 5),
         row.text(0, 6)});
    if (old.rows() > 0) superseded = old.integer(0, 0);
  }
  c.query("UPDATE calibrations SET lab_state = $2, lab_state_at = now() WHERE global_id = $1",
          {global, state});
  tx.commit();
  return {{"global_id", std::stoll(global)}, {"lab_state", state}, {"superseded", superseded}};
}

nlohmann::json importLabSpecimens(PgConnection& c, const std::vector<SpecimenFields>& rows) {
  checkLabSchema(c);
  PgTransaction tx(c);
  // Lab-wide local ids are handed out by one importer at a time.
  c.exec("SELECT pg_advisory_xact_lock(7143703)");
  std::vector<std::string> in_use;
  for (const auto& s : rows) {
    if (s.label.empty())
      throw LabRefused("line " + std::to_string(s.line) + ": a lab-wide specimen needs a label", false);
    auto found = c.query("SELECT bench, local_id FROM specimens WHERE label = $1 ORDER BY global_id LIMIT 1",
                         {s.label});
    if (found.rows() > 0)
      in_use.push_back("line " + std::to_string(s.line) + ": '" + s.label + "' is specimen " +
                       found.text(0, 1) + " of bench '" + found.text(0, 0) + "'");
  }
  if (!in_use.empty()) {
    std::string text = "labels in use in the lab; nothing was imported:";
    for (const auto& l : in_use) text += "\n" + l;
    throw LabRefused(text, false);
  }
  auto next =
      c.query("SELECT coalesce(max(local_id), 0) + 1 FROM specimens WHERE bench = $1", {kLabWideBench});
  std::int64_t id = next.integer(0, 0);
  nlohmann::json added = nlohmann::json::array();
  for (const auto& s : rows) {
    nlohmann::json params(s.params);
    for (const auto& [key, values] : s.lists) params[key] = values;
    auto ins = c.query(
        "INSERT INTO specimens(bench, local_id, label, cell_type, model, params, material, printer, batch, "
        "notes, design, created_at) VALUES($1, $2, $3, $4, $5, $6::jsonb, $7, $8, $9, $10, $11, now()) "
        "RETURNING global_id",
        {std::string(kLabWideBench), std::to_string(id), s.label, s.type, s.model, params.dump(), s.material,
         s.printer, s.batch, s.notes, s.design.empty() ? PgParam() : PgParam(s.design)});
    added.push_back({{"global_id", ins.integer(0, 0)}, {"label", s.label}});
    ++id;
  }
  tx.commit();
  return added;
}

}  // namespace metabench::daemon::lab
