// The lab view (daemon/lab/lab_view.h).
#include "daemon/lab/lab_view.h"

#include <algorithm>

#include "daemon/lab/lab_schema.h"
#include "daemon/lab/pg.h"

namespace metabench::daemon::lab {

nlohmann::json labBenches(const config::LabConfig& lab, double timeout_s) {
  try {
    // libpq's connect_timeout counts whole seconds, at least 2.
    PgConnection c(
        {lab.url, lab.password_file, std::max(2.0, std::min(lab.connect_timeout_s, timeout_s)), timeout_s});
    checkLabSchema(c);
    auto r = c.query(
        "SELECT bench, name, to_char(last_seen AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"'), "
        "run_local_id, run_global_id, method, state, "
        "to_char(started_at AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"'), label, batch "
        "FROM bench_current_runs ORDER BY bench, run_local_id");
    auto nullable = [&r](int row, int col) -> nlohmann::json {
      return r.isNull(row, col) ? nlohmann::json() : nlohmann::json(r.text(row, col));
    };
    nlohmann::json benches = nlohmann::json::array();
    for (int i = 0; i < r.rows(); ++i) {
      if (benches.empty() || benches.back()["bench"] != r.text(i, 0))
        benches.push_back({{"bench", r.text(i, 0)},
                           {"name", r.text(i, 1)},
                           {"last_seen", nullable(i, 2)},
                           {"runs", nlohmann::json::array()}});
      if (r.isNull(i, 3)) continue;  // idle
      benches.back()["runs"].push_back({{"local_id", r.integer(i, 3)},
                                        {"global_id", r.integer(i, 4)},
                                        {"method", r.text(i, 5)},
                                        {"state", r.text(i, 6)},
                                        {"started_at", nullable(i, 7)},
                                        {"label", nullable(i, 8)},
                                        {"batch", nullable(i, 9)}});
    }
    return {{"configured", true}, {"reachable", true}, {"benches", benches}};
  } catch (const std::exception& e) {
    return {{"configured", true}, {"reachable", false}, {"error", e.what()}};
  }
}

}  // namespace metabench::daemon::lab
