// The report data of a motion run: the stored prediction (paths, rest outline, force curve), the measured
// handle force over travel, and every tracked marker's path carried into the prediction's frame by the
// inverse of the one similarity that aligns the prediction with the tracked positions.
#include <sqlite3.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numbers>
#include <optional>

#include "daemon/methods/motion_method.h"
#include "daemon/service.h"
#include "daemon/storage.h"
#include "sim/mechanism/align.h"

namespace metabench::daemon {

namespace {

// At most this many points of one drawn series (a marker's tracked path, the push or the return curve): a
// picture a few hundred pixels wide shows no more, and a long run stays a small document.
constexpr std::size_t kMaxSeriesPoints = 2000;

// Every k-th of `n` indices so that at most `max` remain, the last always among them.
std::vector<std::size_t> thinned(std::size_t n, std::size_t max) {
  std::vector<std::size_t> out;
  if (n == 0) return out;
  const std::size_t step = (n + max - 1) / max;
  for (std::size_t i = 0; i < n; i += step) out.push_back(i);
  if (out.back() != n - 1) {
    if (out.size() >= max) out.pop_back();
    out.push_back(n - 1);
  }
  return out;
}

struct StoredMotion {
  nlohmann::json prediction;  // null when none was stored
  TravelTrace travel;
  std::vector<std::array<double, 2>> push, back;  // handle travel mm, force N
  std::vector<std::int64_t> marker_id;            // per measured observation (with a plane position)
  std::vector<MarkerObservation> seen;            // marker = -1 until matched with the prediction
  std::size_t samples = 0;
};

}  // namespace

nlohmann::json Service::motionReportData(const nlohmann::json& run, const nlohmann::json& specimen) {
  const std::int64_t id = run.at("id").get<std::int64_t>();
  StoredMotion s = storage_->read([id](sqlite3* db) {
    StoredMotion out;
    Statement p(db, "SELECT curve FROM predictions WHERE run_id=?");
    p.bind(1, id);
    if (p.step()) out.prediction = nlohmann::json::parse(p.text(0), nullptr, false);
    if (out.prediction.is_discarded()) out.prediction = nullptr;
    // The push and return samples, as the run's observer saw them: the handle travel over the run clock.
    Statement q(db,
                "SELECT t_s, deflection_mm, force_n, phase FROM samples WHERE run_id=? AND phase IN (?, ?) "
                "ORDER BY seq");
    q.bind(1, id)
        .bind(2, static_cast<std::int64_t>(Phase::kPush))
        .bind(3, static_cast<std::int64_t>(Phase::kReturn));
    while (q.step()) {
      out.travel.add(q.real(0), q.real(1));
      (q.integer(3) == static_cast<std::int64_t>(Phase::kPush) ? out.push : out.back)
          .push_back({q.real(1), q.real(2)});
      ++out.samples;
    }
    Statement t(db,
                "SELECT frame, t_s, marker_id, x_mm, y_mm FROM tracks WHERE run_id=? AND x_mm IS NOT NULL "
                "AND y_mm IS NOT NULL ORDER BY frame, marker_id");
    t.bind(1, id);
    while (t.step()) {
      out.marker_id.push_back(t.integer(2));
      out.seen.push_back({t.real(1), t.integer(0), -1, {t.real(3), t.real(4)}});
    }
    return out;
  });

  nlohmann::json out{{"kind", "motion"}, {"run", run}, {"specimen", specimen}, {"prediction", s.prediction}};
  auto series = [](const std::vector<std::array<double, 2>>& points) {
    nlohmann::json rows = nlohmann::json::array();
    for (std::size_t i : thinned(points.size(), kMaxSeriesPoints))
      rows.push_back({points[i][0], points[i][1]});
    return rows;
  };
  out["force"] = {{"columns", {"travel_mm", "force_n"}},
                  {"push", series(s.push)},
                  {"return", series(s.back)},
                  {"samples", s.samples}};

  // The prediction's markers (none without a stored prediction, or one of another shape).
  MotionPrediction p;
  if (s.prediction.is_object() && s.prediction.contains("paths")) {
    try {
      p = motionPredictionFrom(s.prediction["paths"]);
    } catch (const nlohmann::json::exception&) {
      p = {};
    }
  }
  std::map<std::int64_t, int> index;
  for (std::size_t m = 0; m < p.marker_ids.size(); ++m) index[p.marker_ids[m]] = static_cast<int>(m);
  std::vector<MarkerObservation> seen;
  std::vector<std::size_t> observations(p.marker_ids.size(), 0);
  for (std::size_t k = 0; k < s.seen.size(); ++k) {
    auto it = index.find(s.marker_id[k]);
    if (it == index.end()) continue;  // a marker on the bench, not on the mechanism
    MarkerObservation o = s.seen[k];
    o.marker = it->second;
    seen.push_back(o);
    ++observations[o.marker];
  }

  // The comparison the observer made at the end of the run, made again from what is stored: each tracked
  // position against its vertex's predicted one at the travel of its frame, one similarity over all.
  const PairedPaths paired = pairWithPrediction(p, seen, s.travel);
  const std::size_t pairs = paired.pairs();
  std::optional<sim::mechanism::PathComparison> comparison;
  if (pairs >= 3) comparison = sim::mechanism::comparePaths(paired.predicted, paired.measured);
  nlohmann::json tracked = nlohmann::json::array();
  for (std::size_t m = 0; m < p.marker_ids.size(); ++m) {
    nlohmann::json points = nlohmann::json::array();
    if (comparison) {
      // tracked ≈ scale · R · predicted + t, so a tracked position in the prediction's frame is
      // Rᵀ (tracked − t) / scale.
      const auto& a = comparison->alignment;
      const auto& measured = paired.measured[m];
      for (std::size_t k : thinned(measured.size(), kMaxSeriesPoints)) {
        const Eigen::Vector2d q = a.rotation.transpose() * (measured[k] - a.translation) / a.scale;
        points.push_back({paired.travel_mm[m][k], q.x(), q.y()});
      }
    }
    tracked.push_back(
        {{"vertex", p.vertex_keys[m]},
         {"marker_id", p.marker_ids[m]},
         {"observations", observations[m]},
         {"paired", paired.measured[m].size()},
         {"rms_mm", comparison && !paired.measured[m].empty() ? nlohmann::json(comparison->marker_rms_mm[m])
                                                              : nlohmann::json()},
         {"points", points}});
  }
  out["tracked"] = {
      {"columns", {"travel_mm", "x_mm", "y_mm"}}, {"markers", tracked}, {"observations", seen.size()}};
  if (comparison) {
    const auto& a = comparison->alignment;
    out["alignment"] = {{"scale", a.scale},
                        {"rotation_deg", a.angleRad() * 180.0 / std::numbers::pi},
                        {"translation_mm", {a.translation.x(), a.translation.y()}},
                        {"pairs", pairs},
                        {"path_rms_mm", comparison->path_rms_mm},
                        {"path_max_mm", comparison->path_max_mm}};
  } else {
    out["alignment"] = nullptr;
  }
  return out;
}

}  // namespace metabench::daemon
