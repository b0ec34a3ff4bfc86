// The calibrated slot drive (slot_calibration.h).
#include "sim/mechanism/slot_calibration.h"

#include <algorithm>
#include <cmath>

namespace metabench::sim::mechanism {

std::vector<ParamSpec> slotCalibrationParams() {
  return {
      {"hinge_stiffness_factor", 1, 0.2, 5,
       "as-printed / nominal hinge stiffness, every hinge (the handle force scales with it)"},
      {"scale_factor", 1, 0.9, 1.1, "as-printed / nominal cell size (the paths' size, the force's travel)"},
      {"compliance_mm_per_n", 0, 0, 2,
       "series compliance between the slot pin and the handle: the handle lags the stage by F c"},
      {"friction_n", 0, 0, 5, "pin friction along the stage axis, against the motion"},
  };
}

SlotCalibration slotCalibrationOf(const ParamValues& values) {
  const ParamValues v = resolveParams(slotCalibrationParams(), values);
  SlotCalibration c;
  c.hinge_stiffness_factor = v.at("hinge_stiffness_factor");
  c.scale_factor = v.at("scale_factor");
  c.compliance_mm_per_n = v.at("compliance_mm_per_n");
  c.friction_n = v.at("friction_n");
  return c;
}

SlotOptions calibrationTableOptions(const SlotOptions& slot, const SlotAxis& axis, double stroke_mm) {
  SlotOptions o = slot;
  o.return_stroke = false;
  o.direction = axis.direction;
  o.stroke_cells = stroke_mm * kCalibrationTableMargin / slot.cell_size_mm;
  return o;
}

CalibratedSlot::CalibratedSlot(const SlotPrediction& nominal, const SlotCalibration& calibration)
    : c_(calibration) {
  for (const auto& s : nominal.forward) {
    if (!s.converged) continue;
    if (!u_.empty() && s.s_mm <= u_.back()) continue;  // forward: s increasing
    u_.push_back(s.s_mm);
    f_.push_back(s.force_n);
    tracked_.push_back(s.tracked_mm);
  }
  if (u_.empty()) throw MechanismError("calibrated slot drive: the nominal drive has no converged sample");
}

std::size_t CalibratedSlot::segment(double u) const {
  if (u_.size() < 2 || u <= u_.front()) return 0;
  if (u >= u_.back()) return u_.size() - 2;
  return static_cast<std::size_t>(std::upper_bound(u_.begin(), u_.end(), u) - u_.begin()) - 1;
}

double CalibratedSlot::nominalForce(double u) const {
  if (u_.size() == 1 || u <= u_.front()) return f_.front();
  if (u >= u_.back()) return f_.back();
  const std::size_t k = segment(u);
  const double t = (u - u_[k]) / (u_[k + 1] - u_[k]);
  return f_[k] + t * (f_[k + 1] - f_[k]);
}

double CalibratedSlot::mechanismForce(double s) const {
  const double g = c_.scale_factor;
  return c_.hinge_stiffness_factor * nominalForce(s / g) / g;
}

double CalibratedSlot::handleAt(double d) const {
  if (!(d > 0)) return 0;
  const double c = c_.compliance_mm_per_n;
  if (c == 0) return d;
  const double g = c_.scale_factor, k = c_.hinge_stiffness_factor / g;
  // s + c F(s) = d with F piecewise linear in s (pieces between g u_k): bisect until the bracket lies in one
  // piece (or beyond the table, where F is constant), then the root is exact. Assumes 1 + c F' > 0.
  const auto [fmin, fmax] = std::minmax_element(f_.begin(), f_.end());
  double lo = d - c * k * *fmax, hi = d - c * k * *fmin;
  for (int it = 0; it < 200; ++it) {
    const double ulo = lo / g, uhi = hi / g;
    if (uhi <= u_.front()) return d - c * k * f_.front();
    if (ulo >= u_.back()) return d - c * k * f_.back();
    if (u_.size() >= 2 && ulo >= u_.front() && uhi <= u_.back() && segment(ulo) == segment(uhi)) {
      const std::size_t j = segment(ulo);
      // F(s) = k (f_j + slope (s / g - u_j))
      const double slope = (f_[j + 1] - f_[j]) / (u_[j + 1] - u_[j]);
      const double a = k * slope / g, b = k * (f_[j] - slope * u_[j]);
      return (d - c * b) / (1 + c * a);
    }
    const double mid = 0.5 * (lo + hi);
    (mid + c * mechanismForce(mid) - d > 0 ? hi : lo) = mid;
    if (hi - lo <= 1e-12 * std::max(1.0, std::abs(d))) break;
  }
  return 0.5 * (lo + hi);
}

double CalibratedSlot::gaugeForce(double d, int direction) const {
  if (!(d > 0)) return 0;
  const double friction = direction > 0 ? c_.friction_n : direction < 0 ? -c_.friction_n : 0.0;
  return mechanismForce(handleAt(d)) + friction;
}

std::vector<Eigen::Vector2d> CalibratedSlot::trackedAt(double d) const {
  const double g = c_.scale_factor;
  const double u = handleAt(d) / g;
  std::vector<Eigen::Vector2d> out;
  if (u_.size() == 1 || u <= u_.front()) {
    out = tracked_.front();
  } else if (u >= u_.back()) {
    out = tracked_.back();
  } else {
    const std::size_t k = segment(u);
    const double t = (u - u_[k]) / (u_[k + 1] - u_[k]);
    out.resize(tracked_[k].size());
    for (std::size_t m = 0; m < out.size(); ++m)
      out[m] = tracked_[k][m] + t * (tracked_[k + 1][m] - tracked_[k][m]);
  }
  for (auto& p : out) p *= g;
  return out;
}

}  // namespace metabench::sim::mechanism
