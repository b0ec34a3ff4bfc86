// The `durability` test method: a bistable spring snapped back and forth between the turning points its first
// (characterisation) cycle finds, with per-cycle summaries computed online and stop criteria on them.
//
// One cycle: push from the first stable state through the snap into the second (to the turning point), dwell,
// pull back through the snap to the first stable state (contact), dwell. Cycle 0 finds the turning point (the
// push stops once past the snap the force is back up to stop_force_n) and is checked against the model.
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
    return "bistable spring cycled through both snaps until a stop criterion: per-cycle forces and energies";
  }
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
  explicit DurabilityObserver(DurabilityCriteria criteria) : c_(criteria), cycle_acc_(criteria.snap_band_n) {}
  void onSample(const SampleRecord& s) override;
  CycleEnd onCycleEnd(std::int32_t cycle, double t_s) override;
  nlohmann::json state() const override;
  void restore(const nlohmann::json& state) override;
  std::vector<ResultRow> results() const override;

  // The reference charge force (mean of cycles 1..ref_cycles); NaN until those are done.
  double reference() const { return reference_; }

 private:
  DurabilityCriteria c_;
  // The cycle in progress.
  std::int32_t cycle_ = -1;
  analysis::CycleAccumulator cycle_acc_;
  // Across cycles (checkpointed).
  std::int32_t last_cycle_ = -1;
  double first_charge_ = 0, last_charge_ = 0;
  double ref_sum_ = 0;
  int ref_n_ = 0;
  double reference_ = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> early_;  // charge forces of cycles 1..ref_cycles, until the reference is known
  int consecutive_ = 0;        // trailing cycles below the threshold
  CycleRecord first_row_{};    // cycle 0 (compared with the prediction)
};

}  // namespace metabench::daemon
