// The `durability` test method: a bistable spring snapped back and forth between the turning points its first
// (characterisation) cycle finds, or a mechanism's handle driven through its stroke and back
// (daemon/methods/mechanism_cycles.h), with per-cycle summaries computed online and stop criteria on them.
//
// A spring's cycle: push from the first stable state through the snap into the second (to the turning point),
// dwell, pull back through the snap to the first stable state (contact), dwell. Cycle 0 finds the turning
// point (the push stops once past the snap the force is back up to stop_force_n) and is checked against the
// model.
#pragma once

#include <limits>
#include <vector>

#include "analysis/cycles/cycle_summary.h"
#include "daemon/methods/method.h"
#include "daemon/methods/spring_method.h"

namespace metabench::daemon {

class DurabilityMethod final : public Method {
 public:
  std::string name() const override { return "durability"; }
  std::string summary() const override {
    return "bistable spring cycled through both snaps, or a mechanism through its stroke, until a stop "
           "criterion: per-cycle forces, energies and (mechanisms) path errors";
  }
  // Every parameter of both kinds of specimen (a spring's or a mechanism's run refuses the other's own).
  const std::vector<sim::ParamSpec>& params() const override;
  std::optional<double> paramWord(const std::string& name, const std::string& word) const override;
  Prepared prepare(const SpecimenInfo& specimen, const sim::ParamValues& given, Bench& bench) const override;
  void mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench,
             const ResumePoint* resume) const override;
  std::vector<ResultRow> analyse(const SpecimenInfo& specimen, const Prepared& prepared,
                                 const RunSamples& samples) const override;
  std::unique_ptr<RunObserver> observer(const SpecimenInfo& specimen,
                                        const Prepared& prepared) const override;
  bool resumable() const override { return true; }
};

// The parameters of cycling any specimen: cycles, dwell_s, stop_drop_pct, stop_consecutive, ref_cycles,
// max_duration_h, raw_every, raw_keep_last.
std::vector<sim::ParamSpec> durabilityCyclingParams();

// The force-drop rule of both kinds of durability run, on one force per cycle (a spring's charge force, a
// mechanism's peak handle force): the reference is the mean of cycles 1..ref_cycles; once it is known a cycle
// counts as low below (1 − drop_pct/100) × reference, cycles 1..ref_cycles judged then (the trailing run of
// low ones counts). add() takes cycles 1, 2, ... in order (cycle 0 is not added).
class ReferenceDrop {
 public:
  ReferenceDrop(int ref_cycles = 10, double drop_pct = 0) : ref_cycles_(ref_cycles), drop_pct_(drop_pct) {}
  void add(double force_n);
  // NaN until ref_cycles cycles are in.
  double reference() const { return reference_; }
  // The reference, or the mean of the cycles so far before it is known (NaN without any).
  double mean() const;
  double threshold() const { return (1 - drop_pct_ / 100) * reference_; }
  // Trailing cycles below the threshold.
  int consecutive() const { return consecutive_; }
  // Checkpoint keys ref_sum_n, ref_n, consecutive, reference_n (null until known), early_n (until known).
  void save(nlohmann::json& j) const;
  void load(const nlohmann::json& j);

 private:
  int ref_cycles_;
  double drop_pct_;
  double sum_ = 0;
  int n_ = 0;
  double reference_ = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> early_;  // the forces of cycles 1..ref_cycles, until the reference is known
  int consecutive_ = 0;
};

// What the durability observer decides with (from the resolved method parameters).
struct DurabilityCriteria {
  double stop_drop_pct = 0;  // 0 = off
  int stop_consecutive = 3;
  int ref_cycles = 10;
  bool stop_on_no_snap = true;
  double break_force_n = 0;
  double max_duration_s = 0;  // 0 = none
  double snap_band_n = 0;     // |force| beyond which a lobe counts (noise band)
  double predicted_turn_mm = 0;
  double turn_tolerance = 0.5;  // cycle 0's turning point may differ from the model by this fraction
};

// The online per-cycle summary and the stop rule (README "Durability"). Per cycle, from its samples:
// charge force = largest push force while pushing; trigger force = largest pull while returning (NaN without
// a pull beyond the band); stroke = the deflection where the push's force crosses zero upwards after the pull
// lobe (the second stable state); energy in / out = the positive / negative parts of the work F·dd done on
// the specimen over the cycle, hysteresis their difference; snapped = the push went below -band after its
// peak and the return went below -band and back above +band.
class DurabilityObserver final : public RunObserver {
 public:
  explicit DurabilityObserver(DurabilityCriteria criteria)
      : c_(criteria), cycle_acc_(criteria.snap_band_n), drop_(criteria.ref_cycles, criteria.stop_drop_pct) {}
  void onSample(const SampleRecord& s) override;
  CycleEnd onCycleEnd(std::int32_t cycle, double t_s) override;
  nlohmann::json state() const override;
  void restore(const nlohmann::json& state) override;
  std::vector<ResultRow> results() const override;

  // The reference charge force (mean of cycles 1..ref_cycles); NaN until those are done.
  double reference() const { return drop_.reference(); }

 private:
  DurabilityCriteria c_;
  // The cycle in progress.
  std::int32_t cycle_ = -1;
  analysis::CycleAccumulator cycle_acc_;
  // Across cycles (checkpointed).
  std::int32_t last_cycle_ = -1;
  double first_charge_ = 0, last_charge_ = 0;
  ReferenceDrop drop_;       // the charge force's reference and the trailing cycles below its threshold
  CycleRecord first_row_{};  // cycle 0 (compared with the prediction)
};

}  // namespace metabench::daemon
