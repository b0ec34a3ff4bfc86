// The service's lab-wide requests (daemon/service.h): lists from the lab database, lab-wide calibration
// states and other benches' runs fetched, each over a short-lived connection of its own so that the
// replicator's is never shared.
#include <sqlite3.h>

#include <algorithm>

#include "daemon/lab/lab_fetch.h"
#include "daemon/lab/lab_schema.h"
#include "daemon/lab/lab_share.h"
#include "daemon/lab/pg.h"
#include "daemon/service.h"
#include "daemon/storage.h"

namespace metabench::daemon {

namespace {

// Runs `body` on a new connection to the lab database of `config` (its statements limited by
// `[lab] statement_timeout_s`), turning lab failures into API errors.
template <class F>
nlohmann::json withLab(const config::BenchConfig& config, F&& body) {
  if (!config.lab)
    throw ApiError(409, "no-lab", "this bench has no [lab] in its config: it knows no lab database");
  try {
    lab::PgConnection c({config.lab->url, config.lab->password_file, config.lab->connect_timeout_s,
                         config.lab->statement_timeout_s});
    return body(c);
  } catch (const lab::LabRefused& e) {
    throw ApiError(e.notFound() ? 409 : 422, e.notFound() ? "not-in-lab" : "refused", e.what());
  } catch (const lab::LabSchemaError& e) {
    throw ApiError(503, "lab-unavailable", std::string("lab database: ") + e.what());
  } catch (const lab::PgError& e) {
    throw ApiError(503, "lab-unavailable", std::string("lab database: ") + e.what());
  }
}

// A fetch's selection from its request body: exactly one of "runs", "specimen", "batch".
lab::FetchSelection fetchSelection(const nlohmann::json& body) {
  if (!body.is_object()) throw ApiError(400, "bad-request", "expected a JSON object");
  lab::FetchSelection out;
  int given = 0;
  for (const auto& [k, v] : body.items()) {
    if (k == "runs") {
      if (!v.is_array() || v.empty())
        throw ApiError(400, "bad-request", "'runs' must be a non-empty list of lab-wide run ids");
      for (const auto& id : v) {
        if (!id.is_number_integer() || id.get<std::int64_t>() <= 0)
          throw ApiError(400, "bad-request", "'runs' holds " + id.dump() + ", not a lab-wide run id (> 0)");
        out.global_ids.push_back(id.get<std::int64_t>());
      }
    } else if (k == "specimen" || k == "batch") {
      if (!v.is_string() || v.get<std::string>().empty())
        throw ApiError(400, "bad-request", "'" + k + "' must be a non-empty string");
      (k == "specimen" ? out.specimen_label : out.batch) = v.get<std::string>();
    } else {
      throw ApiError(400, "bad-request", "unknown field '" + k + "'");
    }
    ++given;
  }
  if (given != 1)
    throw ApiError(400, "bad-request",
                   "name the runs to fetch with exactly one of 'runs' (lab-wide run ids), 'specimen' (a "
                   "label) or 'batch'");
  return out;
}

// The local specimen a lab specimen is on this bench (0: none yet): this bench's own, or its pulled copy.
std::int64_t localSpecimen(Storage& storage, const lab::LabRunRef& ref, const std::string& own_bench) {
  return storage.read([&](sqlite3* db) -> std::int64_t {
    if (ref.specimen_bench == own_bench) {
      Statement q(db, "SELECT id FROM specimens WHERE id=? AND origin_bench IS NULL");
      q.bind(1, ref.specimen_local_id);
      return q.step() ? q.integer(0) : 0;
    }
    Statement q(db, "SELECT id FROM specimens WHERE global_id=?");
    q.bind(1, *ref.specimen_global_id);
    return q.step() ? q.integer(0) : 0;
  });
}

// Copies one lab run into the bench database in the writer's transaction: the run (source 'lab', with its
// origin), its samples, results, events and cycles. Returns its local id; an existing copy is kept.
nlohmann::json insertFetchedRun(sqlite3* db, const lab::LabRunCopy& r, std::int64_t specimen_id) {
  {
    Statement have(db, "SELECT id FROM runs WHERE global_id=?");
    have.bind(1, r.ref.global_id);
    if (have.step()) return {{"run", have.integer(0)}, {"already", true}};
  }
  auto bindOptional = [](Statement& q, int i, const lab::PgParam& v) {
    if (v)
      q.bind(i, *v);
    else
      q.bindNull(i);
  };
  // Its origin's calibration by that bench's id: the frozen prediction came from it, which need not be a
  // calibration this bench knows.
  nlohmann::json source{{"kind", "lab"}, {"fetched_at", nowIso()}};
  source["calibration_local_id"] =
      r.calibration_local_id ? nlohmann::json(std::stoll(*r.calibration_local_id)) : nlohmann::json();
  Statement run(db,
                "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, error, "
                "calibration_id, created_at, started_at, ended_at, sample_count, stop_reason, checkpoint, "
                "source, source_file, origin_bench, origin_local_id, global_id) "
                "VALUES(?,?,?,?,?,'completed',?,NULL,?,?,?,?,?,?,'lab',?,?,?,?)");
  run.bind(1, specimen_id).bind(2, r.ref.method).bind(3, r.method_params).bind(4, r.bench_config);
  run.bind(5, r.plan).bind(6, r.error).bind(7, r.created_at);
  bindOptional(run, 8, r.started_at);
  bindOptional(run, 9, r.ended_at);
  run.bind(10, static_cast<std::int64_t>(r.samples.size()));
  bindOptional(run, 11, r.stop_reason);
  bindOptional(run, 12, r.checkpoint);
  run.bind(13, source.dump()).bind(14, r.ref.bench).bind(15, r.ref.local_id).bind(16, r.ref.global_id);
  run.step();
  const std::int64_t id = sqlite3_last_insert_rowid(db);
  Statement sample(db,
                   "INSERT INTO samples(run_id, seq, t_s, position_mm, force_n, deflection_mm, cycle, phase, "
                   "discarded) VALUES(?,?,?,?,?,?,?,?,?)");
  for (const auto& s : r.samples) {
    sample.reset();
    sample.bind(1, id).bind(2, s.seq).bind(3, s.t_s).bind(4, s.position_mm).bind(5, s.force_n);
    sample.bind(6, s.deflection_mm).bind(7, static_cast<std::int64_t>(s.cycle));
    sample.bind(8, static_cast<std::int64_t>(s.phase)).bind(9, static_cast<std::int64_t>(s.discarded));
    sample.step();
  }
  Statement result(db, "INSERT INTO results(run_id, name, source, value, unit) VALUES(?,?,?,?,?)");
  for (const auto& x : r.results) {
    result.reset();
    result.bind(1, id).bind(2, x.name).bind(3, x.source).bind(5, x.unit);
    if (x.value)
      result.bind(4, *x.value);
    else
      result.bindNull(4);
    result.step();
  }
  Statement event(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?,?,?,?)");
  for (const auto& e : r.events) {
    event.reset();
    event.bind(1, id).bind(2, e.t_s).bind(3, e.kind).bind(4, e.detail);
    event.step();
  }
  Statement cycle(
      db,
      "INSERT INTO cycles(run_id, cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, "
      "energy_in_mj, energy_out_mj, hysteresis_mj, snapped, path_rms_mm, path_max_mm, "
      "handle_force_max_n, markers_tracked) VALUES(?,CAST(? AS INTEGER),?,?,?,?,?,?,?,?,?,?,?,?)");
  for (const auto& c : r.cycles) {
    cycle.reset();
    cycle.bind(1, id);
    for (std::size_t i = 0; i < c.size(); ++i) bindOptional(cycle, static_cast<int>(i) + 2, c[i]);
    cycle.step();
  }
  return {{"run", id}, {"already", false}};
}

// A label a specimen may be given: what `run --specimen` can name (not a bare number, which names an id).
void checkNewLabel(const std::string& label) {
  if (label.empty()) throw ApiError(422, "bad-label", "a label may not be empty");
  if (label.size() > 100) throw ApiError(422, "bad-label", "a label has at most 100 characters");
  if (label.find_first_not_of("0123456789") == std::string::npos)
    throw ApiError(422, "bad-label", "label '" + label + "' is a number, which names a specimen id");
  if (std::any_of(label.begin(), label.end(), [](char c) { return static_cast<unsigned char>(c) < 0x20; }) ||
      label.front() == ' ' || label.back() == ' ')
    throw ApiError(422, "bad-label", "a label has no control characters and no leading or trailing spaces");
}

}  // namespace

nlohmann::json Service::labFetch(const nlohmann::json& body) {
  const lab::FetchSelection selection = fetchSelection(body);
  const config::BenchConfig& config = bench_->config();
  if (!config.lab || !replicator_)
    throw ApiError(409, "no-lab", "this bench has no [lab] in its config: it knows no lab database");
  const std::string own = config.id;
  return withLab(config, [&](lab::PgConnection& c) {
    std::vector<std::int64_t> missing;
    const auto runs = lab::selectLabRuns(c, selection, own, missing);
    // Every run is checked before any is copied: a refusal changes nothing here.
    std::vector<std::string> problems;
    for (auto id : missing) problems.push_back("the lab database has no run " + std::to_string(id));
    for (const auto& r : runs)
      if (std::string why = lab::whyNotFetchable(r, own); !why.empty()) problems.push_back(why);
    if (!problems.empty()) {
      std::string text = "nothing was fetched:";
      for (std::size_t i = 0; i < problems.size() && i < 20; ++i) text += "\n" + problems[i];
      if (problems.size() > 20) text += "\n(" + std::to_string(problems.size() - 20) + " more)";
      throw ApiError(missing.empty() ? 422 : 404, missing.empty() ? "not-fetchable" : "not-found", text);
    }
    if (runs.empty())
      throw ApiError(404, "not-found",
                     "the lab database has no completed run of " +
                         (selection.specimen_label.empty() ? "batch '" + selection.batch + "'"
                                                           : "specimen '" + selection.specimen_label + "'") +
                         " on another bench");
    // Each run's specimen here: this bench's own, or its pulled copy (pulled now if it is not yet).
    std::vector<std::int64_t> specimens;
    bool pulled = false;
    for (const auto& r : runs) {
      std::int64_t id = localSpecimen(*storage_, r, own);
      if (id == 0 && !pulled) {
        pulled = true;
        replicator_->pushNow(std::max(10.0, 2 * config.lab->connect_timeout_s));
        id = localSpecimen(*storage_, r, own);
      }
      if (id == 0) {
        const std::string conflict = storage_->read([&](sqlite3* db) {
          Statement q(db, "SELECT specimen_id FROM lab_conflicts WHERE other_global_id=?");
          q.bind(1, *r.specimen_global_id);
          return q.step() ? std::to_string(q.integer(0)) : std::string();
        });
        problems.push_back("run " + std::to_string(r.global_id) + " is of specimen '" + r.label +
                           "' (lab id " + std::to_string(*r.specimen_global_id) + "), which this bench " +
                           (conflict.empty()
                                ? "has not pulled (is the replicator connected? see `lab status`)"
                                : "does not pull: its label is this bench's specimen " + conflict +
                                      " (a label conflict, see `lab status`)"));
      }
      specimens.push_back(id);
    }
    if (!problems.empty()) {
      std::string text = "nothing was fetched:";
      for (const auto& p : problems) text += "\n" + p;
      throw ApiError(409, "specimen-not-here", text);
    }
    // One local transaction per run: a run is here whole or not at all.
    nlohmann::json fetched = nlohmann::json::array(), already = nlohmann::json::array();
    for (std::size_t i = 0; i < runs.size(); ++i) {
      const auto& r = runs[i];
      const std::int64_t here = storage_->read([&](sqlite3* db) -> std::int64_t {
        Statement q(db, "SELECT id FROM runs WHERE global_id=?");
        q.bind(1, r.global_id);
        return q.step() ? q.integer(0) : 0;
      });
      nlohmann::json out{{"run", here}, {"already", true}};
      if (here == 0) {
        const lab::LabRunCopy copy = lab::readLabRun(c, r);
        const std::int64_t specimen = specimens[i];
        out = request([&copy, specimen](sqlite3* db) { return insertFetchedRun(db, copy, specimen); });
        out["samples"] = copy.samples.size();
      }
      out["global_id"] = r.global_id;
      out["bench"] = r.bench;
      out["local_id"] = r.local_id;
      out["specimen"] = specimens[i];
      (out["already"].get<bool>() ? already : fetched).push_back(out);
    }
    return nlohmann::json{{"fetched", fetched}, {"already", already}};
  });
}

nlohmann::json Service::relabelSpecimen(std::int64_t id, const std::string& label) {
  checkNewLabel(label);
  const auto current = getSpecimen(id);  // 404 for an unknown id
  if (current["origin"].is_object())
    throw ApiError(409, "not-owner",
                   "specimen " + std::to_string(id) + " was registered on bench '" +
                       current["origin"]["bench"].get<std::string>() + "' (its specimen " +
                       current["origin"]["local_id"].dump() +
                       "): relabel it there, and this bench's copy follows at its next pull");
  if (current["label"] == label)
    throw ApiError(409, "label-in-use",
                   "specimen " + std::to_string(id) + " is labelled '" + label + "' already");
  auto here = [&](sqlite3* db) {
    Statement q(db, "SELECT id FROM specimens WHERE label=?");
    q.bind(1, label);
    if (q.step())
      throw ApiError(
          409, "label-in-use",
          "the label '" + label + "' is specimen " + std::to_string(q.integer(0)) + "'s on this bench");
    return nlohmann::json();
  };
  storage_->read(here);
  if (bench_->config().lab) {
    // Any bench's specimen (or a lab-wide one) with the label, this one's own row excepted.
    withLab(bench_->config(), [&](lab::PgConnection& c) {
      lab::checkLabSchema(c);
      auto r = c.query(
          "SELECT bench, local_id, global_id FROM specimens WHERE label = $1 AND NOT (bench = $2 AND "
          "local_id = $3) ORDER BY global_id LIMIT 1",
          {label, bench_->config().id, std::to_string(id)});
      if (r.rows() > 0)
        throw ApiError(409, "label-in-use",
                       "the label '" + label + "' is specimen " + r.text(0, 1) + " of bench '" +
                           r.text(0, 0) + "' in the lab database (lab id " + r.text(0, 2) + ")");
      return nlohmann::json();
    });
  }
  const std::string old_label = current["label"];
  request([&](sqlite3* db) {
    here(db);  // again in the writer's transaction: nothing took the label meanwhile
    Statement u(db, "UPDATE specimens SET label=? WHERE id=? AND origin_bench IS NULL");
    u.bind(1, label).bind(2, id);
    u.step();
    Statement ev(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(0, 0, 'relabel', ?)");
    ev.bind(1, "specimen " + std::to_string(id) + " relabelled '" + old_label + "' -> '" + label + "'");
    ev.step();
    return nlohmann::json();
  });
  // Pushed (and the pull after it run) now: the other benches see the new label at their next pull, and this
  // bench pulls the specimens its old label kept out.
  const bool pushed = replicator_ ? replicator_->pushNow(10.0) : false;
  auto out = getSpecimen(id);
  out["previous_label"] = old_label;
  out["pushed"] = pushed;
  return out;
}

nlohmann::json Service::labConflicts() {
  nlohmann::json out{{"configured", bench_->config().lab.has_value()}};
  out["conflicts"] = storage_->read([](sqlite3* db) {
    Statement q(
        db,
        "SELECT c.label, c.specimen_id, coalesce(s.origin_bench, ''), c.other_bench, c.other_local_id, "
        "c.other_global_id, c.detected_at FROM lab_conflicts c LEFT JOIN specimens s ON s.id = "
        "c.specimen_id ORDER BY c.label, c.other_global_id");
    nlohmann::json rows = nlohmann::json::array();
    while (q.step())
      rows.push_back({{"label", q.text(0)},
                      {"specimen", q.integer(1)},
                      {"specimen_bench", q.text(2)},
                      {"other_bench", q.text(3)},
                      {"other_local_id", q.integer(4)},
                      {"other_global_id", q.integer(5)},
                      {"detected_at", q.text(6)}});
    return rows;
  });
  for (auto& c : out["conflicts"])
    if (c["specimen_bench"] == "") c["specimen_bench"] = bench_->config().id;
  if (!bench_->config().lab) return out;
  const auto& lab = *bench_->config().lab;
  try {
    // As the dashboard's Lab card: at most about 3 s to connect and 3 s per statement.
    lab::PgConnection c({lab.url, lab.password_file, std::max(2.0, std::min(lab.connect_timeout_s, 3.0)),
                         std::min(lab.statement_timeout_s, 3.0)});
    lab::checkLabSchema(c);
    auto r = c.query(
        "SELECT label, array_to_json(benches)::text, array_to_json(local_ids)::text, "
        "array_to_json(global_ids)::text FROM lab_conflicts ORDER BY label");
    nlohmann::json labels = nlohmann::json::array();
    for (int i = 0; i < r.rows(); ++i)
      labels.push_back({{"label", r.text(i, 0)},
                        {"benches", nlohmann::json::parse(r.text(i, 1))},
                        {"local_ids", nlohmann::json::parse(r.text(i, 2))},
                        {"global_ids", nlohmann::json::parse(r.text(i, 3))}});
    out["lab"] = {{"reachable", true}, {"labels", labels}};
  } catch (const std::exception& e) {
    out["lab"] = {{"reachable", false}, {"error", e.what()}};
  }
  return out;
}

nlohmann::json Service::labSpecimens() {
  return withLab(bench_->config(), [](lab::PgConnection& c) { return lab::labSpecimens(c); });
}

nlohmann::json Service::labCalibrations() {
  return withLab(bench_->config(), [](lab::PgConnection& c) { return lab::labCalibrations(c); });
}

nlohmann::json Service::setLabCalibrationState(std::int64_t id, const std::string& state) {
  if (state != "active" && state != "retired")
    throw ApiError(400, "bad-request", "a calibration can be made 'active' or 'retired' lab-wide");
  auto current = getCalibration(id);  // 404 for an unknown id
  if (!replicator_)
    throw ApiError(409, "no-lab", "this bench has no [lab] in its config: it knows no lab database");
  if (current["cell_type"] == "rigid_stop")
    throw ApiError(422, "bad-calibration",
                   "calibration " + std::to_string(id) +
                       " is of the load frame, which belongs to its bench; it is never lab-wide");
  // Which lab row: this bench's own, or the one a pulled copy came from.
  std::string bench = bench_->config().id;
  std::int64_t local_id = id;
  if (current["origin"].is_object()) {
    bench = current["origin"]["bench"].get<std::string>();
    local_id = current["origin"]["local_id"].get<std::int64_t>();
  } else {
    replicator_->pushNow(10.0);  // the calibration reaches the lab database first
  }
  auto out = withLab(bench_->config(), [&](lab::PgConnection& c) {
    return lab::setLabCalibrationState(c, bench, local_id, state);
  });
  // Pulled now, so that this bench's copies (and so its next prediction) follow.
  out["pulled"] = replicator_->pushNow(10.0);
  out["calibration"] = getCalibration(id);
  return out;
}

}  // namespace metabench::daemon
