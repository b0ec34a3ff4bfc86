// The sampler loop.
#include "daemon/executor.h"

#include "daemon/capture.h"
#include "daemon/format.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <deque>
#include <sstream>
#include <vector>

namespace metabench::daemon {

namespace {

constexpr std::size_t kChunk = 64;

}  // namespace

// State of one execution.
struct Executor::Loop {
  Bench& bench;
  RecordBus& bus;
  LiveBuffer* live;
  const Plan& plan;
  std::int64_t run_id;
  const std::atomic<bool>& abort;
  double t0 = 0;
  double dt = 0;  // between checked readings (the safety rate)
  double t_next = 0;
  double record_dt = 0;  // between recorded samples (the method's rate)
  double record_next = 0;
  const Storage* storage = nullptr;
  std::int64_t seq = 0;
  ExecutionResult result{};
  std::vector<SampleRecord> chunk{};
  double last_publish = 0;
  Capture* capture = nullptr;  // live tracking; pumped here in simulated time
  RunObserver* observer = nullptr;
  std::vector<EventRecord> observer_events{};
  const ResumePoint* resume = nullptr;
  // Cycling: the cycle the samples belong to (-1 outside), whether its raw samples are stored, the turning
  // point found by the first cycle, and the ring of the latest cycles that are not stored (yet).
  std::int32_t cycle = 0;
  bool keep_raw = true;
  std::optional<double> turn_mm{};
  std::deque<std::vector<SampleRecord>> ring{};
  std::size_t ring_cycles = 0;  // how many of ring's vectors are in use (the rest are kept for reuse)
  std::string stop_detail{};

  void event(const std::string& kind, const std::string& detail) {
    if (run_id == 0) {  // bench maintenance (jog, retract, home): logged, not stored
      spdlog::info("bench: {}: {}", kind, detail);
      return;
    }
    flush();
    bus.publish(EventRecord{run_id, bench.clock().now_s() - t0, kind, detail});
  }

  void flush() {
    if (chunk.empty()) return;
    bus.publish(chunk.data(), chunk.size());
    chunk.clear();
  }

  bool fail(Outcome outcome, const std::string& error, const char* kind = nullptr) {
    bench.stage().stop();
    flushRing();
    result.outcome = outcome;
    result.error = error;
    event(kind ? kind : outcome == Outcome::kAborted ? "abort" : "fault", error);
    return false;
  }

  // One sampler tick at the safety rate: read, check, publish when a recorded sample is due. Returns false
  // when the run must end.
  bool tick(const Step& step, double& force_n, drivers::StageStatus& status) {
    t_next += dt;
    bench.clock().sleepUntil(t_next);
    if (abort.load(std::memory_order_relaxed)) return fail(Outcome::kAborted, "aborted by request");
    if (storage && storage->faulted()) {
      // Nothing may move that cannot be recorded: stop first, then end the run with the reason.
      bench.stage().stop();
      result.storage_fault = true;
      return fail(Outcome::kFailed, "storage: " + storage->fault(), "storage");
    }
    // Stage first, then the gauge: the force reading goes straight to the supervisor.
    auto st = bench.stage().status();
    if (!st) {
      bench.safety().deviceFault("stage '" + bench.stage().name() + "': " + st.error().describe());
      bench.stage().markFaulted(st.error());
      result.device_fault = true;
      return fail(Outcome::kFailed, "stage '" + bench.stage().name() + "': " + st.error().describe());
    }
    auto read_time = std::chrono::steady_clock::now();
    auto reading = bench.gauge().read();
    if (!reading) {
      bench.safety().deviceFault("gauge '" + bench.gauge().name() + "': " + reading.error().describe());
      bench.gauge().markFaulted(reading.error());
      result.device_fault = true;
      return fail(Outcome::kFailed, "gauge '" + bench.gauge().name() + "': " + reading.error().describe());
    }
    status = st.value();
    force_n = reading.value().force_n;
    // The supervisor sees the reading first (and stops the stage on a trip); then it is recorded, the
    // tripping reading included.
    double age_s = bench.clock().now_s() - reading.value().t.mono_s;
    auto trip = bench.safety().check(reading.value(), status.position_mm, read_time, age_s);
    if (!trip) bench.safety().feedWatchdog();
    // Record at the method's rate; a tripping reading is always recorded.
    bool due = t_next + 0.5 * dt >= record_next || trip.has_value();
    if (due) {
      record_next += record_dt;
      if (record_next < t_next) record_next = t_next + record_dt;
    }
    if (step.record && due && run_id != 0) {
      SampleRecord s;
      s.run_id = run_id;
      s.t_s = reading.value().t.mono_s - t0;
      s.position_mm = status.position_mm;
      s.force_n = force_n;
      s.deflection_mm = result.contact_found ? status.position_mm - result.contact_mm -
                                                   plan.frame_compliance_mm_per_n * force_n
                                             : 0.0;
      s.phase = step.phase;
      s.cycle = cycle;
      if (observer) {
        observer->onSample(s);
        observer->takeEvents(observer_events);
        for (auto& e : observer_events) {
          e.run_id = run_id;
          bus.publish(std::move(e));
        }
        observer_events.clear();
      }
      if (keep_raw) {
        s.seq = seq++;
        chunk.push_back(s);
      } else if (ring_cycles > 0) {
        ring[ring_cycles - 1].push_back(s);
      }
    }
    if (chunk.size() >= kChunk || t_next - last_publish > 0.01) {
      bench.safety().observe(reading.value(), status);
      flush();
      last_publish = t_next;
    }
    if (trip) {
      result.trip = trip;
      return fail(trip->kind == "estop" ? Outcome::kAborted : Outcome::kFailed,
                  trip->kind + ": " + trip->detail);
    }
    if (capture && bench.simulatedTime()) capture->pump();
    if (capture && plan.track.required && capture->lost()) {
      result.device_fault = true;
      return fail(Outcome::kFailed, "camera '" + bench.camera()->name() + "' lost: " + capture->lostReason());
    }
    if (status.alarm) {
      bench.safety().deviceFault("stage alarm: " + status.alarm_text);
      result.device_fault = true;
      return fail(Outcome::kFailed, "stage '" + bench.stage().name() + "' alarm: " + status.alarm_text);
    }
    return true;
  }

  bool runMove(const Step& step, double target) {
    auto sent = bench.safety().move(target, step.speed_mm_s);
    if (!sent)
      return fail(Outcome::kFailed, "move to " + fmt(target, 6) + " mm refused: " + sent.error().describe());
    auto start = bench.stage().status();
    double from = start ? start.value().position_mm : target;
    double distance = std::abs(target - from);
    // Generous bound: cruise time, acceleration and latency allowance; a stalled stage is caught here.
    double sent_s = bench.clock().now_s();
    double deadline = sent_s + 2.0 * distance / step.speed_mm_s + 5.0;
    double force = 0;
    drivers::StageStatus status;
    bool started = false;
    bool armed = !step.arm_below_n.has_value();
    for (;;) {
      if (!tick(step, force, status)) return false;
      if (live && distance > 0) live->setStep(current_step, std::abs(status.position_mm - from) / distance);
      if (step.observer_ends && observer && observer->endStep()) {
        bench.stage().stop();
        event("stop-condition", step.label + ": ended by the method at stage position " +
                                    fmt(status.position_mm, 6) + " mm, " + fmt(force, 6) + " N");
        return settle(step);
      }
      if (step.kind == StepKind::kMoveUntil) {
        armed = armed || force < *step.arm_below_n;
        if (armed && force >= step.until_force_n) {
          bench.stage().stop();
          if (step.sets_turn) turn_mm = status.position_mm - result.contact_mm;
          if (step.sets_contact) {
            result.contact_found = true;
            result.contact_mm = status.position_mm;
            event("contact", "at " + fmt(status.position_mm, 6) + " mm, " + fmt(force, 6) + " N");
          } else {
            event("stop-condition",
                  step.label + ": " + fmt(force, 6) + " N at " + fmt(status.position_mm, 6) + " mm");
          }
          if (!settle(step)) return false;
          if (step.sets_turn) turn_mm = lastPosition() - result.contact_mm;
          return true;
        }
      }
      started = started || status.moving;
      if (!status.moving) {
        // A stage may report standstill for a moment after the command (latency): only a stage that
        // moved, or stayed still well past its latency, has stopped.
        bool settled = started || bench.clock().now_s() - sent_s > 0.2;
        bool at_target = std::abs(status.position_mm - target) <= plan.arrival_tolerance_mm;
        if (settled && step.kind == StepKind::kMoveUntil && step.must_trigger) {
          return fail(Outcome::kFailed, step.label + ": force never reached " + fmt(step.until_force_n, 6) +
                                            " N up to " + fmt(status.position_mm, 6) + " mm");
        }
        if (at_target) {
          if (step.sets_turn && !turn_mm) turn_mm = status.position_mm - result.contact_mm;
          if (step.kind == StepKind::kMove && step.sets_contact) {
            // A known engagement point (a mechanism's handle at rest on its pin), not a force criterion.
            result.contact_found = true;
            result.contact_mm = status.position_mm;
            event("contact",
                  step.label + ": at " + fmt(status.position_mm, 6) + " mm, " + fmt(force, 6) + " N");
          }
          return true;
        }
        if (settled) {
          return fail(Outcome::kFailed, "stage stopped at " + fmt(status.position_mm, 6) + " mm, short of " +
                                            fmt(target, 6) + " mm");
        }
      }
      if (bench.clock().now_s() > deadline) {
        return fail(Outcome::kFailed, "move to " + fmt(target, 6) + " mm did not finish in time (at " +
                                          fmt(status.position_mm, 6) + " mm)");
      }
    }
  }

  // After a stop: sample until the stage reports standstill.
  bool settle(const Step& step) {
    double force = 0;
    drivers::StageStatus status;
    double deadline = bench.clock().now_s() + 2.0;
    do {
      if (!tick(step, force, status)) return false;
      if (bench.clock().now_s() > deadline)
        return fail(Outcome::kFailed, "stage did not come to rest after stop");
    } while (status.moving);
    return true;
  }

  bool runHome(const Step& step) {
    auto sent = bench.safety().home();
    if (!sent) return fail(Outcome::kFailed, "home refused: " + sent.error().describe());
    double sent_s = bench.clock().now_s();
    double deadline = sent_s + 120.0;
    double force = 0;
    drivers::StageStatus status;
    for (;;) {
      if (!tick(step, force, status)) return false;
      if (status.homed && !status.moving && bench.clock().now_s() - sent_s > 0.05) return true;
      if (bench.clock().now_s() > deadline) return fail(Outcome::kFailed, "homing did not finish in 120 s");
    }
  }

  bool runHold(const Step& step) {
    double end = bench.clock().now_s() + step.hold_s;
    double force = 0;
    drivers::StageStatus status;
    while (bench.clock().now_s() < end) {
      if (!tick(step, force, status)) return false;
    }
    return true;
  }

  double lastPosition() {
    auto st = bench.stage().status();
    return st ? st.value().position_mm : 0.0;
  }

  // The raw samples of the cycles not stored by the policy, from the newest stored cycle on, go to storage
  // when the cycles end (for any reason): the cycles just before a stop are kept.
  void flushRing() {
    for (std::size_t i = 0; i < ring_cycles; ++i) {
      for (auto& s : ring[i]) {
        s.seq = seq++;
        chunk.push_back(s);
        if (chunk.size() >= kChunk) flush();
      }
      ring[i].clear();
    }
    ring_cycles = 0;
    flush();
  }

  void beginCycle(std::int32_t c) {
    cycle = c;
    if (capture && plan.track.cycles_only) capture->setActive(plan.track.tracks(c));
    keep_raw = plan.raw.keeps(c);
    if (keep_raw) {
      for (std::size_t i = 0; i < ring_cycles; ++i) ring[i].clear();  // stored ones come after these
      ring_cycles = 0;
      return;
    }
    std::size_t cap = static_cast<std::size_t>(std::max(plan.raw.keep_last, 0));
    if (cap == 0) return;
    if (ring_cycles == cap) {
      // The oldest cycle leaves the ring; its vector is reused for this one.
      ring.push_back(std::move(ring.front()));
      ring.pop_front();
      ring.back().clear();
    } else {
      if (ring.size() <= ring_cycles) ring.emplace_back();
      ring[ring_cycles].clear();
      ++ring_cycles;
    }
  }

  std::string checkpoint(std::int32_t c, double t_s) const {
    nlohmann::json j{
        {"cycle", c},
        {"next_seq", seq},
        {"t_s", t_s},
        {"wall_s",
         std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count()}};
    if (turn_mm) j["turn_mm"] = *turn_mm;
    if (observer) j["observer"] = observer->state();
    return j.dump();
  }

  bool runStep(const Step& step);

  bool runCycles(const Step& step) {
    std::int32_t first = resume ? resume->next_cycle : 0;
    if (live) live->setCycles(first - 1, step.last_cycle);
    for (std::int32_t c = first; c <= step.last_cycle; ++c) {
      beginCycle(c);
      for (const Step& b : step.body) {
        if (!runStep(b)) return false;
      }
      double t_s = bench.clock().now_s() - t0;
      CycleEnd end = observer ? observer->onCycleEnd(c, t_s) : CycleEnd{};
      end.row.run_id = run_id;
      end.row.cycle = c;
      end.row.t_s = t_s;
      end.row.checkpoint = checkpoint(c, t_s);
      flush();  // the cycle's samples go before its summary
      bus.publish(end.row);
      if (end.fail) return fail(Outcome::kFailed, end.detail);
      result.last_cycle = c;
      if (!end.stop.empty()) {
        result.stop_reason = end.stop;
        stop_detail = end.detail;
        break;
      }
      if (c == step.last_cycle) {
        result.stop_reason = "cycles_done";
        stop_detail = "all " + std::to_string(c) + " cycles completed";
      }
    }
    cycle = -1;
    if (capture && plan.track.cycles_only) capture->setActive(false);
    keep_raw = true;
    flushRing();
    event("stop", result.stop_reason + " at cycle " + std::to_string(result.last_cycle) + ": " + stop_detail);
    return true;
  }

  std::size_t current_step = 0;
};

bool Executor::Loop::runStep(const Step& step) {
  switch (step.kind) {
    case StepKind::kTare: {
      auto t = bench.gauge().tare();
      if (!t) return fail(Outcome::kFailed, "tare failed: " + t.error().describe());
      return true;
    }
    case StepKind::kHold: return runHold(step);
    case StepKind::kHome: return runHome(step);
    case StepKind::kCycle: return runCycles(step);
    case StepKind::kMove:
    case StepKind::kMoveUntil: {
      if (step.relative_to_contact && !result.contact_found) {
        return fail(Outcome::kFailed,
                    "step '" + step.label + "' needs a contact position and none was found");
      }
      if (step.sets_turn && turn_mm) {
        // The turning point is known: a plain move to it.
        Step to_turn = step;
        to_turn.kind = StepKind::kMove;
        to_turn.sets_turn = false;
        return runMove(to_turn, result.contact_mm + *turn_mm);
      }
      double target = step.target_mm + (step.relative_to_contact ? result.contact_mm : 0.0);
      return runMove(step, target);
    }
  }
  return fail(Outcome::kFailed, "unknown step kind");
}

Executor::Executor(Bench& bench, RecordBus& bus, LiveBuffer* live, const Storage* storage)
    : bench_(bench), bus_(bus), live_(live), storage_(storage) {}

ExecutionResult Executor::execute(std::int64_t run_id, const Plan& plan, const std::atomic<bool>& abort,
                                  RunObserver* observer, const ResumePoint* resume) {
  // Run 0 is bench maintenance: nothing goes to the live view or storage.
  Loop loop{bench_, bus_, run_id != 0 ? live_ : nullptr, plan, run_id, abort};
  loop.chunk.reserve(kChunk);
  loop.observer = observer;
  loop.resume = resume;
  bool cycling = false;
  for (const auto& s : plan.steps) cycling = cycling || s.kind == StepKind::kCycle;
  loop.cycle = cycling ? -1 : 0;
  loop.t0 = bench_.clock().now_s() - (resume ? resume->t_offset_s : 0.0);
  if (resume) {
    loop.seq = resume->next_seq;
    loop.turn_mm = resume->turn_mm;
  }
  loop.t_next = bench_.clock().now_s();
  loop.dt = 1.0 / bench_.checkRateHz(plan.sample_rate_hz);
  loop.record_dt = 1.0 / plan.sample_rate_hz;
  loop.record_next = loop.t_next + loop.dt;
  loop.last_publish = loop.t_next;
  loop.storage = storage_;
  if (loop.live) loop.live->beginRun(run_id, plan.steps.size());

  if (std::string why = checkPlan(plan, bench_); !why.empty()) {
    loop.result.error = "refused: " + why;
    loop.event("refused", why);
    return loop.result;
  }
  if (bench_.safety().estopped()) {
    loop.result.error = "emergency stop is latched: " + bench_.safety().estopReason();
    loop.event("refused", loop.result.error);
    return loop.result;
  }
  bench_.safety().arm(plan.limits);
  std::unique_ptr<Capture> capture;
  if (run_id != 0 && bench_.tracking().enabled && bench_.camera() &&
      bench_.camera()->state() == drivers::DeviceState::kReady) {
    try {
      capture = std::make_unique<Capture>(bench_, bus_, run_id, loop.t0, observer,
                                          plan.track.cycles_only ? plan.track.frame_rate_hz : 0.0,
                                          resume ? resume->next_frame : 0);
      // A plan that tracks only some cycles starts with the camera idle (beginCycle switches it).
      if (plan.track.cycles_only) capture->setActive(false);
      if (!bench_.simulatedTime()) capture->start();
      loop.capture = capture.get();
    } catch (const std::exception& e) {
      loop.event("tracking", std::string("live tracking is off for this run: ") + e.what());
    }
  }
  bool ok = true;
  for (std::size_t i = 0; ok && i < plan.steps.size(); ++i) {
    loop.current_step = i;
    if (loop.live) loop.live->setStep(i, 0);
    ok = loop.runStep(plan.steps[i]);
  }
  if (capture) {
    capture->stop();
    loop.event("tracking", std::to_string(capture->frames()) + " frames, " +
                               std::to_string(capture->observations()) + " marker observations");
  }
  loop.flushRing();
  bench_.safety().disarm();
  if (ok) loop.result.outcome = Outcome::kCompleted;
  loop.result.samples = loop.seq;
  return loop.result;
}

}  // namespace metabench::daemon
