// The thesis's bit-cell spring as a reduced-order energy model: tilted arms as pseudo-rigid links on
// small-length flexural pivots (a von Mises truss) whose tips are held together by a pre-buckled curved
// bridge. See README.md.
#include <algorithm>
#include <cmath>

#include "sim/spring/spring_models.h"

namespace metabench::sim {

namespace {

constexpr double kPi2 = kPi * kPi;
constexpr double kPi4 = kPi2 * kPi2;
// Shallow-arch mode integrals over the bridge (ξ = x / Lb): second symmetric mode φ3 = (1 − cos 4πξ)/2.
constexpr double kG3 = 2 * kPi2;   // ∫ φ3'² dξ
constexpr double kB3 = 32 * kPi4;  // ∫ φ3''² dξ

}  // namespace

BitCellModel::BitCellModel(const ParamValues& params) : params_(params) {
  const double alpha = params.at("arm_angle_deg") * kPi / 180;
  const double w = params.at("wall_distance_mm");
  const double t = params.at("thickness_mm");
  const double b = params.at("width_mm");
  const double e = params.at("youngs_modulus_mpa");
  g_.alpha_rad = alpha;
  g_.wall_distance_mm = w;
  g_.bridge_length_mm = params.at("bridge_length_ratio") * w;
  g_.bridge_apex_mm = params.at("bridge_buckle_ratio") * g_.bridge_length_mm;
  g_.bridge_thickness_mm = params.at("bridge_thickness_factor") * t;
  g_.arm_length_mm = (w - g_.bridge_length_mm) / 2 / std::cos(alpha);
  g_.link_mm = g_.arm_length_mm;
  // A small-length flexural pivot of length lp and the spring thickness: K = E I / lp (Howell 2001, 5.2).
  g_.pivot_n_mm_per_rad = e * b * t * t * t / 12 / params.at("pivot_length_mm");
  const double tb = g_.bridge_thickness_mm;
  g_.bridge_ei_n_mm2 = e * b * tb * tb * tb / 12;
  g_.bridge_ea_n = e * b * tb;
}

double BitCellModel::armAngle(double d_mm) const {
  const double sq = std::clamp(std::sin(g_.alpha_rad) - d_mm / g_.link_mm, -1.0, 1.0);
  return std::asin(sq);
}

double BitCellModel::chordShorteningMm(double q_rad) const {
  return 2 * g_.link_mm * (std::cos(q_rad) - std::cos(g_.alpha_rad));
}

double BitCellModel::bridgeEnergy(double u, double* axial_n, double* mode3_sq) const {
  const double h = g_.bridge_apex_mm, lb = g_.bridge_length_mm;
  const double kb = g_.bridge_ei_n_mm2 * h * h / (lb * lb * lb);
  const double ka = g_.bridge_ea_n / lb;
  const double c = 0.5 * h * h / lb * kG3;
  // The arch keeps its printed first-mode shape (held at its crown by the pusher and the twin spring). Chord
  // shortening u is taken by axial compression and, past the second-mode buckling load, by the second
  // symmetric mode of squared amplitude s: the energy is a convex quadratic in s >= 0.
  const double s = std::max(0.0, u / c - 0.5 * kb * kB3 / (ka * c * c));
  const double strain = u - c * s;  // axial shortening of the bridge fibre (mm); negative = stretched
  if (axial_n) *axial_n = ka * strain;
  if (mode3_sq) *mode3_sq = s;
  return 0.5 * kb * kB3 * s + 0.5 * ka * strain * strain;
}

double BitCellModel::bridgeBucklingLoadN() const {
  const double lb = g_.bridge_length_mm;
  return 16 * kPi2 * g_.bridge_ei_n_mm2 / (lb * lb);
}

double BitCellModel::energy(double d_mm, double* force_n) const {
  const double lr = g_.link_mm, alpha = g_.alpha_rad;
  const double q = armAngle(d_mm);
  double axial = 0;
  const double bridge = bridgeEnergy(chordShorteningMm(q), &axial);
  const double k = g_.pivot_n_mm_per_rad;
  if (force_n) {
    // dU/dd = (dU/dq) / (dd/dq) with dd/dq = −lr cos q; s is at its minimum (envelope theorem).
    const double du_dq = 4 * k * (q - alpha) + axial * (-2 * lr * std::sin(q));
    *force_n = du_dq / (-lr * std::cos(q));
  }
  // Four pivots (wall and bridge end of each arm), each turned by α − q.
  return 2 * k * (q - alpha) * (q - alpha) + bridge;
}

double BitCellModel::forceN(double d_mm, SpringState& state) const {
  // The arm angle follows the displacement one to one and the bridge's mode is a closed-form minimum, so the
  // displacement-controlled curve is single-valued; the state records the arm angle and mode-3 amplitude.
  // Beyond the arms' reach (|q| near 90°, where the link model ends) the force continues linearly with the
  // stiffness at the limit, so a stage that overshoots gets a large, finite reaction.
  const double lo = limitMm(false), hi = limitMm(true);
  const double d = std::clamp(d_mm, lo, hi);
  const double q = armAngle(d);
  double s = 0;
  bridgeEnergy(chordShorteningMm(q), nullptr, &s);
  state.q = {q, std::sqrt(s)};
  double force = 0;
  energy(d, &force);
  if (d_mm != d) {
    const double step = 1e-4 * g_.link_mm;
    double inner = 0;
    energy(d_mm > d ? d - step : d + step, &inner);
    const double slope = std::max(std::abs(force - inner) / step, 0.0);
    force += slope * (d_mm - d);
  }
  return force;
}

double BitCellModel::limitMm(bool far_side) const {
  // Arm angle limited to ±80° from the line between the walls.
  constexpr double kLimit = 80 * kPi / 180;
  return g_.link_mm * (std::sin(g_.alpha_rad) - std::sin(far_side ? -kLimit : kLimit));
}

double BitCellModel::travelMm() const {
  // The arms' mirror position plus 10 %: the second stable state, if any, lies before it.
  return 1.1 * 2 * g_.link_mm * std::sin(g_.alpha_rad);
}

}  // namespace metabench::sim
