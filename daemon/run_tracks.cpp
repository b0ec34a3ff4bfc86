// A run's tracked markers for export: every measured observation and, on the simulated bench, the true
// centres of the same frames, each with the mechanism vertex its marker sits on.
#include <sqlite3.h>

#include <map>
#include <sstream>

#include "daemon/service.h"
#include "daemon/storage.h"

namespace metabench::daemon {

nlohmann::json Service::runTracks(std::int64_t id) {
  getRun(id);  // 404 if absent
  return storage_->read([id](sqlite3* db) {
    // Marker id -> vertex, from the prediction stored with a motion run.
    std::map<std::int64_t, std::string> vertex;
    {
      Statement q(db, "SELECT curve FROM predictions WHERE run_id=?");
      q.bind(1, id);
      if (q.step()) {
        auto curve = nlohmann::json::parse(q.text(0), nullptr, false);
        if (curve.is_object() && curve.contains("paths") && curve["paths"].is_object()) {
          for (const auto& [key, entry] : curve["paths"].items()) {
            if (entry.contains("marker_id")) vertex[entry["marker_id"].get<std::int64_t>()] = key;
          }
        }
      }
    }
    nlohmann::json rows = nlohmann::json::array();
    auto add = [&](const char* sql, const char* source) {
      Statement q(db, sql);
      q.bind(1, id);
      while (q.step()) {
        const std::int64_t marker = q.integer(2);
        auto v = vertex.find(marker);
        rows.push_back({q.integer(0), q.real(1), marker,
                        v == vertex.end() ? nlohmann::json() : nlohmann::json(v->second),
                        q.isNull(3) ? nlohmann::json() : nlohmann::json(q.real(3)),
                        q.isNull(4) ? nlohmann::json() : nlohmann::json(q.real(4)), source});
      }
    };
    add("SELECT frame, t_s, marker_id, x_mm, y_mm FROM tracks WHERE run_id=? ORDER BY frame, marker_id",
        "measured");
    add("SELECT frame, t_s, marker_id, x_mm, y_mm FROM tracks_truth WHERE run_id=? ORDER BY frame, marker_id",
        "sim_truth");
    return nlohmann::json{{"run", id},
                          {"columns", {"frame", "t_s", "marker_id", "vertex", "x_mm", "y_mm", "source"}},
                          {"rows", rows}};
  });
}

std::string Service::runTracksCsv(std::int64_t id) {
  const auto data = runTracks(id);
  std::ostringstream out;
  out.precision(9);
  out << "frame,t_s,marker_id,vertex,x_mm,y_mm,source\n";
  auto cell = [&](const nlohmann::json& v) {
    if (v.is_null()) return;
    if (v.is_string()) {
      out << v.get<std::string>();
    } else if (v.is_number_integer()) {
      out << v.get<std::int64_t>();
    } else {
      out << v.get<double>();
    }
  };
  for (const auto& r : data["rows"]) {
    for (std::size_t i = 0; i < r.size(); ++i) {
      if (i) out << ',';
      cell(r[i]);
    }
    out << '\n';
  }
  return out.str();
}

}  // namespace metabench::daemon
