// A virtual bistable spring for the simulated bench: a spring model with hidden "as printed" parameters plus
// the losses a predictor leaves out (rate-independent hysteresis, a little viscous damping).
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

// force(d, v) = F_el(d) + eta · s · |F_el(d)| + c · v with F_el the as-printed model evaluated along the path
// (snaps followed with a SpringState). Deflections below 0 use the model's curve as well (the spring is
// latched to the gauge tip). Not thread-safe (SpecimenModel contract: the World serialises calls).
class VirtualSpring final : public SpecimenModel {
 public:
  // Throws ParamError for an unknown model or bad nominal parameters.
  VirtualSpring(const std::string& model, const ParamValues& nominal, const SpringDeviation& deviation);

  double force(double deflection_mm, double velocity_mm_s) override;
  double peekForce(double deflection_mm, double velocity_mm_s) const override;
  void reset() override;
  // The as-printed parameters of the model (every key), plus youngs_factor, thickness_factor,
  // hysteresis_eta, hysteresis_width_mm, viscous_n_s_per_mm.
  std::map<std::string, double> truth() const override;

  const SpringModel& trueModel() const { return *model_; }
  const ParamValues& nominal() const { return nominal_; }
  const SpringDeviation& deviation() const { return deviation_; }

  // The noise-free quasi-static curve of a fresh copy of this specimen (state not touched): push from 0 to
  // travel_mm and return to 0, n_points samples each way, zero velocity (no viscous part).
  // forward/back as (d_mm, f_n), back in the order travelled.
  std::pair<std::vector<std::pair<double, double>>, std::vector<std::pair<double, double>>> quasiStaticStroke(
      double travel_mm, int n_points) const;

 private:
  struct Memory {
    SpringState spring;
    double hysteresis = 0;  // s
    double last_mm = 0;
  };
  double evaluate(double deflection_mm, double velocity_mm_s, Memory& memory) const;

  std::string model_name_;
  ParamValues nominal_;
  SpringDeviation deviation_;
  std::unique_ptr<SpringModel> model_;
  Memory memory_;
};

}  // namespace metabench::sim
