// Run states and the one transition table that every state change goes through.
//
//            start             finish
//   queued ─────────► running ─────────► completed
//     │                 │  │
//     │ abort           │  │ fail
//     ▼                 │  └──────────► failed
//   aborted ◄───────────┘ abort
//
//   queued ── fail (an internal error before the run started) ──► failed
//   queued / running ── recover (daemon restarted) ──► interrupted (the service keeps queued runs queued)
//   running ── interrupt (a device or storage fault a resumable run can continue after) ──► interrupted
//   interrupted ── resume ──► queued (then start, as any queued run; it continues at its next cycle)
//   interrupted ── abort ──► aborted (given up instead of resumed)
#pragma once

#include <optional>
#include <string>

namespace metabench::daemon {

enum class RunState { kQueued, kRunning, kCompleted, kAborted, kFailed, kInterrupted };
enum class RunEvent { kStart, kFinish, kAbort, kFail, kRecover, kInterrupt, kResume };

const char* runStateName(RunState state);
const char* runEventName(RunEvent event);
std::optional<RunState> parseRunState(const std::string& name);
// The next state, or nullopt when `event` is not allowed in `state`.
std::optional<RunState> nextRunState(RunState state, RunEvent event);
// No event leads out of it (interrupted is not final: it may be resumed or aborted).
bool isFinal(RunState state);

}  // namespace metabench::daemon
