// A method's eye on its run while it goes on: every recorded sample as it is taken (stored or not) and the
// end of every cycle, where it summarises the cycle and decides whether the run goes on. The same hook serves
// every method that watches its run (durability stop criteria, fold events).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/records.h"

namespace metabench::daemon {

struct ResultRow {
  std::string name;
  std::string source;  // measured, predicted, sim_truth
  std::optional<double> value;
  std::string unit;
};

// What the observer says at the end of a cycle.
struct CycleEnd {
  CycleRecord row;     // the cycle's summary (run id, cycle, t_s and checkpoint are filled by the executor)
  std::string stop;    // empty: go on; else why the run stops here (force_drop, no_snap, break, duration)
  std::string detail;  // for the stop event
  bool fail = false;   // the run fails here with `detail` (e.g. a characterisation cycle the model refutes)
};

// Called on the sampler thread, in time order; must be quick and must not block.
class RunObserver {
 public:
  virtual ~RunObserver() = default;
  virtual void onSample(const SampleRecord& sample) = 0;
  virtual CycleEnd onCycleEnd(std::int32_t cycle, double t_s) = 0;
  // What a resumed run needs to go on deciding as if it had not stopped (stored in each cycle's checkpoint).
  virtual nlohmann::json state() const = 0;
  virtual void restore(const nlohmann::json& state) = 0;
  // The measured results at the end of the run, from what was observed (the run is never re-read).
  virtual std::vector<ResultRow> results() const = 0;

  // Events seen since the last call (a fold), moved into `out` with their run-clock times; the executor
  // publishes them after every sample. The default sees none.
  virtual void takeEvents(std::vector<EventRecord>& out) {}
  // Whether a step marked Step::observer_ends may end now (the fold test: every cell folded and the force
  // past its stop force). Sampler thread, after onSample().
  virtual bool endStep() const { return false; }
  // Marker observations of live tracking, as published (on the simulated bench followed by the frame's true
  // centres, TrackRecord::truth). In real time this is the capture thread: an observer that keeps them locks.
  virtual void onTracks(const TrackRecord* rows, std::size_t n) {}
};

}  // namespace metabench::daemon
