// The bench service's run queue: submission, the order runs start in, the worker that executes them, abort,
// resume, and the runs queued again after a restart.
#include "daemon/service.h"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <optional>
#include <sstream>

#include <spdlog/spdlog.h>

namespace metabench::daemon {

Service::Job Service::planStoredRun(std::int64_t id) {
  struct Stored {
    std::int64_t specimen = 0;
    std::string method;
    nlohmann::json params;
    std::int64_t calibration_id;
  };
  auto r = storage_->read([id](sqlite3* db) {
    Statement q(db, "SELECT specimen_id, method, method_params, calibration_id FROM runs WHERE id=?");
    q.bind(1, id);
    if (!q.step()) throw MethodError("no run " + std::to_string(id));
    return Stored{q.integer(0), q.text(1), nlohmann::json::parse(q.text(2), nullptr, false),
                  q.isNull(3) ? 0 : q.integer(3)};
  });
  const Method* method = findMethod(r.method);
  if (!method) throw MethodError("method '" + r.method + "' is not known to this metabench");
  if (!r.params.is_object()) throw MethodError("its stored parameters cannot be read");
  sim::ParamValues given;
  for (const auto& [k, v] : r.params.items())
    if (v.is_number()) given[k] = v.get<double>();
  SpecimenInfo specimen = loadSpecimen(r.specimen);
  // With the calibration it was submitted with, whatever is active now.
  applyCalibration(specimen, r.calibration_id, r.calibration_id == 0);
  // Planned again against this bench: its config may have changed while the daemon was down.
  Prepared prepared = method->prepare(specimen, given, *bench_);
  return Job{id, method, std::move(specimen), std::move(prepared), std::nullopt, nlohmann::json()};
}

Service::StoredProgress Service::storedProgress(std::int64_t id) {
  return storage_->read([id](sqlite3* db) {
    StoredProgress out;
    double t_s = 0;
    Statement c(db, "SELECT max(cycle), max(t_s) FROM cycles WHERE run_id=?");
    c.bind(1, id);
    if (c.step() && !c.isNull(0)) {
      out.last_cycle = static_cast<std::int32_t>(c.integer(0));
      t_s = c.real(1);
    }
    Statement m(db, "SELECT max(seq), max(t_s) FROM samples WHERE run_id=?");
    m.bind(1, id);
    if (m.step() && !m.isNull(0)) {
      out.point.next_seq = m.integer(0) + 1;
      t_s = std::max(t_s, m.real(1));
    }
    Statement k(db, "SELECT checkpoint FROM runs WHERE id=?");
    k.bind(1, id);
    nlohmann::json checkpoint;
    if (k.step() && !k.isNull(0)) checkpoint = nlohmann::json::parse(k.text(0), nullptr, false);
    if (out.last_cycle >= 0) {
      // The checkpoint is committed with its cycle's row: they agree unless the database was edited.
      if (!checkpoint.is_object() || checkpoint.value("cycle", -2) != out.last_cycle)
        throw MethodError("its checkpoint does not match its last stored cycle " +
                          std::to_string(out.last_cycle));
      if (checkpoint.contains("turn_mm") && checkpoint["turn_mm"].is_number())
        out.point.turn_mm = checkpoint["turn_mm"].get<double>();
      out.observer_state = checkpoint.value("observer", nlohmann::json());
      double wall = checkpoint.value("wall_s", 0.0);
      double now = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
      if (wall > 0 && now > wall) out.downtime_s = now - wall;
    }
    // Tracks frames go on numbering after every stored one (the unfinished cycle's included).
    Statement f(db,
                "SELECT max(m) FROM (SELECT max(frame) AS m FROM tracks WHERE run_id=?1 UNION ALL "
                "SELECT max(frame) FROM tracks_truth WHERE run_id=?1)");
    f.bind(1, id);
    if (f.step() && !f.isNull(0)) out.point.next_frame = f.integer(0) + 1;
    out.point.next_cycle = out.last_cycle + 1;
    // The run clock goes on past everything stored, plus the time the bench stood still.
    out.point.t_offset_s = t_s + out.downtime_s;
    return out;
  });
}

void Service::queueResume(Job job, const StoredProgress& progress, const std::string& why) {
  std::int64_t id = job.run_id;
  std::int32_t next = progress.point.next_cycle;
  std::ostringstream detail;
  detail.precision(4);
  detail << why << "; continues at cycle " << next << " after " << progress.downtime_s << " s down";
  double t_s = progress.point.t_offset_s;
  request([=, text = detail.str()](sqlite3* db) {
    // The cycle that was in progress is discarded as a cycle; its raw samples stay, marked.
    Statement mark(db, "UPDATE samples SET discarded=1 WHERE run_id=? AND cycle>=?");
    mark.bind(1, id).bind(2, static_cast<std::int64_t>(next));
    mark.step();
    const int marked = sqlite3_changes(db);
    std::string full = text;
    if (marked > 0) {
      full += "; " + std::to_string(marked) + " raw samples of the unfinished cycle kept, marked discarded";
      // Samples are not in the change log (they are appended, never updated, apart from this mark): the lab
      // database learns of the mark from a row the replicator applies as the same UPDATE (README "Many
      // benches"); samples it has not pushed yet go with their mark.
      Statement log(db,
                    "INSERT INTO lab_changes(tbl, key1, key2) SELECT 'samples_discarded', ?, ? WHERE "
                    "(SELECT value FROM meta WHERE key = 'lab_replication') = 'on'");
      log.bind(1, id).bind(2, static_cast<std::int64_t>(next));
      log.step();
    }
    Statement ins(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?,?,'resume',?)");
    ins.bind(1, id).bind(2, t_s).bind(3, full);
    ins.step();
    return nlohmann::json();
  });
  transition(id, RunEvent::kResume);
  job.resume = progress.point;
  job.observer_state = progress.observer_state;
  {
    std::lock_guard lock(mutex_);
    queue_.push_back(std::move(job));
  }
  queue_changed_.notify_all();
  spdlog::info("run {} resumes at cycle {}", id, next);
}

void Service::requeueStoredRuns() {
  // Each run this restart interrupted is planned once: it reports what its observer had seen up to the last
  // stored cycle (restored from the checkpoint), as a run interrupted by a fault does, and, if the bench says
  // so, it is resumed ahead of the queued runs (it was running).
  for (auto id : storage_->recoveredRuns()) {
    try {
      Job job = planStoredRun(id);
      auto observer = job.method->observer(job.specimen, job.prepared);
      if (!observer && !job.method->resumable()) continue;
      StoredProgress progress = storedProgress(id);
      if (observer && !progress.observer_state.is_null()) {
        observer->restore(progress.observer_state);
        std::vector<ResultRow> measured = observer->results();
        storage_
            ->execute([=](sqlite3* db) {
              insertResults(db, id, measured);
              return nlohmann::json();
            })
            .get();
      }
      if (bench_->config().resume_interrupted && job.method->resumable()) {
        queueResume(std::move(job), progress, "resumed by the daemon at start ([bench] resume_interrupted)");
      }
    } catch (const std::exception& e) {
      spdlog::warn("run {} interrupted by the restart: no results from its checkpoint, not resumed: {}", id,
                   e.what());
    }
  }
  auto stored = storage_->read([](sqlite3* db) {
    std::vector<std::int64_t> out;
    Statement q(db, "SELECT id FROM runs WHERE state='queued' ORDER BY id");
    while (q.step()) out.push_back(q.integer(0));
    return out;
  });
  for (auto id : stored) {
    {
      std::lock_guard lock(mutex_);
      bool queued = false;
      for (const auto& j : queue_) queued = queued || j.run_id == id;
      if (queued) continue;
    }
    try {
      Job job = planStoredRun(id);
      if (job.method->resumable()) {
        // A resumed run that had not started again: it continues where it was.
        StoredProgress progress = storedProgress(id);
        job.resume = progress.point;
        job.observer_state = progress.observer_state;
      }
      queue_.push_back(std::move(job));
      spdlog::info("run {} is queued again after the restart", id);
    } catch (const std::exception& e) {
      spdlog::warn("run {} cannot be queued again: {}", id, e.what());
      transition(id, RunEvent::kFail, std::string("could not be planned again after a restart: ") + e.what());
    }
  }
}

sim::ParamValues checkRunParams(const Method& method, const RunRequest& request) {
  sim::ParamValues given = request.params;
  for (const auto& [key, word] : request.words) {
    auto value = method.paramWord(key, word);
    if (!value)
      throw ApiError(422, "bad-parameter", "parameter '" + key + "': '" + word + "' is not a number");
    given[key] = *value;
  }
  try {
    sim::resolveParams(method.params(), given);  // an unknown or out-of-range parameter is bad input
  } catch (const sim::ParamError& e) {
    throw ApiError(422, "bad-parameter", e.what());
  }
  return given;
}

nlohmann::json Service::submitRun(const nlohmann::json& body) {
  return getRun(queueRun(body, nullptr));
}

std::int64_t Service::queueRun(const nlohmann::json& body, const FrameCalibration* frame) {
  RunRequest req = parseRunRequest(body);
  const std::string& method_name = req.method;
  const Method* method = findMethod(method_name);
  if (!method) {
    std::string names;
    for (const auto& m : methods()) names += (names.empty() ? "" : ", ") + m->name();
    throw ApiError(422, "unknown-method", "unknown method '" + method_name + "' (known: " + names + ")");
  }
  SpecimenInfo specimen =
      loadSpecimen(req.specimen_label.empty() ? req.specimen : specimenByLabel(req.specimen_label));
  checkMethodApplies(method_name, specimen);
  applyCalibration(specimen, req.calibration.value_or(0), req.nominal);
  if (bench_->safety().estopped()) {
    throw ApiError(409, "estop-latched",
                   "the emergency stop is latched (" + bench_->safety().estopReason() +
                       "); nothing was queued. Clear it with `metabench estop --reset` first");
  }
  sim::ParamValues given = checkRunParams(*method, req);
  Prepared prepared;
  try {
    prepared = method->prepare(specimen, given, *bench_);
  } catch (const MethodError& e) {
    throw ApiError(422, "refused", e.what());
  } catch (const sim::ParamError& e) {
    throw ApiError(422, "bad-parameter", e.what());
  }
  // Refused now rather than queued to fail: a latched e-stop, or a specimen the stage still presses on.
  if (bench_->safety().estopped()) {
    throw ApiError(409, "estop",
                   "the emergency stop is latched (" + bench_->safety().estopReason() +
                       "); clear it with `metabench estop --reset` before starting a run");
  }
  // (A faulted device is not refused here: the run reconnects it when it starts.)
  if (std::string why = notReadyReason(prepared.plan.limits.max_force_n, false); !why.empty()) {
    throw ApiError(409, "not-ready", why);
  }
  // The gauge's calibration certificate (README "Instrument certificates"): refused here, before anything
  // moves, unless the request gives a reason to run without a valid one.
  nlohmann::json certs = checkCertificates(prepared.plan.limits.max_force_n, req.override_cert);
  std::string override_reason = certs["refusal"].get<std::string>().empty() ? "" : req.override_cert;
  std::vector<std::pair<std::string, std::string>> cert_events;
  if (!override_reason.empty())
    cert_events.emplace_back("certificate-override",
                             certs["refusal"].get<std::string>() + "; overridden: " + override_reason);
  for (const auto& w : certs["warnings"]) cert_events.emplace_back("certificate-range", w.get<std::string>());
  nlohmann::json cert_list = certs["certificates"];
  nlohmann::json params = prepared.params;
  nlohmann::json plan = prepared.plan.toJson();
  plan["dry_run"] = prepared.dry_run;
  std::string config_text = bench_->configText();
  std::vector<ResultRow> rows = prepared.predicted;
  rows.insert(rows.end(), prepared.truth.begin(), prepared.truth.end());
  std::int64_t specimen_id = specimen.id;
  std::int64_t calibration_id = specimen.calibration_id;
  nlohmann::json curve = prepared.predicted_curve;
  auto run_id =
      request([=](sqlite3* db) {
        Statement ins(db,
                      "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, "
                      "created_at, calibration_id) VALUES(?,?,?,?,?,'queued',?,?)");
        ins.bind(1, specimen_id).bind(2, method_name).bind(3, params.dump());
        ins.bind(4, config_text).bind(5, plan.dump()).bind(6, nowIso());
        if (calibration_id > 0) {
          ins.bind(7, calibration_id);
        } else {
          ins.bindNull(7);
        }
        ins.step();
        std::int64_t id = sqlite3_last_insert_rowid(db);
        Statement cert(db, "UPDATE runs SET certificates=?, cert_override=? WHERE id=?");
        cert.bind(1, cert_list.dump());
        if (override_reason.empty()) {
          cert.bindNull(2);
        } else {
          cert.bind(2, override_reason);
        }
        cert.bind(3, id).step();
        for (const auto& [kind, detail] : cert_events) {
          Statement ev(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?, 0, ?, ?)");
          ev.bind(1, id).bind(2, kind).bind(3, detail).step();
        }
        insertResults(db, id, rows);
        if (!curve.is_null()) {
          Statement pred(db, "INSERT INTO predictions(run_id, curve) VALUES(?,?)");
          pred.bind(1, id).bind(2, curve.dump());
          pred.step();
        }
        return nlohmann::json(id);
      }).get<std::int64_t>();
  {
    std::lock_guard lock(mutex_);
    queue_.push_back(Job{run_id, method, std::move(specimen), std::move(prepared), std::nullopt, nullptr});
    if (frame) frame_calibrations_[run_id] = *frame;
  }
  queue_changed_.notify_all();
  return run_id;
}

void Service::transition(std::int64_t run_id, RunEvent event, const std::string& error,
                         const std::string& stop_reason) {
  storage_
      ->execute([=](sqlite3* db) {
        Statement q(db, "SELECT state FROM runs WHERE id=?");
        q.bind(1, run_id);
        if (!q.step()) throw StorageError("no run " + std::to_string(run_id));
        auto from = parseRunState(q.text(0));
        auto to = from ? nextRunState(*from, event) : std::nullopt;
        if (!to) {
          throw StorageError("run " + std::to_string(run_id) + ": '" + runEventName(event) +
                             "' is not allowed in state '" + q.text(0) + "'");
        }
        const char* sql =
            *to == RunState::kRunning
                ? "UPDATE runs SET state=?, error=?, started_at=coalesce(started_at, ?) WHERE id=?"
            : *to == RunState::kQueued
                ? "UPDATE runs SET state=?, error=?, ended_at=NULL, stop_reason=NULL WHERE id=?"
                : "UPDATE runs SET state=?, error=?, ended_at=?, sample_count=(SELECT count(*) FROM "
                  "samples WHERE run_id=runs.id) WHERE id=?";
        Statement upd(db, sql);
        upd.bind(1, std::string(runStateName(*to))).bind(2, error);
        if (*to == RunState::kQueued) {
          upd.bind(3, run_id);
        } else {
          upd.bind(3, nowIso()).bind(4, run_id);
        }
        upd.step();
        if (!stop_reason.empty()) {
          Statement reason(db, "UPDATE runs SET stop_reason=? WHERE id=?");
          reason.bind(1, stop_reason).bind(2, run_id);
          reason.step();
        }
        return nlohmann::json();
      })
      .get();
}

void Service::workerLoop() {
  for (;;) {
    Job job;
    {
      std::unique_lock lock(mutex_);
      queue_changed_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (stopping_) return;
      job = std::move(queue_.front());
      queue_.pop_front();
      active_run_ = job.run_id;
      abort_active_ = false;
    }
    try {
      execute(job);
    } catch (const std::exception& e) {
      spdlog::error("run {}: {}", job.run_id, e.what());
      try {
        transition(job.run_id, RunEvent::kFail, std::string("internal error: ") + e.what());
      } catch (...) {
      }
    }
    // The frame calibration this run was for, if any: fitted before the next run starts.
    finishFrameCalibration(job.run_id);
    {
      std::lock_guard lock(mutex_);
      active_run_ = 0;
      active_run_error_.clear();
    }
    run_finished_.notify_all();
  }
}

void Service::execute(Job& job) {
  std::unique_lock dev(device_mutex_);
  transition(job.run_id, RunEvent::kStart);
  // A device that faulted earlier (unplugged, timed out) gets one reconnect: close + open.
  for (const auto& [role, device] : bench_->devices()) {
    if (device->state() != drivers::DeviceState::kFaulted) continue;
    try {
      device->close();
      device->open();
      spdlog::info("bench: reconnected {}", role);
    } catch (const std::exception& e) {
      std::string why = "device '" + role + "' is faulted and could not be reopened: " + e.what();
      bus_.publish(EventRecord{job.run_id, 0, "refused", why});
      live_.endRun("failed");
      transition(job.run_id, RunEvent::kFail, why);
      return;
    }
  }
  if (job.method && bench_->world())
    job.method->mount(job.specimen, job.prepared, *bench_, job.resume ? &*job.resume : nullptr);
  try {
    readNow();
  } catch (const ApiError&) {
    // Not fatal here: the executor's first reading fails the same way and marks the device.
  }
  if (std::string why = notReadyReason(job.prepared.plan.limits.max_force_n, true); !why.empty()) {
    bus_.publish(EventRecord{job.run_id, 0, "refused", why});
    live_.endRun("failed");
    transition(job.run_id, RunEvent::kFail, "refused: " + why);
    return;
  }
  // The certificate again, now that it starts: a run may wait in the queue past its gauge's due date (behind
  // a durability run of several days), or be queued again after a restart. The reason given at submission,
  // if any, still holds.
  try {
    checkCertificates(job.prepared.plan.limits.max_force_n, storedCertOverride(job.run_id));
  } catch (const ApiError& e) {
    std::string why = std::string(e.what()) + " (checked again when the run started)";
    const std::string queued = "; nothing was queued";
    if (auto at = why.find(queued); at != std::string::npos)
      why.replace(at, queued.size(), "; nothing moved");
    bus_.publish(EventRecord{job.run_id, 0, "refused", why});
    live_.endRun("failed");
    // A resumable run keeps what it did: interrupted, it can be resumed with a reason.
    transition(job.run_id, job.method && job.method->resumable() ? RunEvent::kInterrupt : RunEvent::kFail,
               "refused: " + why);
    return;
  }
  std::unique_ptr<RunObserver> observer =
      job.method ? job.method->observer(job.specimen, job.prepared) : nullptr;
  if (observer && job.resume && !job.observer_state.is_null()) observer->restore(job.observer_state);
  ExecutionResult result = executor_.execute(job.run_id, job.prepared.plan, abort_active_, observer.get(),
                                             job.resume ? &*job.resume : nullptr);
  dev.unlock();
  if (result.outcome != Outcome::kCompleted) {
    // The run is over and the bench is free; until its end is stored (after every sample before it, which
    // waits while storage is faulted), status and the live view say how it ended.
    std::lock_guard lock(mutex_);
    active_run_error_ = result.error;
  }
  // A resumable run stopped by a fault of a device or of storage is interrupted: `resume` continues it.
  const bool interrupt = result.outcome != Outcome::kCompleted && job.method && job.method->resumable() &&
                         (result.storage_fault || result.device_fault);
  const char* ended = interrupt ? "interrupted" : result.outcome == Outcome::kAborted ? "aborted" : "failed";
  if (result.outcome != Outcome::kCompleted && storage_->faulted()) live_.endRun(ended);
  // While storage is faulted this waits until it works again: the run's rows are kept, not dropped.
  storage_->flush();
  std::int64_t id = job.run_id;
  // Why the run ended, stored on it: the cycles' own reason, else how the execution ended.
  std::string stop_reason = result.stop_reason;
  if (stop_reason.empty()) {
    if (result.outcome == Outcome::kCompleted) {
      stop_reason = "completed";
    } else if (result.outcome == Outcome::kAborted) {
      stop_reason = result.trip && result.trip->kind == "estop" ? "estop" : "aborted";
    } else {
      stop_reason = result.storage_fault ? "storage" : result.trip ? "limit" : "fault";
    }
  }
  if (observer) {
    // Observed runs report what was observed, however they ended (every completed cycle counts).
    std::vector<ResultRow> measured = observer->results();
    storage_
        ->execute([=](sqlite3* db) {
          insertResults(db, id, measured);
          return nlohmann::json();
        })
        .get();
  }
  if (result.outcome != Outcome::kCompleted) {
    if (result.last_cycle >= 0 || (job.method && job.method->resumable())) {
      bus_.publish(EventRecord{
          id, 0, "stop",
          stop_reason + " after cycle " + std::to_string(result.last_cycle) + ": " + result.error});
    }
    live_.endRun(ended);
    transition(id,
               interrupt                             ? RunEvent::kInterrupt
               : result.outcome == Outcome::kAborted ? RunEvent::kAbort
                                                     : RunEvent::kFail,
               result.error, stop_reason);
    return;
  }
  std::string analysis_error;
  if (!observer) {
    RunSamples samples = storage_->read([&](sqlite3* db) {
      RunSamples s;
      Statement q(
          db, "SELECT deflection_mm, force_n, position_mm, phase FROM samples WHERE run_id=? ORDER BY seq");
      q.bind(1, id);
      while (q.step()) {
        s.deflection_mm.push_back(q.real(0));
        s.force_n.push_back(q.real(1));
        s.position_mm.push_back(q.real(2));
        s.phase.push_back(static_cast<int>(q.integer(3)));
      }
      return s;
    });
    std::vector<ResultRow> measured;
    try {
      measured = job.method->analyse(job.specimen, job.prepared, samples);
    } catch (const std::exception& e) {
      analysis_error = e.what();
    }
    storage_
        ->execute([=](sqlite3* db) {
          insertResults(db, id, measured);
          return nlohmann::json();
        })
        .get();
  }
  live_.endRun(analysis_error.empty() ? "completed" : "failed");
  if (!analysis_error.empty()) {
    transition(id, RunEvent::kFail, "analysis failed: " + analysis_error, "fault");
  } else {
    transition(id, RunEvent::kFinish, "", stop_reason);
  }
}

nlohmann::json Service::abortRun(std::int64_t id) {
  auto run = getRun(id);  // 404 if absent
  if (run["state"] == "interrupted") {
    // Given up instead of resumed.
    transition(id, RunEvent::kAbort, "interrupted run given up", "aborted");
    return getRun(id);
  }
  bool was_queued = false;
  {
    std::lock_guard lock(mutex_);
    if (active_run_ == id) {
      abort_active_ = true;
    } else {
      for (auto it = queue_.begin(); it != queue_.end(); ++it) {
        if (it->run_id == id) {
          queue_.erase(it);
          was_queued = true;
          break;
        }
      }
    }
  }
  if (was_queued) transition(id, RunEvent::kAbort, "aborted before it started");
  return getRun(id);
}

nlohmann::json Service::resumeRun(std::int64_t id, const std::string& override_cert) {
  auto run = getRun(id);  // 404 if absent
  const Method* method = findMethod(run["method"].get<std::string>());
  std::string state = run["state"];
  if (!method || !method->resumable()) {
    throw ApiError(409, "not-resumable",
                   "run " + std::to_string(id) + " is a " + run["method"].get<std::string>() +
                       " run; only interrupted durability runs can be resumed");
  }
  if (state != "interrupted") {
    throw ApiError(409, "not-resumable",
                   "run " + std::to_string(id) + " is " + state + "; only an interrupted run can be resumed");
  }
  if (bench_->safety().estopped()) {
    throw ApiError(409, "estop",
                   "the emergency stop is latched (" + bench_->safety().estopReason() +
                       "); clear it with `metabench estop --reset` before resuming");
  }
  Job job;
  StoredProgress progress;
  try {
    job = planStoredRun(id);
    progress = storedProgress(id);
  } catch (const MethodError& e) {
    throw ApiError(409, "not-resumable", "run " + std::to_string(id) + " cannot be resumed: " + e.what());
  } catch (const sim::ParamError& e) {
    throw ApiError(409, "not-resumable", "run " + std::to_string(id) + " cannot be resumed: " + e.what());
  }
  if (std::string why = notReadyReason(job.prepared.plan.limits.max_force_n, false); !why.empty()) {
    throw ApiError(409, "not-ready", why);
  }
  // The certificate as at submission; a durability run may outlive its gauge's due date. A reason given
  // now is stored with the run, like one given at submission.
  const std::string stored_override = storedCertOverride(id);
  nlohmann::json certs = checkCertificates(job.prepared.plan.limits.max_force_n,
                                           override_cert.empty() ? stored_override : override_cert);
  std::string reason = certs["refusal"].get<std::string>().empty() ? "" : override_cert;
  if (!reason.empty()) {
    std::string refusal = certs["refusal"];
    request([=](sqlite3* db) {
      Statement up(db, "UPDATE runs SET cert_override=? WHERE id=?");
      up.bind(1, reason).bind(2, id).step();
      Statement ev(db,
                   "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?, ?, 'certificate-override', ?)");
      ev.bind(1, id)
          .bind(2, progress.point.t_offset_s)
          .bind(3, refusal + "; overridden at resume: " + reason);
      ev.step();
      return nlohmann::json();
    });
  }
  queueResume(std::move(job), progress, "resumed by request");
  return getRun(id);
}

nlohmann::json Service::waitRun(std::int64_t id, double timeout_s) {
  auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                             std::chrono::duration<double>(timeout_s));
  for (;;) {
    auto run = getRun(id);
    auto state = parseRunState(run["state"]);
    bool ended = state && *state != RunState::kQueued && *state != RunState::kRunning;
    if (ended || std::chrono::steady_clock::now() >= deadline) return run;
    std::unique_lock lock(mutex_);
    run_finished_.wait_for(lock, std::chrono::milliseconds(20));
  }
}

}  // namespace metabench::daemon
