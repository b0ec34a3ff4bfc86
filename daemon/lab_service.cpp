// The service's lab-wide requests (daemon/service.h): lists from the lab database and lab-wide calibration
// states, each over a short-lived connection of its own so that the replicator's is never shared.
#include <algorithm>

#include "daemon/lab/lab_schema.h"
#include "daemon/lab/lab_share.h"
#include "daemon/lab/pg.h"
#include "daemon/service.h"
#include "daemon/storage.h"

namespace metabench::daemon {

namespace {

// Runs `body` on a new connection to the lab database of `config`, turning lab failures into API errors.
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
