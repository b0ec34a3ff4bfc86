// The run state machine: the whole transition table, every (state, event) pair either allowed with its
// target state or refused.
#include <gtest/gtest.h>

#include <optional>

#include "daemon/run_state.h"

using namespace metabench::daemon;

namespace {

constexpr RunState kStates[] = {RunState::kQueued,  RunState::kRunning, RunState::kCompleted,
                                RunState::kAborted, RunState::kFailed,  RunState::kInterrupted};
constexpr RunEvent kEvents[] = {RunEvent::kStart,   RunEvent::kFinish,    RunEvent::kAbort, RunEvent::kFail,
                                RunEvent::kRecover, RunEvent::kInterrupt, RunEvent::kResume};
constexpr std::optional<RunState> kNo = std::nullopt;

// The documented table (daemon/run_state.h, README "How a run works"): rows are states in kStates order,
// columns events in kEvents order; nullopt = refused.
const std::optional<RunState> kExpected[6][7] = {
    // start, finish, abort, fail, recover, interrupt, resume
    {RunState::kRunning, kNo, RunState::kAborted, RunState::kFailed, RunState::kInterrupted, kNo,
     kNo},  // queued
    {kNo, RunState::kCompleted, RunState::kAborted, RunState::kFailed, RunState::kInterrupted,
     RunState::kInterrupted, kNo},                                     // running
    {kNo, kNo, kNo, kNo, kNo, kNo, kNo},                               // completed
    {kNo, kNo, kNo, kNo, kNo, kNo, kNo},                               // aborted
    {kNo, kNo, kNo, kNo, kNo, kNo, kNo},                               // failed
    {kNo, kNo, RunState::kAborted, kNo, kNo, kNo, RunState::kQueued},  // interrupted
};

}  // namespace

TEST(RunState, EveryStateAndEventPairFollowsTheTable) {
  static_assert(std::size(kStates) == 6 && std::size(kEvents) == 7, "the test covers every state and event");
  int allowed = 0;
  for (std::size_t s = 0; s < std::size(kStates); ++s) {
    for (std::size_t e = 0; e < std::size(kEvents); ++e) {
      const auto next = nextRunState(kStates[s], kEvents[e]);
      const auto& want = kExpected[s][e];
      EXPECT_EQ(next, want) << runStateName(kStates[s]) << " + " << runEventName(kEvents[e]) << ": got "
                            << (next ? runStateName(*next) : "refused") << ", want "
                            << (want ? runStateName(*want) : "refused");
      allowed += want.has_value();
    }
  }
  EXPECT_EQ(allowed, 11);  // the table's eleven transitions
}

TEST(RunState, FinalStatesAreExactlyThoseWithoutWayOut) {
  for (std::size_t s = 0; s < std::size(kStates); ++s) {
    bool any = false;
    for (std::size_t e = 0; e < std::size(kEvents); ++e) any = any || kExpected[s][e].has_value();
    EXPECT_EQ(isFinal(kStates[s]), !any) << runStateName(kStates[s]);
  }
}

TEST(RunState, NamesRoundTrip) {
  for (auto s : kStates) EXPECT_EQ(parseRunState(runStateName(s)), s);
  EXPECT_FALSE(parseRunState("paused"));
  EXPECT_FALSE(parseRunState(""));
  EXPECT_STREQ(runEventName(RunEvent::kRecover), "recover");
}
