// Hinge fatigue of a virtual printed mechanism: each cell's hinges accumulate damage from the shear-angle
// range the handle's travel sweeps, lose stiffness with it and crack at the end of their life; a worn print
// lags its pin more (its hinges hold their pivots more loosely). See README.md ("Wear of the virtual
// mechanism").
#pragma once

#include <cstdint>
#include <future>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/slot.h"
#include "sim/mechanism/virtual_mechanism.h"
#include "sim/specimen_model.h"

namespace metabench::sim::mechanism {

// The fatigue law of a batch of prints ([world] mech_fatigue_* keys).
struct MechanismFatigue {
  // Full cycles to crack for the most flexed hinge of a full stroke (the reference amplitude); 0 = no
  // fatigue.
  double life_cycles = 50000;
  double exponent = 3;          // m: damage per cycle ∝ (angle range / reference)^m (1..20)
  double stiffness_loss = 0.3;  // λ: share of a hinge's stiffness lost as its damage reaches 1 (0..0.95)
  double compliance_mm_per_n = 0.2;  // c_w: the hinges' compliance that wear multiplies (>= 0)
  double scatter_pct = 20;           // standard deviation of ln(life) per hinge, in percent (0..100)
  // Each cell's life in cycles, index j * cols + i (void cells 0); empty: every cell life_cycles.
  std::vector<double> life;
};

// One print's hinge lives: life_cycles · exp(pct/100 · z) per non-void cell, z a standard normal truncated to
// ±3, drawn from (seed, specimen_id, cell index) alone, on a stream apart from the stiffness scatter. Throws
// MechanismError for values out of the ranges above.
MechanismFatigue scatterHingeLives(const MechanismFatigue& batch, const MechanismSpec& spec,
                                   std::uint64_t seed, std::int64_t specimen_id);

// The damage of every cell's hinges (Palmgren–Miner, counted per half-cycle of handle travel). A cell's shear
// angle γ_i(s) = α_i − π/2 over the handle coordinate s comes from one drive of the as-new print with every
// vertex tracked; a half-cycle from s0 to s1 adds 0.5 (Δγ_i / Δγ_ref)^m / N_i, where Δγ_i is the range of γ_i
// over [s0, s1] and Δγ_ref the largest range of any cell over the full stroke (so the most flexed hinge of a
// full stroke lasts N_i cycles). Cells whose angle does not change (rigid cells) never wear.
class HingeWear {
 public:
  static constexpr double kCrackedFactor = 0.03;  // stiffness share a cracked hinge keeps (its last ligament)

  HingeWear() = default;
  // `drive`: the as-printed mechanism driven over (at least) its stroke with spec.track = spec.vertices()
  // (that order); `stroke_mm`: the full stroke of the handle, which sets the reference amplitude;
  // `stiffness`: each cell's printed stiffness (file k_i times the print's scatter), for the weights. Throws
  // MechanismError.
  HingeWear(const MechanismSpec& spec, const SlotPrediction& drive, double stroke_mm,
            const std::vector<double>& stiffness, const MechanismFatigue& fatigue);

  void addHalfCycle(double s0_mm, double s1_mm);
  // `cycles` full cycles from rest to s_mm and back (a print that has already been cycled).
  void addCycles(double cycles, double s_mm);
  void reset();

  std::size_t cells() const { return damage_.size(); }
  bool wears(std::size_t cell) const { return weight_[cell] > 0; }
  double damage(std::size_t cell) const { return damage_[cell]; }
  double life(std::size_t cell) const { return life_[cell]; }
  // 1 − λ D below D = 1, kCrackedFactor from the crack on.
  double factor(std::size_t cell) const;
  bool cracked(std::size_t cell) const { return damage_[cell] >= 1; }
  int crackedCount() const;
  // φ: the hinges' remaining stiffness share, Σ w_i f_i / Σ w_i with w_i = k_i Δγ_i,full² (each cell's share
  // of the deformation energy of a full stroke); 1 when nothing wears.
  double share() const;
  // The range of γ_i (rad) over handle coordinates [min(s0, s1), max(s0, s1)].
  double angleRange(std::size_t cell, double s0_mm, double s1_mm) const;
  double referenceRad() const { return reference_rad_; }
  double exponent() const { return fatigue_.exponent; }

 private:
  MechanismFatigue fatigue_;
  std::vector<double> s_;                   // handle coordinates of the converged samples
  std::vector<std::vector<double>> gamma_;  // [cell][sample] shear angle (rad); empty for void cells
  std::vector<double> weight_, life_, damage_;
  double reference_rad_ = 0;
};

// A virtual printed mechanism that wears (a sim::SpecimenModel like VirtualMechanism, which it drives).
//
// Every force() follows the handle coordinate; a turning point counts once the handle has gone 1 % of the
// stroke back from it, and the finished half-cycle adds to the hinges' damage. The present wear shows through
// a VirtualMechanism built for it: the hinge factors times each hinge's wear factor, and the pin compliance
// plus c_w (1/φ − 1) (a hinge's compliance grows as its stiffness falls; the working hinges act in parallel).
// Its printed drive is re-solved only when φ has fallen by 0.05 since the tables in use were asked for, so a
// print re-solves at most 20 times however long it is cycled; the solve runs on a thread of its own while the
// handle travels, and its tables take over where the handle next turns at rest (waiting for the solve there
// if it is not done: in simulated time the run clock does not move meanwhile, so runs stay deterministic).
// force()/peekForce() only interpolate tables; no NLP is solved on the caller's thread during a run.
//
// Not thread-safe (SpecimenModel contract: the World serialises calls).
class WearingMechanism final : public SpecimenModel {
 public:
  static constexpr double kResolveStep = 0.05;  // fall of φ that re-solves the printed drive
  static constexpr int kAngleSamples = 41;      // samples of the drive the shear-angle tables come from
  static constexpr int kWornSamples = 61;       // samples of a re-solved printed drive

  // As VirtualMechanism, and the batch's fatigue with this print's hinge lives (scatterHingeLives). Solves
  // the nominal and the as-printed drive and the angle drive. Throws MechanismError as VirtualMechanism does,
  // and for a fatigue law out of range.
  WearingMechanism(const MechanismSpec& nominal, const SlotOptions& slot, const MechanismDeviation& deviation,
                   const MechanismFatigue& fatigue, int marker_id_base = 0, std::vector<int> marker_ids = {});
  ~WearingMechanism() override;  // waits for a solve in flight
  WearingMechanism(const WearingMechanism&) = delete;
  WearingMechanism& operator=(const WearingMechanism&) = delete;

  double force(double deflection_mm, double velocity_mm_s) override;
  double peekForce(double deflection_mm, double velocity_mm_s) const override;
  // A fresh print: no damage, the as-new tables (no solve).
  void reset() override;
  // The present print's truth (VirtualMechanism::truth of the worn tables, with hinge_factor_<i>_<j> and
  // hinge_compliance_mm_per_n as printed), plus fatigue_life_cycles, fatigue_exponent, hinge_life_<i>_<j>,
  // hinge_damage_<i>_<j> and hinge_wear_factor_<i>_<j> per cell that wears, hinges_cracked, hinge_share (φ),
  // wear_compliance_mm_per_n (c_w (1/φ − 1) of the tables in use) and wear_resolves.
  std::map<std::string, double> truth() const override;
  std::vector<SpecimenMarker> markers() const override;
  std::vector<SpecimenOccluder> occluders() const override;

  // The wear of `cycles` full cycles of the stage from rest to `travel_mm` of deflection and back (a resumed
  // run's print, which has been through them); re-solves at once (not during a run: at mount).
  void wearCycles(double cycles, double travel_mm);

  const HingeWear& wear() const { return wear_; }
  const VirtualMechanism& print() const { return *print_; }
  int resolves() const { return resolves_; }

 private:
  struct Reversals {
    int direction = 0;  // +1 away from rest, -1 towards it, 0 before the first move
    double turn_mm = 0, extreme_mm = 0;
  };
  MechanismDeviation wornDeviation(double share) const;
  void track(double s_mm);
  void launchIfMeaningful();
  void takePending();

  MechanismSpec spec_;
  SlotOptions slot_;
  MechanismDeviation deviation_;  // as printed (before wear)
  MechanismFatigue fatigue_;
  int marker_id_base_ = 0;
  std::vector<int> marker_ids_;
  std::shared_ptr<const VirtualMechanism> as_new_;
  std::shared_ptr<VirtualMechanism> print_;  // the tables in use
  double print_share_ = 1;                   // φ they were built for
  double asked_share_ = 1;                   // φ of the newest tables asked for (in use or in flight)
  HingeWear wear_;
  Reversals reversals_;
  double reversal_mm_ = 0;
  std::future<std::shared_ptr<VirtualMechanism>> pending_;
  double pending_share_ = 1;  // φ the solve in flight is for
  int resolves_ = 0;
  int resolve_failures_ = 0;
};

}  // namespace metabench::sim::mechanism
