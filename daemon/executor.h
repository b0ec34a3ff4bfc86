// Executes a plan on the bench: the sampler loop that reads gauge and stage, hands every reading to the
// safety supervisor before anything else, and publishes samples and events on the record bus.
#pragma once

#include <atomic>
#include <cstdint>
#include <optional>
#include <string>

#include "daemon/bench.h"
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
};

// Not thread-safe: one execution at a time (the run engine's worker). abort may be set from any thread.
class Executor {
 public:
  // With `storage`, a storage fault stops the stage and ends the run (nothing moves that cannot be recorded).
  Executor(Bench& bench, RecordBus& bus, LiveBuffer* live = nullptr, const Storage* storage = nullptr);
  ExecutionResult execute(std::int64_t run_id, const Plan& plan, const std::atomic<bool>& abort);

 private:
  struct Loop;
  Bench& bench_;
  RecordBus& bus_;
  LiveBuffer* live_;
  const Storage* storage_;
};

}  // namespace metabench::daemon
