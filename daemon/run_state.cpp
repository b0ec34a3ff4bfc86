// The run state transition table.
#include "daemon/run_state.h"

namespace metabench::daemon {

namespace {

struct Transition {
  RunState from;
  RunEvent event;
  RunState to;
};

constexpr Transition kTransitions[] = {
    {RunState::kQueued, RunEvent::kStart, RunState::kRunning},
    {RunState::kQueued, RunEvent::kAbort, RunState::kAborted},
    {RunState::kQueued, RunEvent::kFail, RunState::kFailed},
    {RunState::kQueued, RunEvent::kRecover, RunState::kInterrupted},
    {RunState::kRunning, RunEvent::kFinish, RunState::kCompleted},
    {RunState::kRunning, RunEvent::kAbort, RunState::kAborted},
    {RunState::kRunning, RunEvent::kFail, RunState::kFailed},
    {RunState::kRunning, RunEvent::kRecover, RunState::kInterrupted},
    {RunState::kRunning, RunEvent::kInterrupt, RunState::kInterrupted},
    {RunState::kInterrupted, RunEvent::kResume, RunState::kQueued},
    {RunState::kInterrupted, RunEvent::kAbort, RunState::kAborted},
};

constexpr const char* kStateNames[] = {"queued", "running", "completed", "aborted", "failed", "interrupted"};

}  // namespace

const char* runStateName(RunState state) {
  return kStateNames[static_cast<int>(state)];
}

const char* runEventName(RunEvent event) {
  switch (event) {
    case RunEvent::kStart: return "start";
    case RunEvent::kFinish: return "finish";
    case RunEvent::kAbort: return "abort";
    case RunEvent::kFail: return "fail";
    case RunEvent::kRecover: return "recover";
    case RunEvent::kInterrupt: return "interrupt";
    case RunEvent::kResume: return "resume";
  }
  return "unknown";
}

std::optional<RunState> parseRunState(const std::string& name) {
  for (int i = 0; i < 6; ++i) {
    if (name == kStateNames[i]) return static_cast<RunState>(i);
  }
  return std::nullopt;
}

std::optional<RunState> nextRunState(RunState state, RunEvent event) {
  for (const auto& t : kTransitions) {
    if (t.from == state && t.event == event) return t.to;
  }
  return std::nullopt;
}

bool isFinal(RunState state) {
  return state != RunState::kQueued && state != RunState::kRunning && state != RunState::kInterrupted;
}

}  // namespace metabench::daemon
