// Other benches' specimens into the bench database (daemon/lab/specimen_pull.h).
#include "daemon/lab/specimen_pull.h"

#include <sqlite3.h>

#include "daemon/storage.h"

namespace metabench::daemon {
std::string nowIso();  // daemon/service.h
}

namespace metabench::daemon::lab {

namespace {

std::string idText(const std::optional<std::int64_t>& id) {
  return id ? std::to_string(*id) : "none yet";
}

// A bench-level event (run 0: of no run), replicated like every event.
void benchEvent(sqlite3* db, const char* kind, const std::string& detail) {
  Statement ev(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(0, 0, ?, ?)");
  ev.bind(1, std::string(kind)).bind(2, detail);
  ev.step();
}

}  // namespace

PullOutcome applyLabSpecimens(sqlite3* db, const std::vector<LabSpecimen>& rows, const std::string& bench_id,
                              const std::map<std::string, std::int64_t>& own_lab_ids) {
  PullOutcome out;
  Statement copy(db,
                 "SELECT id, label, cell_type, model, params, material, printer, batch, notes, "
                 "coalesce(design, ''), design IS NULL FROM specimens WHERE global_id=?");
  Statement holder(db,
                   "SELECT id, coalesce(origin_bench, ''), global_id FROM specimens WHERE label=? AND "
                   "(global_id IS NULL OR global_id<>?)");
  Statement recorded(db, "SELECT label, specimen_id FROM lab_conflicts WHERE other_global_id=?");
  Statement record(db,
                   "INSERT OR REPLACE INTO lab_conflicts(label, specimen_id, other_bench, other_local_id, "
                   "other_global_id, detected_at) VALUES(?,?,?,?,?,?)");
  Statement clear(db, "DELETE FROM lab_conflicts WHERE other_global_id=?");
  Statement ins(
      db,
      "INSERT INTO specimens(label, cell_type, model, params, material, printer, batch, notes, "
      "design, created_at, origin_bench, origin_local_id, global_id) VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?)");
  Statement upd(
      db,
      "UPDATE specimens SET label=?, cell_type=?, model=?, params=?, material=?, printer=?, batch=?, "
      "notes=?, design=? WHERE id=?");
  auto bindFields = [](Statement& st, const LabSpecimen& s) {
    st.bind(1, s.label).bind(2, s.cell_type).bind(3, s.model).bind(4, s.params);
    st.bind(5, s.material).bind(6, s.printer).bind(7, s.batch).bind(8, s.notes);
    if (s.design)
      st.bind(9, *s.design);
    else
      st.bindNull(9);
  };
  for (const auto& s : rows) {
    copy.bind(1, s.global_id);
    std::optional<std::int64_t> local;
    bool same = false;
    if (copy.step()) {
      local = copy.integer(0);
      const bool no_design = copy.integer(10) != 0;
      same = copy.text(1) == s.label && copy.text(2) == s.cell_type && copy.text(3) == s.model &&
             copy.text(4) == s.params && copy.text(5) == s.material && copy.text(6) == s.printer &&
             copy.text(7) == s.batch && copy.text(8) == s.notes &&
             (s.design ? !no_design && copy.text(9) == *s.design : no_design);
    }
    copy.reset();

    holder.bind(1, s.label).bind(2, s.global_id);
    if (holder.step()) {
      // The label is another specimen's here: recorded, never merged. A copy pulled before keeps the state
      // it had until the label is free again.
      const std::int64_t mine = holder.integer(0);
      const std::string mine_bench = holder.text(1);
      std::optional<std::int64_t> mine_global;
      if (!holder.isNull(2)) {
        mine_global = holder.integer(2);
      } else if (auto found = own_lab_ids.find(s.label); found != own_lab_ids.end()) {
        mine_global = found->second;
      }
      holder.reset();
      recorded.bind(1, s.global_id);
      const bool known = recorded.step() && recorded.text(0) == s.label && recorded.integer(1) == mine;
      recorded.reset();
      if (known) continue;
      record.bind(1, s.label).bind(2, mine).bind(3, s.bench).bind(4, s.local_id).bind(5, s.global_id);
      record.bind(6, nowIso());
      record.step();
      record.reset();
      const std::string message =
          "specimen label '" + s.label + "' conflicts: bench '" + s.bench + "' registered it as specimen " +
          std::to_string(s.local_id) + " (lab id " + std::to_string(s.global_id) +
          "), and this bench has specimen " + std::to_string(mine) + " under it (" +
          (mine_bench.empty() ? "registered here on bench '" + bench_id + "'"
                              : "from bench '" + mine_bench + "'") +
          ", lab id " + idText(mine_global) + "); the other is not pulled and `run --specimen " + s.label +
          "` is refused until one of them is relabelled";
      benchEvent(db, "lab_conflict", message);
      out.conflicts.push_back(
          {{"label", s.label},
           {"specimen", mine},
           {"specimen_bench", mine_bench},
           {"specimen_global_id", mine_global ? nlohmann::json(*mine_global) : nlohmann::json()},
           {"other_bench", s.bench},
           {"other_local_id", s.local_id},
           {"other_global_id", s.global_id},
           {"message", message}});
      continue;
    }
    holder.reset();

    if (!local) {
      bindFields(ins, s);
      ins.bind(10, s.created_at).bind(11, s.bench).bind(12, s.local_id).bind(13, s.global_id);
      ins.step();
      ins.reset();
      ++out.inserted;
    } else if (!same) {
      // Edited on its bench: the copy follows. Runs recorded on it keep what they froze at submission
      // (method parameters, prediction, calibration).
      bindFields(upd, s);
      upd.bind(10, *local);
      upd.step();
      upd.reset();
      ++out.updated;
    }
    clear.bind(1, s.global_id);
    clear.step();
    clear.reset();
    if (sqlite3_changes(db) > 0) {
      const std::string message = "specimen label conflict cleared: specimen " + std::to_string(s.local_id) +
                                  " of bench '" + s.bench + "' (lab id " + std::to_string(s.global_id) +
                                  ") is pulled as '" + s.label + "'";
      benchEvent(db, "lab_conflict_cleared", message);
      out.cleared.push_back({{"label", s.label},
                             {"other_bench", s.bench},
                             {"other_local_id", s.local_id},
                             {"other_global_id", s.global_id},
                             {"message", message}});
    }
  }
  return out;
}

std::vector<std::int64_t> recordedConflicts(sqlite3* db) {
  Statement q(db, "SELECT other_global_id FROM lab_conflicts ORDER BY other_global_id");
  std::vector<std::int64_t> out;
  while (q.step()) out.push_back(q.integer(0));
  return out;
}

}  // namespace metabench::daemon::lab
