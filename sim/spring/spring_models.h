// The concrete spring models behind makeSpringModel(): Qiu's curved beam and the thesis's bit-cell spring.
#pragma once

#include "sim/spring/spring_model.h"

namespace metabench::sim {

// Branch of a curved beam under central displacement control, in Qiu's normalised units
// (Δ = d / h, F = f l³ / (E I h), Q = h / t).
struct CurvedBeamBranches {
  double q;  // Q = apex / thickness
  // First-mode branch F1 (symmetric, no higher mode).
  double f1(double delta) const;
  // Second-mode (antisymmetric) branch F2 and third-mode (second symmetric) branch F3: straight lines.
  double f2(double delta) const;
  double f3(double delta) const;
  // The Δ interval over which the branch of mode 2 or 3 exists (a real amplitude of that mode); empty
  // (lo > hi) when it never exists.
  std::pair<double, double> range2() const;
  std::pair<double, double> range3() const;
  // The displacement-controlled curve: twin beams (mode 2 suppressed) follow F1, F3, F1; a single beam
  // follows F1, F2, F1 (the lowest-energy branch available at each Δ).
  double force(double delta, bool twin) const;
};

// Mode constants (derivation in sim/spring/README.md).
inline constexpr double kPi = 3.14159265358979323846;
// Clamped-clamped buckling modes: N1 = 2π (symmetric), N2 = 8.9868 (antisymmetric, tan(N/2) = N/2),
// N3 = 4π (second symmetric).
inline constexpr double kCurvedBeamN2 = 8.986818916;

class CurvedBeamModel final : public SpringModel {
 public:
  explicit CurvedBeamModel(const ParamValues& params);  // resolved params
  std::string name() const override { return "curved-beam"; }
  double forceN(double d_mm, SpringState& state) const override;
  double travelMm() const override;
  const ParamValues& params() const override { return params_; }
  // E I h / l³ in N: the force unit of the normalised curve.
  double forceScaleN() const { return force_scale_n_; }
  const CurvedBeamBranches& branches() const { return branches_; }

 private:
  ParamValues params_;
  double apex_mm_;
  bool twin_;
  double force_scale_n_;
  CurvedBeamBranches branches_;
};

// Geometry and stiffness of a bit-cell spring, derived from its parameters (see README.md).
struct BitCellGeometry {
  double alpha_rad;  // arm angle
  double wall_distance_mm;
  double bridge_length_mm;  // Lb
  double bridge_apex_mm;    // h: buckle of the bridge
  double bridge_thickness_mm;
  double arm_length_mm;       // full arm length, wall to bridge end
  double link_mm;             // pseudo-rigid link between the two pivots
  double pivot_n_mm_per_rad;  // stiffness of each of the four flexural pivots
  double bridge_ei_n_mm2;     // E I of the bridge
  double bridge_ea_n;         // E A of the bridge
};

class BitCellModel final : public SpringModel {
 public:
  explicit BitCellModel(const ParamValues& params);  // resolved params
  std::string name() const override { return "bit-cell"; }
  double forceN(double d_mm, SpringState& state) const override;
  double travelMm() const override;
  const ParamValues& params() const override { return params_; }
  const BitCellGeometry& geometry() const { return g_; }

  // Arm angle (rad) at centre displacement d: the arm tips move with the centre (|d| within travel).
  double armAngle(double d_mm) const;
  // Shortening of the bridge chord (mm) at arm angle q.
  double chordShorteningMm(double q_rad) const;
  // Bridge energy (mJ) at chord shortening u with its second symmetric mode minimised; optionally the axial
  // force (N, compression > 0) and the squared mode-3 amplitude.
  double bridgeEnergy(double u_mm, double* axial_n = nullptr, double* mode3_sq = nullptr) const;
  // The bridge's second-mode buckling load 16 π² E I / Lb² (N): the plateau of its axial force.
  double bridgeBucklingLoadN() const;
  // The displacement range the link model covers (arm angle within ±80°): the lower (far_side false) or upper
  // end in mm. forceN() extends the curve linearly outside it.
  double limitMm(bool far_side) const;
  // Total energy (mJ) at d, and the force dU/dd (N).
  double energy(double d_mm, double* force_n = nullptr) const;

 private:
  ParamValues params_;
  BitCellGeometry g_;
};

}  // namespace metabench::sim
