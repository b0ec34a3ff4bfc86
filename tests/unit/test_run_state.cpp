// The run state machine: every legal transition, and every illegal one refused.
#include <gtest/gtest.h>

#include "daemon/run_state.h"

using namespace metabench::daemon;

TEST(RunState, LegalTransitions) {
  EXPECT_EQ(nextRunState(RunState::kQueued, RunEvent::kStart), RunState::kRunning);
  EXPECT_EQ(nextRunState(RunState::kQueued, RunEvent::kAbort), RunState::kAborted);
  EXPECT_EQ(nextRunState(RunState::kQueued, RunEvent::kRecover), RunState::kInterrupted);
  EXPECT_EQ(nextRunState(RunState::kRunning, RunEvent::kFinish), RunState::kCompleted);
  EXPECT_EQ(nextRunState(RunState::kRunning, RunEvent::kAbort), RunState::kAborted);
  EXPECT_EQ(nextRunState(RunState::kRunning, RunEvent::kFail), RunState::kFailed);
  EXPECT_EQ(nextRunState(RunState::kRunning, RunEvent::kRecover), RunState::kInterrupted);
}

TEST(RunState, EveryOtherTransitionIsRefused) {
  const RunState states[] = {RunState::kQueued,  RunState::kRunning, RunState::kCompleted,
                             RunState::kAborted, RunState::kFailed,  RunState::kInterrupted};
  const RunEvent events[] = {RunEvent::kStart, RunEvent::kFinish, RunEvent::kAbort, RunEvent::kFail,
                             RunEvent::kRecover};
  int legal = 0;
  for (auto s : states) {
    for (auto e : events) {
      auto next = nextRunState(s, e);
      if (isFinal(s)) {
        EXPECT_FALSE(next) << runStateName(s) << " + " << runEventName(e);
      }
      if (s == RunState::kQueued && (e == RunEvent::kFinish)) EXPECT_FALSE(next);
      if (s == RunState::kRunning && e == RunEvent::kStart) EXPECT_FALSE(next);
      legal += next.has_value();
    }
  }
  EXPECT_EQ(legal, 8);
}

TEST(RunState, NamesRoundTrip) {
  for (int i = 0; i < 6; ++i) {
    auto s = static_cast<RunState>(i);
    EXPECT_EQ(parseRunState(runStateName(s)), s);
  }
  EXPECT_FALSE(parseRunState("paused"));
}
