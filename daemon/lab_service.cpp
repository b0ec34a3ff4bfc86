// The service's lab-wide requests (daemon/service.h): lists from the lab database and lab-wide calibration
// states, each over a short-lived connection of its own so that the replicator's is never shared.
#include "daemon/lab/lab_schema.h"
#include "daemon/lab/lab_share.h"
#include "daemon/lab/pg.h"
#include "daemon/service.h"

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

}  // namespace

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
