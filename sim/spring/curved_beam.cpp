// Qiu, Lang & Slocum's curved beam (J. MEMS 13(2), 2004) from its modal energy; derivation in README.md.
#include <algorithm>
#include <cmath>

#include "sim/spring/spring_models.h"

namespace metabench::sim {

namespace {

constexpr double kPi2 = kPi * kPi;
constexpr double kPi4 = kPi2 * kPi2;

// Branch of mode i with buckling constant N_i: F_i = 2π⁴Δ + N_i² (π²/2)(1 − Δ).
double linearBranch(double n, double delta) {
  return 2 * kPi4 * delta + n * n * kPi2 / 2 * (1 - delta);
}

// Mode i has a real amplitude where 1 − (1 − Δ)² ≥ N_i² / (3 π² Q²).
std::pair<double, double> branchRange(double n, double q) {
  double threshold = n * n / (3 * kPi2 * q * q);
  if (threshold >= 1) return {1, 0};
  double half = std::sqrt(1 - threshold);
  return {1 - half, 1 + half};
}

}  // namespace

double CurvedBeamBranches::f1(double delta) const {
  return 2 * kPi4 * delta + 1.5 * q * q * kPi4 * delta * (1 - delta) * (2 - delta);
}
double CurvedBeamBranches::f2(double delta) const {
  return linearBranch(kCurvedBeamN2, delta);
}
double CurvedBeamBranches::f3(double delta) const {
  return linearBranch(4 * kPi, delta);
}
std::pair<double, double> CurvedBeamBranches::range2() const {
  return branchRange(kCurvedBeamN2, q);
}
std::pair<double, double> CurvedBeamBranches::range3() const {
  return branchRange(4 * kPi, q);
}

double CurvedBeamBranches::force(double delta, bool twin) const {
  auto [lo, hi] = twin ? range3() : range2();
  if (delta > lo && delta < hi) return twin ? f3(delta) : f2(delta);
  return f1(delta);
}

CurvedBeamModel::CurvedBeamModel(const ParamValues& params) : params_(params) {
  const double span = params.at("span_mm");
  apex_mm_ = params.at("apex_mm");
  const double t = params.at("thickness_mm");
  const double b = params.at("width_mm");
  const double e = params.at("youngs_modulus_mpa");  // N/mm²
  twin_ = params.at("twin") >= 0.5;
  const double inertia = b * t * t * t / 12;
  force_scale_n_ = e * inertia * apex_mm_ / (span * span * span);
  branches_.q = apex_mm_ / t;
}

double CurvedBeamModel::forceN(double d_mm, SpringState& /*state*/) const {
  // Path independent: every branch change is a continuous bifurcation, so no state is needed.
  return force_scale_n_ * branches_.force(d_mm / apex_mm_, twin_);
}

double CurvedBeamModel::travelMm() const {
  // Second stable zero of F1 at Δ = 3/2 + sqrt(1/4 − 4/(3Q²)) (Δ = 2 in the limit); stop a little past it,
  // where F1 climbs steeply (at Q = 6, Δ + 0.06 is about the charge peak again).
  double disc = 0.25 - 4.0 / (3 * branches_.q * branches_.q);
  double second = disc > 0 ? 1.5 + std::sqrt(disc) : 2.0;
  return apex_mm_ * (second + 0.06);
}

}  // namespace metabench::sim
