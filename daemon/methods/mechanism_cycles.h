// Durability cycling of a mechanism specimen (the `durability` method on a `mechanism`): the plan — the
// motion method's stroke, repeated — with the cycles the camera tracks, and the online per-cycle summary
// (peak handle force, energies, path error against the prediction) with its stop rule (README "The
// `durability` method", mechanisms).
#pragma once

#include <cstdint>
#include <limits>
#include <mutex>
#include <vector>

#include "analysis/cycles/cycle_summary.h"
#include "daemon/methods/durability_method.h"
#include "daemon/methods/motion_method.h"

namespace metabench::daemon {

// The parameters of a mechanism's durability run: the motion method's stroke parameters (speed_mm_s 5 here),
// the cycling parameters a spring's durability run has too (durabilityCyclingParams()), and stop_path_rms_mm,
// track_every, frames_per_cycle.
const std::vector<sim::ParamSpec>& mechanismDurabilityParams();

// Resolves the parameters, checks them as the motion method does (planMechanismStroke) and plans: go behind
// the rest position, tare, engage the handle at rest, then the cycles {drive the handle through the stroke,
// dwell, back to rest, dwell}, then leave. Only the cycles of track_every are tracked, at a capture rate that
// gives about frames_per_cycle frames per cycle. Throws MethodError.
Prepared prepareMechanismDurability(const SpecimenInfo& specimen, const sim::ParamValues& given,
                                    Bench& bench);

// What the mechanism cycle observer decides with (from the resolved method parameters).
struct MechanismCycleCriteria {
  double stop_path_rms_mm = 0;  // 0 = off
  double stop_drop_pct = 0;     // 0 = off
  int stop_consecutive = 3;
  int ref_cycles = 10;
  double max_duration_s = 0;  // 0 = none
  TrackPolicy track;          // which cycles have tracked markers
};

// The online per-cycle summary of a mechanism and the stop rule. Per cycle: the handle's peak |force| while
// driving (push and return), the energies of the work F·dd (analysis::CycleAccumulator), and on a tracked
// cycle the markers seen and the cycle's path error: its marker observations paired with the prediction at
// the handle travel the stage had (pairWithPrediction on the cycle's own travel trace), then one joint
// similarity alignment (comparePaths). Spring quantities (charge, trigger force, stroke, snapped) are left
// empty. Stop rule at the end of cycle c, in this order: `no_markers` (a tracked cycle without any of the
// specimen's markers), `path_error` (stop_path_rms_mm > 0 and the last stop_consecutive tracked cycles from
// cycle 1 on all above it; cycles not tracked neither count nor break the run of them), `force_drop` (as the
// spring's charge force, on the peak handle force: ReferenceDrop), `duration`.
//
// onSample() and onCycleEnd() run on the sampler thread, onTracks() on the capture thread in real time.
class MechanismCycleObserver final : public RunObserver {
 public:
  MechanismCycleObserver(MotionPrediction prediction, MechanismCycleCriteria criteria);
  void onSample(const SampleRecord& s) override;
  CycleEnd onCycleEnd(std::int32_t cycle, double t_s) override;
  nlohmann::json state() const override;
  void restore(const nlohmann::json& state) override;
  std::vector<ResultRow> results() const override;
  void onTracks(const TrackRecord* rows, std::size_t n) override;

  // The reference peak handle force (mean of cycles 1..ref_cycles); NaN until those are done.
  double reference() const { return drop_.reference(); }

 private:
  static constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  MotionPrediction p_;
  MechanismCycleCriteria c_;
  // The cycle in progress (sampler thread).
  std::int32_t cycle_ = -1;
  TravelTrace travel_;
  double force_max_n_ = kNaN;
  analysis::CycleAccumulator energy_{0.0};
  // Marker observations not yet summarised (written by the capture thread).
  mutable std::mutex mutex_;
  std::vector<MarkerObservation> seen_;
  // Across cycles (checkpointed).
  std::int32_t last_cycle_ = -1;
  ReferenceDrop drop_;
  int path_streak_ = 0;  // trailing tracked cycles (from cycle 1) above stop_path_rms_mm
  double last_force_n_ = kNaN;
  double last_path_rms_mm_ = kNaN;
  std::int32_t last_tracked_cycle_ = -1;  // the newest cycle with a path error
  // Cycle 0, compared with the prediction.
  double first_force_n_ = kNaN, first_rms_mm_ = kNaN, first_max_mm_ = kNaN, first_scale_ = kNaN;
  int first_markers_ = -1;
};

}  // namespace metabench::daemon
