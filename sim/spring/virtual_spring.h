// A virtual bistable spring for the simulated bench: a spring model with hidden "as printed" parameters plus
// the losses a predictor leaves out (rate-independent hysteresis, a little viscous damping, fatigue).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "sim/specimen_model.h"
#include "sim/spring/spring_model.h"

namespace metabench::sim {

// How the printed part differs from its nominal parameters, and its losses.
struct SpringDeviation {
  double youngs_factor = 1.15;     // true E / nominal E (printed PLA comes out stiffer than the datasheet)
  double thickness_factor = 1.03;  // true thickness / nominal thickness (every thickness_mm key)
  // Hysteresis: force = F_el(d) + eta · s · |F_el(d)|, s in [−1, 1] relaxing towards sign(motion) over
  // width_mm of travel. On a push-and-return stroke the output energy is about (1 − eta)/(1 + eta) of the
  // charge energy (eta 0.15–0.20: 74–67 %).
  double hysteresis_eta = 0.18;
  double hysteresis_width_mm = 0.05;
  double viscous_n_s_per_mm = 0.002;  // force per stage speed
  // Fatigue (law in sim/spring/README.md): damage D grows by 0.5 (a / a_ref)^m / N_f per half-cycle of
  // amplitude a; the elastic force loses stiffness_loss · D, a set term D · s · k_ref · d removes the pull
  // lobe, and at D >= 1 the spring is cracked. The defaults: 20 % less charge force at about 0.63 N_f, no
  // snap from about 0.87 N_f, cracked at about 0.97 N_f (bit-cell defaults cycled through their snap).
  double fatigue_life_cycles = 20000;   // N_f >= 0: full cycles at a_ref to crack; 0 = no fatigue
  double fatigue_exponent = 3;          // m in (0, 50]
  double fatigue_stiffness_loss = 0.3;  // share of the elastic force lost at D = 1, in [0, 1)
  double fatigue_set = 0.005;           // s in [0, 10], in units of the reference slope k_ref
};

// A deterministic deviation drawn from `seed`: E factor 1.10–1.20, thickness factor 0.97–1.05, eta 0.16–0.20,
// hysteresis width 0.03–0.08 mm, viscous 0.001–0.004 N·s/mm.
SpringDeviation springDeviationFromSeed(std::uint64_t seed);

// One print of a batch: `batch` with its stiffness (youngs_factor) and geometry (thickness_factor) each
// multiplied by 1 + scatter_pct/100 · z, z a standard normal draw truncated to ±3, drawn independently for
// the two factors from (seed, specimen_id) alone (the same specimen always gets the same draw, on every
// platform). scatter_pct 0 returns `batch` unchanged. Throws ParamError for scatter_pct outside 0..10.
SpringDeviation scatterSpringDeviation(const SpringDeviation& batch, std::uint64_t seed,
                                       std::int64_t specimen_id, double scatter_pct);

// One print's fatigue life: `batch` with fatigue_life_cycles multiplied by exp(scatter_pct/100 · z), z a
// standard normal truncated to ±3 drawn from (seed, specimen_id) alone, independent of the draws of
// scatterSpringDeviation (lognormal around the batch's life as median; 20 % gives a spread of about 20 %).
// scatter_pct 0 or a batch without fatigue returns `batch` unchanged. Throws ParamError for scatter_pct
// outside 0..100.
SpringDeviation scatterFatigueLife(const SpringDeviation& batch, std::uint64_t seed, std::int64_t specimen_id,
                                   double scatter_pct);

// force(d, v) = F(d) + eta · s · |F(d)| + c · v with F = F_el(D) the as-printed model evaluated along the
// path (snaps followed with a SpringState) and changed by the fatigue damage D:
//   D < 1:  F = (1 − stiffness_loss · D) · F_el(d) + D · fatigue_set · k_ref · d
//   D >= 1: F = 0.03 · ((1 − stiffness_loss) · F_el(d) + fatigue_set · k_ref · d)   (cracked)
// k_ref = the undamaged charge peak force / its deflection; D grows only in force(), at motion reversals
// (see README.md). Deflections below 0 use the model's curve as well (the spring is latched to the gauge
// tip). Not thread-safe (SpecimenModel contract: the World serialises calls); on a mounted specimen read
// the damage through World::specimenTruth().
class VirtualSpring final : public SpecimenModel {
 public:
  // Force of a cracked spring relative to the curve it had at D = 1.
  static constexpr double kCrackedFraction = 0.03;
  // A reversal counts once the motion has gone this fraction of the reference amplitude the other way.
  static constexpr double kReversalFraction = 0.01;

  // Throws ParamError for an unknown model, bad nominal parameters or a deviation out of range (naming the
  // field).
  VirtualSpring(const std::string& model, const ParamValues& nominal, const SpringDeviation& deviation);

  // Also counts fatigue: at a motion reversal the finished half-cycle adds to the damage.
  double force(double deflection_mm, double velocity_mm_s) override;
  // Never changes state (no fatigue either).
  double peekForce(double deflection_mm, double velocity_mm_s) const override;
  // A freshly mounted print: hysteresis, branch and fatigue damage back to zero.
  void reset() override;
  // The as-printed parameters of the model (every key), plus youngs_factor, thickness_factor,
  // hysteresis_eta, hysteresis_width_mm, viscous_n_s_per_mm, fatigue_life_cycles (this print's, after
  // scatter), fatigue_exponent, fatigue_stiffness_loss, fatigue_set, fatigue_reference_mm (a_ref) and
  // fatigue_damage (the current D).
  std::map<std::string, double> truth() const override;

  // The fatigue damage D (0 = new, >= 1 = cracked).
  double damage() const { return damage_; }
  // Sets D (e.g. a print that has already done cycles; tests). Keeps the motion history. Throws ParamError
  // for D < 0 or not finite.
  void setDamage(double damage);
  // a_ref: the as-printed undamaged model's second stable state (zero crossing after the pull lobe), or
  // travelMm() for a spring that is not bistable.
  double fatigueReferenceMm() const { return reference_mm_; }
  // k_ref in N/mm: the undamaged charge peak force divided by its deflection.
  double fatigueReferenceSlopeNPerMm() const { return reference_slope_n_per_mm_; }

  const SpringModel& trueModel() const { return *model_; }
  const ParamValues& nominal() const { return nominal_; }
  const SpringDeviation& deviation() const { return deviation_; }

  // The noise-free quasi-static curve of a fresh copy of this specimen (state not touched) at its current
  // damage, which stays frozen along the stroke: push from 0 to travel_mm and return to 0, n_points samples
  // each way, zero velocity (no viscous part).
  // forward/back as (d_mm, f_n), back in the order travelled.
  std::pair<std::vector<std::pair<double, double>>, std::vector<std::pair<double, double>>> quasiStaticStroke(
      double travel_mm, int n_points) const;
  // The same along any path of deflections (in the order travelled, from a fresh copy at rest): the
  // quasi-static force at each, written to `force_n` (resized). The loss follows the path's own reversals.
  void quasiStaticForces(const std::vector<double>& path_mm, std::vector<double>& force_n) const;

 private:
  void findFatigueReferences(double travel_mm);
  struct Memory {
    SpringState spring;
    double hysteresis = 0;  // s
    double last_mm = 0;
  };
  // Turning points of the deflection for fatigue counting (force() only).
  struct Reversals {
    double turn_mm = 0;     // the last counted turning point (the mounted rest position at first)
    double extreme_mm = 0;  // the furthest deflection since, in the current direction
    int direction = 0;      // +1 loading, −1 unloading, 0 not yet moved
  };
  double evaluate(double deflection_mm, double velocity_mm_s, Memory& memory) const;
  void trackReversal(double deflection_mm);
  void addHalfCycle(double amplitude_mm);
  void applyDamage();

  std::string model_name_;
  ParamValues nominal_;
  SpringDeviation deviation_;
  std::unique_ptr<SpringModel> model_;
  Memory memory_;
  Reversals reversals_;
  double reference_mm_ = 0;              // a_ref
  double reference_slope_n_per_mm_ = 0;  // k_ref
  double reversal_mm_ = 0;               // kReversalFraction · a_ref
  double damage_ = 0;
  // F = elastic_scale_ · F_el(d) + set_n_per_mm_ · d, from the damage (recomputed only when it changes).
  double elastic_scale_ = 1;
  double set_n_per_mm_ = 0;
};

}  // namespace metabench::sim
