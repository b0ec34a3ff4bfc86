// Executes a plan on the bench: the sampler loop that reads gauge and stage, hands every reading to the
// safety supervisor before anything else, and publishes samples and events on the record bus.
#pragma once

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>

#include "daemon/bench.h"
#include "daemon/observer.h"
#include "daemon/plan.h"
#include "daemon/record_bus.h"
#include "daemon/storage.h"

namespace metabench::daemon {

enum class Outcome { kCompleted, kAborted, kFailed };

struct ExecutionResult {
  Outcome outcome = Outcome::kFailed;
  std::string error;      // why it did not complete
  double contact_mm = 0;  // where kMoveUntil found contact
  bool contact_found = false;
  std::int64_t samples = 0;    // recorded samples (seq runs 0 .. samples-1)
  std::optional<Trip> trip;    // the safety trip that ended it, if any
  bool storage_fault = false;  // ended because storage could not keep up or failed
  bool device_fault = false;   // ended because a device failed (read error, alarm)
  // Cycling plans: the last completed cycle (-1: none) and why the cycles ended (cycles_done, or the
  // observer's reason); empty when the run ended otherwise (abort, trip, fault).
  std::int32_t last_cycle = -1;
  std::string stop_reason;
};

// Not thread-safe: one execution at a time (the run engine's worker). abort may be set from any thread.
class Executor {
 public:
  // With `storage`, a storage fault stops the stage and ends the run (nothing moves that cannot be recorded).
  Executor(Bench& bench, RecordBus& bus, LiveBuffer* live = nullptr, const Storage* storage = nullptr);
  // `observer` (optional) sees every recorded sample and decides at cycle ends; `resume` continues a cycling
  // run: the steps before the cycle step run again (re-approach, re-tare), then cycles from next_cycle.
  ExecutionResult execute(std::int64_t run_id, const Plan& plan, const std::atomic<bool>& abort,
                          RunObserver* observer = nullptr, const ResumePoint* resume = nullptr);

 private:
  struct Loop;
  Bench& bench_;
  RecordBus& bus_;
  LiveBuffer* live_;
  const Storage* storage_;
};

}  // namespace metabench::daemon
