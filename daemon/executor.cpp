// The sampler loop.
#include "daemon/executor.h"

#include "daemon/capture.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <sstream>
#include <vector>

namespace metabench::daemon {

namespace {

std::string fmt(double v) {
  std::ostringstream out;
  out.precision(6);
  out << v;
  return out.str();
}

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
  ExecutionResult result;
  std::vector<SampleRecord> chunk;
  double last_publish = 0;
  Capture* capture = nullptr;  // live tracking; pumped here in simulated time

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
      return fail(Outcome::kFailed, "stage '" + bench.stage().name() + "': " + st.error().describe());
    }
    auto read_time = std::chrono::steady_clock::now();
    auto reading = bench.gauge().read();
    if (!reading) {
      bench.safety().deviceFault("gauge '" + bench.gauge().name() + "': " + reading.error().describe());
      bench.gauge().markFaulted(reading.error());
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
      s.seq = seq++;
      s.t_s = reading.value().t.mono_s - t0;
      s.position_mm = status.position_mm;
      s.force_n = force_n;
      s.deflection_mm = result.contact_found ? status.position_mm - result.contact_mm -
                                                   plan.frame_compliance_mm_per_n * force_n
                                             : 0.0;
      s.phase = step.phase;
      chunk.push_back(s);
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
    if (status.alarm) {
      bench.safety().deviceFault("stage alarm: " + status.alarm_text);
      return fail(Outcome::kFailed, "stage '" + bench.stage().name() + "' alarm: " + status.alarm_text);
    }
    return true;
  }

  bool runMove(const Step& step, double target) {
    auto sent = bench.safety().move(target, step.speed_mm_s);
    if (!sent)
      return fail(Outcome::kFailed, "move to " + fmt(target) + " mm refused: " + sent.error().describe());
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
      if (step.kind == StepKind::kMoveUntil) {
        armed = armed || force < *step.arm_below_n;
        if (armed && force >= step.until_force_n) {
          bench.stage().stop();
          if (step.sets_contact) {
            result.contact_found = true;
            result.contact_mm = status.position_mm;
            event("contact", "at " + fmt(status.position_mm) + " mm, " + fmt(force) + " N");
          } else {
            event("stop-condition",
                  step.label + ": " + fmt(force) + " N at " + fmt(status.position_mm) + " mm");
          }
          return settle(step);
        }
      }
      started = started || status.moving;
      if (!status.moving) {
        // A stage may report standstill for a moment after the command (latency): only a stage that
        // moved, or stayed still well past its latency, has stopped.
        bool settled = started || bench.clock().now_s() - sent_s > 0.2;
        bool at_target = std::abs(status.position_mm - target) <= plan.arrival_tolerance_mm;
        if (settled && step.kind == StepKind::kMoveUntil && step.must_trigger) {
          return fail(Outcome::kFailed, step.label + ": force never reached " + fmt(step.until_force_n) +
                                            " N up to " + fmt(status.position_mm) + " mm");
        }
        if (at_target) return true;
        if (settled) {
          return fail(Outcome::kFailed,
                      "stage stopped at " + fmt(status.position_mm) + " mm, short of " + fmt(target) + " mm");
        }
      }
      if (bench.clock().now_s() > deadline) {
        return fail(Outcome::kFailed, "move to " + fmt(target) + " mm did not finish in time (at " +
                                          fmt(status.position_mm) + " mm)");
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

  std::size_t current_step = 0;
};

Executor::Executor(Bench& bench, RecordBus& bus, LiveBuffer* live, const Storage* storage)
    : bench_(bench), bus_(bus), live_(live), storage_(storage) {}

ExecutionResult Executor::execute(std::int64_t run_id, const Plan& plan, const std::atomic<bool>& abort) {
  // Run 0 is bench maintenance: nothing goes to the live view or storage.
  Loop loop{bench_, bus_, run_id != 0 ? live_ : nullptr, plan, run_id, abort};
  loop.chunk.reserve(kChunk);
  loop.t0 = bench_.clock().now_s();
  loop.t_next = loop.t0;
  loop.dt = 1.0 / bench_.checkRateHz(plan.sample_rate_hz);
  loop.record_dt = 1.0 / plan.sample_rate_hz;
  loop.record_next = loop.t0 + loop.dt;
  loop.last_publish = loop.t0;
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
      capture = std::make_unique<Capture>(bench_, bus_, run_id, loop.t0);
      if (!bench_.simulatedTime()) capture->start();
      loop.capture = capture.get();
    } catch (const std::exception& e) {
      loop.event("tracking", std::string("live tracking is off for this run: ") + e.what());
    }
  }
  bool ok = true;
  for (std::size_t i = 0; ok && i < plan.steps.size(); ++i) {
    const Step& step = plan.steps[i];
    loop.current_step = i;
    if (loop.live) loop.live->setStep(i, 0);
    switch (step.kind) {
      case StepKind::kTare: {
        auto t = bench_.gauge().tare();
        if (!t) ok = loop.fail(Outcome::kFailed, "tare failed: " + t.error().describe());
        break;
      }
      case StepKind::kHold: ok = loop.runHold(step); break;
      case StepKind::kHome: ok = loop.runHome(step); break;
      case StepKind::kMove:
      case StepKind::kMoveUntil: {
        if (step.relative_to_contact && !loop.result.contact_found) {
          ok = loop.fail(Outcome::kFailed,
                         "step '" + step.label + "' needs a contact position and none was found");
          break;
        }
        double target = step.target_mm + (step.relative_to_contact ? loop.result.contact_mm : 0.0);
        ok = loop.runMove(step, target);
        break;
      }
    }
  }
  if (capture) {
    capture->stop();
    loop.event("tracking", std::to_string(capture->frames()) + " frames, " +
                               std::to_string(capture->observations()) + " marker observations");
  }
  loop.flush();
  bench_.safety().disarm();
  if (ok) loop.result.outcome = Outcome::kCompleted;
  loop.result.samples = loop.seq;
  return loop.result;
}

}  // namespace metabench::daemon
