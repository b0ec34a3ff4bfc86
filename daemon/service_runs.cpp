// The bench service's stored runs: a run's record, the run list, its cycles, samples and live view, and the
// data for its report picture.
#include "daemon/service.h"

#include <cmath>
#include <cstdlib>
#include <sstream>

namespace metabench::daemon {

namespace {

// The columns of a cycles page and of the report data, in this order (new columns go at the end).
constexpr const char* kCycleColumns =
    "cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, energy_in_mj, energy_out_mj, hysteresis_mj, "
    "snapped, path_rms_mm, path_max_mm, handle_force_max_n, markers_tracked";

nlohmann::json cycleColumnNames() {
  return {"cycle",          "t_s",          "charge_force_n", "trigger_force_n",
          "stroke_mm",      "energy_in_mj", "energy_out_mj",  "hysteresis_mj",
          "snapped",        "path_rms_mm",  "path_max_mm",    "handle_force_max_n",
          "markers_tracked"};
}

// A row of a statement selecting kCycleColumns; NULL stays null.
nlohmann::json cycleRow(Statement& q) {
  auto real = [&](int col) { return q.isNull(col) ? nlohmann::json() : nlohmann::json(q.real(col)); };
  auto integer = [&](int col) { return q.isNull(col) ? nlohmann::json() : nlohmann::json(q.integer(col)); };
  return {q.integer(0), q.real(1),  real(2), real(3),  real(4),  real(5),    real(6),
          real(7),      integer(8), real(9), real(10), real(11), integer(12)};
}

}  // namespace

nlohmann::json Service::runRecord(std::int64_t id) {
  return storage_->read([id](sqlite3* db) {
    Statement q(
        db,
        "SELECT id, specimen_id, method, method_params, state, error, created_at, started_at, ended_at, "
        "sample_count, plan, stop_reason, source, source_file, calibration_id, certificates, cert_override, "
        "origin_bench, origin_local_id, global_id FROM runs WHERE id=?");
    q.bind(1, id);
    if (!q.step()) return nlohmann::json();
    nlohmann::json run{{"id", q.integer(0)},
                       {"specimen", q.integer(1)},
                       {"method", q.text(2)},
                       {"params", nlohmann::json::parse(q.text(3))},
                       {"state", q.text(4)},
                       {"error", q.text(5)},
                       {"created_at", q.text(6)},
                       {"started_at", q.isNull(7) ? nlohmann::json() : nlohmann::json(q.text(7))},
                       {"ended_at", q.isNull(8) ? nlohmann::json() : nlohmann::json(q.text(8))},
                       {"sample_count", q.integer(9)},
                       {"stop_reason", q.isNull(11) ? nlohmann::json() : nlohmann::json(q.text(11))},
                       {"source", q.text(12)},
                       // The calibration its predictions were made with (null: the nominal model).
                       {"calibration_id", q.isNull(14) ? nlohmann::json() : nlohmann::json(q.integer(14))}};
    if (!q.isNull(13)) run["source_file"] = nlohmann::json::parse(q.text(13), nullptr, false);
    // A run fetched from the lab database (`lab fetch`): where it ran.
    run["origin"] =
        q.isNull(17) ? nlohmann::json()
                     : nlohmann::json{
                           {"bench", q.text(17)}, {"local_id", q.integer(18)}, {"global_id", q.integer(19)}};
    // A calibration pulled from the lab database: the lab calibration it is a copy of.
    run["calibration_origin"] = nullptr;
    if (!q.isNull(14)) {
      Statement o(db, "SELECT origin_bench, origin_local_id, origin_global_id FROM calibrations WHERE id=?");
      o.bind(1, q.integer(14));
      if (o.step() && !o.isNull(0))
        run["calibration_origin"] = {
            {"bench", o.text(0)}, {"local_id", o.integer(1)}, {"global_id", o.integer(2)}};
    }
    // The instrument certificates the run was submitted under, and the reason given to run without one.
    run["certificates"] =
        q.isNull(15) ? nlohmann::json::array() : nlohmann::json::parse(q.text(15), nullptr, false);
    run["cert_override"] = q.isNull(16) ? nlohmann::json() : nlohmann::json(q.text(16));
    // A cycling run: its progress, and whether it can be resumed.
    nlohmann::json plan = nlohmann::json::parse(q.text(10), nullptr, false);
    if (plan.is_object() && plan.contains("steps") && plan["steps"].is_array()) {
      for (const auto& step : plan["steps"]) {
        if (!step.is_object() || step.value("kind", "") != "cycle") continue;
        Statement c(db, "SELECT max(cycle) FROM cycles WHERE run_id=?");
        c.bind(1, id);
        c.step();
        run["cycles"] = {{"last_completed", c.isNull(0) ? nlohmann::json() : nlohmann::json(c.integer(0))},
                         {"total", step.value("last_cycle", 0)}};
        const Method* m = findMethod(run["method"].get<std::string>());
        run["resumable"] = run["state"] == "interrupted" && m && m->resumable();
      }
    }
    if (run["state"] == "running" || run["state"] == "queued") {
      Statement c(db, "SELECT count(*) FROM samples WHERE run_id=?");
      c.bind(1, id);
      c.step();
      run["sample_count"] = c.integer(0);
    }
    nlohmann::json results = nlohmann::json::object();
    Statement r(db, "SELECT name, source, value, unit FROM results WHERE run_id=? ORDER BY rowid");
    r.bind(1, id);
    // Keep the method's display order: results were inserted in it.
    std::vector<std::string> order;
    while (r.step()) {
      std::string name = r.text(0);
      if (!results.contains(name)) {
        results[name] = {{"unit", r.text(3)}};
        order.push_back(name);
      }
      results[name][r.text(1)] = r.isNull(2) ? nlohmann::json() : nlohmann::json(r.real(2));
    }
    for (auto& [name, entry] : results.items()) {
      if (entry.contains("measured") && entry.contains("predicted") && entry["measured"].is_number() &&
          entry["predicted"].is_number() && entry["unit"] != "") {
        // The prediction's error relative to the measurement (as the report pictures show it).
        double m = entry["measured"], p = entry["predicted"];
        if (std::abs(m) > 1e-12) entry["error_pct"] = (p - m) / std::abs(m) * 100.0;
      }
    }
    run["results"] = results;
    nlohmann::json events = nlohmann::json::array();
    Statement e(db, "SELECT t_s, kind, detail FROM events WHERE run_id=? ORDER BY id");
    e.bind(1, id);
    while (e.step()) events.push_back({{"t_s", e.real(0)}, {"kind", e.text(1)}, {"detail", e.text(2)}});
    run["events"] = events;
    // Predictions made again under other calibrations (metabench repredict), by calibration id (0: nominal).
    nlohmann::json again = nlohmann::json::object();
    Statement rp(db,
                 "SELECT calibration_id, name, value, unit FROM repredictions WHERE run_id=? ORDER BY "
                 "calibration_id, rowid");
    rp.bind(1, id);
    while (rp.step()) {
      auto& entry = again[std::to_string(rp.integer(0))][rp.text(1)];
      entry = {{"value", rp.isNull(2) ? nlohmann::json() : nlohmann::json(rp.real(2))}, {"unit", rp.text(3)}};
    }
    if (!again.empty()) run["repredictions"] = again;
    return run;
  });
}

nlohmann::json Service::getRun(std::int64_t id) {
  auto run = runRecord(id);
  if (run.is_null()) throw ApiError(404, "not-found", "no run " + std::to_string(id));
  return run;
}

nlohmann::json Service::listRuns(int limit, std::int64_t offset) {
  return storage_->read([limit, offset](sqlite3* db) {
    Statement q(db,
                "SELECT r.id, r.specimen_id, s.label, r.method, r.state, r.created_at, r.ended_at, r.error, "
                "r.origin_bench FROM runs r "
                "JOIN specimens s ON s.id = r.specimen_id ORDER BY r.id DESC LIMIT ? OFFSET ?");
    q.bind(1, static_cast<std::int64_t>(limit)).bind(2, offset);
    nlohmann::json out = nlohmann::json::array();
    while (q.step()) {
      out.push_back({{"id", q.integer(0)},
                     {"specimen", q.integer(1)},
                     {"label", q.text(2)},
                     {"method", q.text(3)},
                     {"state", q.text(4)},
                     {"created_at", q.text(5)},
                     {"ended_at", q.isNull(6) ? nlohmann::json() : nlohmann::json(q.text(6))},
                     {"error", q.text(7)},
                     {"origin_bench", q.isNull(8) ? nlohmann::json() : nlohmann::json(q.text(8))}});
    }
    return out;
  });
}

nlohmann::json Service::runCycles(std::int64_t id, std::int64_t after, int limit) {
  getRun(id);
  return storage_->read([=](sqlite3* db) {
    Statement q(db, (std::string("SELECT ") + kCycleColumns +
                     " FROM cycles WHERE run_id=? AND cycle>? ORDER BY cycle LIMIT ?")
                        .c_str());
    q.bind(1, id).bind(2, after).bind(3, static_cast<std::int64_t>(limit));
    nlohmann::json rows = nlohmann::json::array();
    while (q.step()) rows.push_back(cycleRow(q));
    return nlohmann::json{{"run", id}, {"columns", cycleColumnNames()}, {"rows", rows}};
  });
}

nlohmann::json Service::runSamples(std::int64_t id, std::int64_t after, int limit) {
  getRun(id);
  return storage_->read([=](sqlite3* db) {
    Statement q(
        db,
        "SELECT seq, t_s, position_mm, force_n, deflection_mm, phase, cycle, discarded FROM samples WHERE "
        "run_id=? AND seq>? ORDER BY seq LIMIT ?");
    q.bind(1, id).bind(2, after).bind(3, static_cast<std::int64_t>(limit));
    nlohmann::json rows = nlohmann::json::array();
    while (q.step()) {
      rows.push_back({q.integer(0), q.real(1), q.real(2), q.real(3), q.real(4),
                      phaseName(static_cast<Phase>(q.integer(5))), q.integer(6), q.integer(7)});
    }
    return nlohmann::json{
        {"run", id},
        {"columns", {"seq", "t_s", "position_mm", "force_n", "deflection_mm", "phase", "cycle", "discarded"}},
        {"samples", rows}};
  });
}

std::string Service::runSamplesCsv(std::int64_t id) {
  getRun(id);
  return storage_->read([=](sqlite3* db) {
    std::ostringstream out;
    out.precision(9);
    out << "seq,t_s,position_mm,force_n,deflection_mm,phase,cycle,discarded\n";
    Statement q(db,
                "SELECT seq, t_s, position_mm, force_n, deflection_mm, phase, cycle, discarded FROM samples "
                "WHERE run_id=? ORDER BY seq");
    q.bind(1, id);
    while (q.step()) {
      out << q.integer(0) << ',' << q.real(1) << ',' << q.real(2) << ',' << q.real(3) << ',' << q.real(4)
          << ',' << phaseName(static_cast<Phase>(q.integer(5))) << ',' << q.integer(6) << ',' << q.integer(7)
          << '\n';
    }
    return out.str();
  });
}

nlohmann::json Service::live(std::int64_t id, std::int64_t after, int wait_ms) {
  auto out = live_.poll(id, after, 5000, wait_ms);
  if (!out["active"].get<bool>()) {
    auto run = getRun(id);
    out["state"] = run["state"];
    out["sample_count"] = run["sample_count"];
  }
  return out;
}

nlohmann::json Service::reportData(std::int64_t id) {
  auto run = getRun(id);
  auto specimen = getSpecimen(run["specimen"]);
  if (run["method"] == "motion") return motionReportData(run, specimen);
  if (run.contains("cycles")) {
    // A cycling run: per-cycle summaries thinned for a log axis, and the raw curves of three kept cycles.
    nlohmann::json out{{"kind", "durability"}, {"run", run}, {"specimen", specimen}};
    out["stop_reason"] = run["stop_reason"];
    auto data = storage_->read([id](sqlite3* db) {
      nlohmann::json rows = nlohmann::json::array();
      Statement n(db, "SELECT count(*), max(cycle) FROM cycles WHERE run_id=?");
      n.bind(1, id);
      n.step();
      std::int64_t count = n.integer(0), last = n.isNull(1) ? -1 : n.integer(1);
      Statement q(
          db,
          (std::string("SELECT ") + kCycleColumns + " FROM cycles WHERE run_id=? ORDER BY cycle").c_str());
      q.bind(1, id);
      long last_bin = -1, last_tracked_bin = -1;
      while (q.step()) {
        std::int64_t c = q.integer(0);
        // At most ~500 rows per decade of cycles (all of them for short runs), and always the last. A
        // mechanism's tracked cycles (they alone carry a path error) are thinned on their own.
        long bin = static_cast<long>(std::floor(500.0 * std::log10(static_cast<double>(c) + 1.0)));
        long& previous = q.isNull(12) ? last_bin : last_tracked_bin;
        if (count > 5000 && bin == previous && c != last) continue;
        previous = bin;
        rows.push_back(cycleRow(q));
      }
      // The cycles whose raw samples were kept: the first, a middle one and the last.
      std::vector<std::int64_t> kept;
      Statement k(
          db,
          "SELECT DISTINCT cycle FROM samples WHERE run_id=? AND cycle>=0 AND discarded=0 ORDER BY cycle");
      k.bind(1, id);
      while (k.step()) {
        if (k.integer(0) <= last) kept.push_back(k.integer(0));
      }
      nlohmann::json raw = nlohmann::json::array();
      std::vector<std::pair<std::int64_t, const char*>> pick;
      if (!kept.empty()) {
        pick.push_back({kept.front(), "first"});
        if (kept.size() > 2) pick.push_back({kept[kept.size() / 2], "middle"});
        if (kept.size() > 1) pick.push_back({kept.back(), "last"});
      }
      Statement r(
          db,
          "SELECT deflection_mm, force_n FROM samples WHERE run_id=? AND cycle=? AND discarded=0 ORDER BY "
          "seq");
      for (const auto& [c, label] : pick) {
        std::vector<double> d, f;
        r.bind(1, id).bind(2, c);
        while (r.step()) {
          d.push_back(r.real(0));
          f.push_back(r.real(1));
        }
        r.reset();
        raw.push_back({{"cycle", c}, {"label", label}, {"deflection_mm", d}, {"force_n", f}});
      }
      return nlohmann::json{{"rows", rows}, {"raw", raw}};
    });
    // Where it was resumed: the cycle each resume continued at (from the resume events this service writes).
    nlohmann::json resumes = nlohmann::json::array();
    for (const auto& e : run["events"]) {
      if (e["kind"] != "resume") continue;
      const std::string detail = e["detail"];
      const std::string marker = "continues at cycle ";
      auto pos = detail.find(marker);
      if (pos == std::string::npos) continue;
      resumes.push_back({{"cycle", std::atoll(detail.c_str() + pos + marker.size())}, {"t_s", e["t_s"]}});
    }
    out["resumes"] = resumes;
    out["cycles"] = {{"columns", cycleColumnNames()}, {"rows", data["rows"]}};
    out["raw"] = data["raw"];
    // A mechanism's run: its force is the peak handle force, and the path error has a stop threshold too.
    const bool mechanism = specimen.value("type", "") == "mechanism";
    const char* reference_name = mechanism ? "reference_handle_force_n" : "reference_charge_force_n";
    nlohmann::json reference;
    if (run["results"].contains(reference_name))
      reference = run["results"][reference_name].value("measured", nlohmann::json());
    double pct = run["params"].value("stop_drop_pct", 0.0);
    out["specimen_kind"] = mechanism ? "mechanism" : "spring";
    out[reference_name] = reference;
    out["stop_drop_pct"] = pct;
    out["stop_threshold_n"] = reference.is_number() && pct > 0
                                  ? nlohmann::json((1 - pct / 100) * reference.get<double>())
                                  : nlohmann::json();
    if (mechanism) out["stop_path_rms_mm"] = run["params"].value("stop_path_rms_mm", 0.0);
    return out;
  }
  auto samples = runSamples(id, -1, 10000000);
  // The prediction stored at submission (null for a run stored before schema version 2).
  auto prediction = storage_->read([id](sqlite3* db) {
    Statement q(db, "SELECT curve FROM predictions WHERE run_id=?");
    q.bind(1, id);
    return q.step() ? nlohmann::json::parse(q.text(0)) : nlohmann::json();
  });
  return {{"kind", run["method"] == "fold" ? "fold" : "spring"},
          {"run", run},
          {"specimen", specimen},
          {"samples", samples["samples"]},
          {"prediction", prediction}};
}

}  // namespace metabench::daemon
