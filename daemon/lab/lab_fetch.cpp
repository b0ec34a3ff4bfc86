// Other benches' runs read from the lab database (daemon/lab/lab_fetch.h).
#include "daemon/lab/lab_fetch.h"

#include <cstdlib>

#include "daemon/lab/lab_schema.h"
#include "daemon/lab/lab_share.h"

namespace metabench::daemon::lab {

namespace {

constexpr const char* kIsoUtc = "'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"'";

// The columns of a LabRunRef, from runs r joined to its specimen s.
constexpr const char* kRefColumns =
    "r.global_id, r.bench, r.local_id, r.method, r.state, r.source, r.sample_count, "
    "(SELECT count(*) FROM samples x WHERE x.bench = r.bench AND x.run_local_id = r.local_id), "
    "r.specimen_global_id, s.bench, s.local_id, s.label, s.cell_type";

LabRunRef refAt(const PgResult& r, int i) {
  LabRunRef ref;
  ref.global_id = r.integer(i, 0);
  ref.bench = r.text(i, 1);
  ref.local_id = r.integer(i, 2);
  ref.method = r.text(i, 3);
  ref.state = r.text(i, 4);
  ref.source = r.text(i, 5);
  ref.sample_count = r.integer(i, 6);
  ref.samples_in_lab = r.integer(i, 7);
  if (!r.isNull(i, 8)) ref.specimen_global_id = r.integer(i, 8);
  ref.specimen_bench = r.text(i, 9);
  ref.specimen_local_id = r.isNull(i, 10) ? 0 : r.integer(i, 10);
  ref.label = r.text(i, 11);
  ref.cell_type = r.text(i, 12);
  return ref;
}

PgParam optionalText(const PgResult& r, int row, int col) {
  return r.isNull(row, col) ? PgParam() : PgParam(r.text(row, col));
}

double number(const std::string& text) {
  return std::strtod(text.c_str(), nullptr);
}

}  // namespace

std::vector<LabRunRef> selectLabRuns(PgConnection& c, const FetchSelection& selection,
                                     const std::string& own_bench, std::vector<std::int64_t>& missing) {
  checkLabSchema(c);
  const std::string from = std::string("SELECT ") + kRefColumns +
                           " FROM runs r LEFT JOIN specimens s ON s.global_id = r.specimen_global_id ";
  std::vector<LabRunRef> out;
  if (!selection.global_ids.empty()) {
    std::string ids;
    for (auto id : selection.global_ids) ids += (ids.empty() ? "" : ",") + std::to_string(id);
    auto r = c.query(from + "WHERE r.global_id = ANY($1::bigint[]) ORDER BY r.global_id", {"{" + ids + "}"});
    for (int i = 0; i < r.rows(); ++i) out.push_back(refAt(r, i));
    for (auto id : selection.global_ids) {
      bool found = false;
      for (const auto& ref : out) found = found || ref.global_id == id;
      if (!found) missing.push_back(id);
    }
    return out;
  }
  if (!selection.specimen_label.empty()) {
    auto n =
        c.query("SELECT count(*), string_agg(bench || ' ' || local_id, ', ') FROM specimens WHERE label = $1",
                {selection.specimen_label});
    if (n.integer(0, 0) > 1)
      throw LabRefused("the label '" + selection.specimen_label +
                           "' is registered more than once in the lab (bench and specimen: " + n.text(0, 1) +
                           "); name the runs by their lab-wide ids",
                       false);
    auto r =
        c.query(from + "WHERE s.label = $1 AND r.bench <> $2 AND r.state = 'completed' ORDER BY r.global_id",
                {selection.specimen_label, own_bench});
    for (int i = 0; i < r.rows(); ++i) out.push_back(refAt(r, i));
    return out;
  }
  auto r =
      c.query(from + "WHERE s.batch = $1 AND r.bench <> $2 AND r.state = 'completed' ORDER BY r.global_id",
              {selection.batch, own_bench});
  for (int i = 0; i < r.rows(); ++i) out.push_back(refAt(r, i));
  return out;
}

std::string whyNotFetchable(const LabRunRef& run, const std::string& own_bench) {
  const std::string name = "run " + std::to_string(run.global_id) + " (bench '" + run.bench + "' run " +
                           std::to_string(run.local_id) + ")";
  if (run.bench == own_bench) return name + " is this bench's own run " + std::to_string(run.local_id);
  if (run.state != "completed") return name + " is " + run.state + "; only completed runs are fetched";
  if (run.source != "bench")
    return name + " is " + (run.source == "imported" ? "an imported recording or dataset" : run.source) +
           " on its bench, not a run of it; import the file on this bench instead";
  if (!run.specimen_global_id) return name + " names no specimen the lab database has";
  if (run.cell_type == "rigid_stop")
    return name + " measured bench '" + run.bench +
           "''s load frame, which belongs to that bench; it is never fetched";
  if (run.method == "motion")
    return name +
           " is a motion run: its tracked marker paths are not in the lab database, and a mechanism's "
           "calibration fits them; it is not fetched";
  if (run.sample_count == 0 || run.samples_in_lab < run.sample_count)
    return name + " has " + std::to_string(run.sample_count) + " samples and the lab database holds " +
           std::to_string(run.samples_in_lab) + " of them: bench '" + run.bench +
           "' pushes raw samples only with [lab] samples = \"all\" (or has not pushed them all yet)";
  return "";
}

LabRunCopy readLabRun(PgConnection& c, const LabRunRef& ref) {
  LabRunCopy out;
  out.ref = ref;
  PgTransaction tx(c);
  c.exec("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY");
  const std::vector<PgParam> key = {ref.bench, std::to_string(ref.local_id)};
  auto r =
      c.query(std::string("SELECT method_params::text, bench_config, plan::text, error, stop_reason, "
                          "checkpoint::text, calibration_local_id, to_char(created_at AT TIME ZONE 'UTC', ") +
                  kIsoUtc + "), to_char(started_at AT TIME ZONE 'UTC', " + kIsoUtc +
                  "), to_char(ended_at AT TIME ZONE 'UTC', " + kIsoUtc +
                  ") FROM runs WHERE bench = $1 AND local_id = $2",
              key);
  if (r.rows() == 0)
    throw LabRefused("the lab database no longer has run " + std::to_string(ref.global_id), true);
  out.method_params = r.text(0, 0);
  out.bench_config = r.text(0, 1);
  out.plan = r.text(0, 2);
  out.error = r.text(0, 3);
  out.stop_reason = optionalText(r, 0, 4);
  out.checkpoint = optionalText(r, 0, 5);
  out.calibration_local_id = optionalText(r, 0, 6);
  out.created_at = r.text(0, 7);
  out.started_at = optionalText(r, 0, 8);
  out.ended_at = optionalText(r, 0, 9);

  auto s = c.query(
      "SELECT seq, t_s, position_mm, force_n, deflection_mm, cycle, phase, discarded FROM samples "
      "WHERE bench = $1 AND run_local_id = $2 ORDER BY seq",
      key);
  out.samples.reserve(static_cast<std::size_t>(s.rows()));
  for (int i = 0; i < s.rows(); ++i)
    out.samples.push_back({s.integer(i, 0), number(s.text(i, 1)), number(s.text(i, 2)), number(s.text(i, 3)),
                           number(s.text(i, 4)), static_cast<std::int32_t>(s.integer(i, 5)),
                           static_cast<int>(s.integer(i, 6)), s.text(i, 7) == "t"});
  if (static_cast<std::int64_t>(out.samples.size()) < ref.sample_count)
    throw LabRefused("run " + std::to_string(ref.global_id) + " has " + std::to_string(ref.sample_count) +
                         " samples and the lab database holds " + std::to_string(out.samples.size()),
                     false);

  auto res = c.query(
      "SELECT name, source, value, unit FROM results WHERE bench = $1 AND run_local_id = $2 ORDER BY name, "
      "source",
      key);
  for (int i = 0; i < res.rows(); ++i)
    out.results.push_back({res.text(i, 0), res.text(i, 1),
                           res.isNull(i, 2) ? std::optional<double>() : number(res.text(i, 2)),
                           res.text(i, 3)});
  auto ev = c.query(
      "SELECT t_s, kind, detail FROM events WHERE bench = $1 AND run_local_id = $2 ORDER BY local_id", key);
  for (int i = 0; i < ev.rows(); ++i)
    out.events.push_back({number(ev.text(i, 0)), ev.text(i, 1), ev.text(i, 2)});
  auto cy = c.query(
      "SELECT cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, energy_in_mj, energy_out_mj, "
      "hysteresis_mj, snapped, path_rms_mm, path_max_mm, handle_force_max_n, markers_tracked FROM cycles "
      "WHERE bench = $1 AND run_local_id = $2 ORDER BY cycle",
      key);
  for (int i = 0; i < cy.rows(); ++i) {
    std::vector<PgParam> row;
    for (int col = 0; col < cy.columns(); ++col) row.push_back(optionalText(cy, i, col));
    out.cycles.push_back(std::move(row));
  }
  tx.commit();
  return out;
}

}  // namespace metabench::daemon::lab
