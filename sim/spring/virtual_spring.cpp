// The virtual bistable spring: as-printed parameters, hysteresis, damping and fatigue on top of a spring
// model.
#include "sim/spring/virtual_spring.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "sim/seeded_random.h"

namespace metabench::sim {

SpringDeviation springDeviationFromSeed(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  auto uniform = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  SpringDeviation d;
  d.youngs_factor = uniform(1.10, 1.20);
  d.thickness_factor = uniform(0.97, 1.05);
  d.hysteresis_eta = uniform(0.16, 0.20);
  d.hysteresis_width_mm = uniform(0.03, 0.08);
  d.viscous_n_s_per_mm = uniform(0.001, 0.004);
  return d;
}

SpringDeviation scatterSpringDeviation(const SpringDeviation& batch, std::uint64_t seed,
                                       std::int64_t specimen_id, double scatter_pct) {
  if (!(scatter_pct >= 0 && scatter_pct <= 10))
    throw ParamError("specimen scatter must be 0..10 %, got " + std::to_string(scatter_pct));
  if (scatter_pct == 0) return batch;
  std::uint64_t state = seed;
  state = splitMix64(state) ^ static_cast<std::uint64_t>(specimen_id);
  splitMix64(state);
  // Box-Muller: two independent standard normals, truncated to ±3 so a draw never leaves the model's range.
  const double r = std::sqrt(-2.0 * std::log(unitOpen(state)));
  const double phi = 2.0 * M_PI * unitOpen(state);
  const double z_youngs = std::clamp(r * std::cos(phi), -3.0, 3.0);
  const double z_thickness = std::clamp(r * std::sin(phi), -3.0, 3.0);
  SpringDeviation d = batch;
  d.youngs_factor *= 1.0 + scatter_pct / 100.0 * z_youngs;
  d.thickness_factor *= 1.0 + scatter_pct / 100.0 * z_thickness;
  return d;
}

SpringDeviation scatterFatigueLife(const SpringDeviation& batch, std::uint64_t seed, std::int64_t specimen_id,
                                   double scatter_pct) {
  if (!(scatter_pct >= 0 && scatter_pct <= 100))
    throw ParamError("fatigue scatter must be 0..100 %, got " + std::to_string(scatter_pct));
  if (scatter_pct == 0 || batch.fatigue_life_cycles == 0) return batch;
  // A stream of its own (the seed mixed with a fixed tag), so adding it left the stiffness and geometry
  // draws of every specimen as they were.
  std::uint64_t state = seed ^ 0x6661746967756521ULL;
  state = splitMix64(state) ^ static_cast<std::uint64_t>(specimen_id);
  splitMix64(state);
  const double r = std::sqrt(-2.0 * std::log(unitOpen(state)));
  const double z = std::clamp(r * std::cos(2.0 * M_PI * unitOpen(state)), -3.0, 3.0);
  SpringDeviation d = batch;
  d.fatigue_life_cycles *= std::exp(scatter_pct / 100.0 * z);
  return d;
}

namespace {

void require(bool ok, const std::string& message) {
  if (!ok) throw ParamError("spring deviation: " + message);
}

std::string str(double v) {
  return std::to_string(v);
}

}  // namespace

VirtualSpring::VirtualSpring(const std::string& model, const ParamValues& nominal,
                             const SpringDeviation& deviation)
    : model_name_(model), deviation_(deviation) {
  nominal_ = resolveParams(springParamSpecs(model), nominal);
  if (!(deviation.youngs_factor > 0) || !(deviation.thickness_factor > 0) || deviation.hysteresis_eta < 0 ||
      deviation.hysteresis_eta >= 1 || !(deviation.hysteresis_width_mm > 0) ||
      deviation.viscous_n_s_per_mm < 0) {
    throw ParamError("spring deviation out of range (factors > 0, 0 <= eta < 1, width > 0, viscous >= 0)");
  }
  require(
      deviation.fatigue_life_cycles >= 0 && std::isfinite(deviation.fatigue_life_cycles),
      "fatigue_life_cycles must be >= 0 cycles (0 = no fatigue), got " + str(deviation.fatigue_life_cycles));
  require(deviation.fatigue_exponent > 0 && deviation.fatigue_exponent <= 50,
          "fatigue_exponent must be in (0, 50], got " + str(deviation.fatigue_exponent));
  require(deviation.fatigue_stiffness_loss >= 0 && deviation.fatigue_stiffness_loss < 1,
          "fatigue_stiffness_loss must be in [0, 1), got " + str(deviation.fatigue_stiffness_loss));
  require(deviation.fatigue_set >= 0 && deviation.fatigue_set <= 10,
          "fatigue_set must be in [0, 10], got " + str(deviation.fatigue_set));
  ParamValues printed = nominal_;
  printed["youngs_modulus_mpa"] *= deviation.youngs_factor;
  printed["thickness_mm"] *= deviation.thickness_factor;
  // Throws ParamError (naming the key) if a deviation pushes a value out of the model's range.
  model_ = makeSpringModel(model, printed);

  // Without fatigue (a predictor) there is nothing to refer damage to, and construction stays cheap.
  const double travel_mm = model_->travelMm();
  reference_mm_ = travel_mm;
  reference_slope_n_per_mm_ = 0;
  if (deviation.fatigue_life_cycles > 0) findFatigueReferences(travel_mm);
  reversal_mm_ = kReversalFraction * reference_mm_;
  reset();
}

void VirtualSpring::findFatigueReferences(double travel_mm) {
  // From the undamaged elastic curve along a push to travel_mm: the charge peak (k_ref = its force / its
  // deflection) and the second stable state (a_ref), where the force comes back up through zero after the
  // pull lobe.
  constexpr int kScan = 4000;
  SpringState state;
  double peak_n = 0, peak_mm = 0, prev_n = model_->forceN(0, state), stable_mm = 0;
  bool pulled = false;
  for (int i = 1; i <= kScan; ++i) {
    const double d = travel_mm * i / kScan;
    const double f = model_->forceN(d, state);
    if (!pulled && f > peak_n) {
      peak_n = f;
      peak_mm = d;
    }
    pulled = pulled || f < 0;
    if (pulled && f >= 0) {
      stable_mm = d - travel_mm / kScan * f / (f - prev_n);
      break;
    }
    prev_n = f;
  }
  reference_mm_ = stable_mm > 0 ? stable_mm : travel_mm;
  reference_slope_n_per_mm_ = peak_mm > 0 ? peak_n / peak_mm : 0;
}

void VirtualSpring::applyDamage() {
  const double loss = deviation_.fatigue_stiffness_loss;
  const double set = deviation_.fatigue_set * reference_slope_n_per_mm_;
  if (damage_ < 1) {
    elastic_scale_ = 1 - loss * damage_;
    set_n_per_mm_ = damage_ * set;
  } else {
    elastic_scale_ = kCrackedFraction * (1 - loss);
    set_n_per_mm_ = kCrackedFraction * set;
  }
}

void VirtualSpring::setDamage(double damage) {
  if (!(damage >= 0) || !std::isfinite(damage))
    throw ParamError("fatigue damage must be >= 0, got " + str(damage));
  damage_ = damage;
  applyDamage();
}

void VirtualSpring::addHalfCycle(double amplitude_mm) {
  damage_ += 0.5 * std::pow(amplitude_mm / reference_mm_, deviation_.fatigue_exponent) /
             deviation_.fatigue_life_cycles;
  applyDamage();
}

void VirtualSpring::trackReversal(double d) {
  // A turning point counts once the motion has gone reversal_mm_ back from it, so the sub-micrometre wiggles
  // of a stop or a settling load frame never count as cycles. Loading and unloading need one comparison per
  // call; pow() runs only at a counted reversal.
  Reversals& r = reversals_;
  if (r.direction > 0) {
    if (d > r.extreme_mm) {
      r.extreme_mm = d;
    } else if (r.extreme_mm - d >= reversal_mm_) {
      addHalfCycle(r.extreme_mm - r.turn_mm);
      r.turn_mm = r.extreme_mm;
      r.extreme_mm = d;
      r.direction = -1;
    }
  } else if (r.direction < 0) {
    if (d < r.extreme_mm) {
      r.extreme_mm = d;
    } else if (d - r.extreme_mm >= reversal_mm_) {
      addHalfCycle(r.turn_mm - r.extreme_mm);
      r.turn_mm = r.extreme_mm;
      r.extreme_mm = d;
      r.direction = 1;
    }
  } else if (std::abs(d - r.turn_mm) >= reversal_mm_) {
    r.direction = d > r.turn_mm ? 1 : -1;
    r.extreme_mm = d;
  }
}

double VirtualSpring::evaluate(double d, double v, Memory& m) const {
  // Undamaged (scale 1, set 0) this is the model's force exactly.
  const double elastic = elastic_scale_ * model_->forceN(d, m.spring) + set_n_per_mm_ * d;
  // The hysteretic state relaxes exponentially towards the direction of motion with travel.
  const double step = d - m.last_mm;
  if (step != 0) {
    const double target = step > 0 ? 1.0 : -1.0;
    m.hysteresis =
        target + (m.hysteresis - target) * std::exp(-std::abs(step) / deviation_.hysteresis_width_mm);
  }
  m.last_mm = d;
  return elastic + deviation_.hysteresis_eta * m.hysteresis * std::abs(elastic) +
         deviation_.viscous_n_s_per_mm * v;
}

double VirtualSpring::force(double deflection_mm, double velocity_mm_s) {
  if (deviation_.fatigue_life_cycles > 0) trackReversal(deflection_mm);
  return evaluate(deflection_mm, velocity_mm_s, memory_);
}

double VirtualSpring::peekForce(double deflection_mm, double velocity_mm_s) const {
  Memory copy = memory_;
  return evaluate(deflection_mm, velocity_mm_s, copy);
}

void VirtualSpring::reset() {
  memory_ = Memory{};
  reversals_ = Reversals{};
  damage_ = 0;
  applyDamage();
}

std::map<std::string, double> VirtualSpring::truth() const {
  std::map<std::string, double> out(model_->params().begin(), model_->params().end());
  out["youngs_factor"] = deviation_.youngs_factor;
  out["thickness_factor"] = deviation_.thickness_factor;
  out["hysteresis_eta"] = deviation_.hysteresis_eta;
  out["hysteresis_width_mm"] = deviation_.hysteresis_width_mm;
  out["viscous_n_s_per_mm"] = deviation_.viscous_n_s_per_mm;
  out["fatigue_life_cycles"] = deviation_.fatigue_life_cycles;
  out["fatigue_exponent"] = deviation_.fatigue_exponent;
  out["fatigue_stiffness_loss"] = deviation_.fatigue_stiffness_loss;
  out["fatigue_set"] = deviation_.fatigue_set;
  out["fatigue_reference_mm"] = reference_mm_;
  out["fatigue_damage"] = damage_;
  return out;
}

std::pair<std::vector<std::pair<double, double>>, std::vector<std::pair<double, double>>>
VirtualSpring::quasiStaticStroke(double travel_mm, int n_points) const {
  if (n_points < 2 || !(travel_mm > 0))
    throw ParamError("quasi-static stroke needs travel_mm > 0 and n_points >= 2");
  Memory m;
  std::vector<std::pair<double, double>> forward, back;
  forward.reserve(n_points);
  back.reserve(n_points);
  for (int i = 0; i < n_points; ++i) {
    const double d = travel_mm * i / (n_points - 1);
    forward.emplace_back(d, evaluate(d, 0, m));
  }
  for (int i = n_points - 1; i >= 0; --i) {
    const double d = travel_mm * i / (n_points - 1);
    back.emplace_back(d, evaluate(d, 0, m));
  }
  return {forward, back};
}

void VirtualSpring::quasiStaticForces(const std::vector<double>& path_mm,
                                      std::vector<double>& force_n) const {
  Memory m;
  force_n.resize(path_mm.size());
  for (std::size_t i = 0; i < path_mm.size(); ++i) force_n[i] = evaluate(path_mm[i], 0, m);
}

}  // namespace metabench::sim
