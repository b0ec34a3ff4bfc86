// Spring curve features: local smoothing, hysteretic zero crossings, trapezoidal energies.
#include "analysis/spring/spring_features.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace metabench::analysis {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Robust noise estimate from third differences: for white noise s, Var(f[i+3] - 3 f[i+2] + 3 f[i+1] - f[i]) =
// 20 s², while a smooth curve sampled at step h contributes only about h³ |f'''|; the median ignores the few
// large values at kinks and snaps.
double estimateNoise(const std::vector<CurvePoint>& c) {
  if (c.size() < 8) return 0;
  std::vector<double> d3;
  d3.reserve(c.size());
  for (std::size_t i = 0; i + 3 < c.size(); ++i) {
    d3.push_back(std::abs(c[i + 3].f_n - 3 * c[i + 2].f_n + 3 * c[i + 1].f_n - c[i].f_n));
  }
  std::nth_element(d3.begin(), d3.begin() + d3.size() / 2, d3.end());
  return d3[d3.size() / 2] / 0.6745 / std::sqrt(20.0);
}

// Centred moving average over ±k samples (shrinking at the ends).
std::vector<double> smooth(const std::vector<CurvePoint>& c, int k) {
  std::vector<double> out(c.size());
  const int n = static_cast<int>(c.size());
  for (int i = 0; i < n; ++i) {
    const int lo = std::max(0, i - k), hi = std::min(n - 1, i + k);
    double sum = 0;
    for (int j = lo; j <= hi; ++j) sum += c[j].f_n;
    out[i] = sum / (hi - lo + 1);
  }
  return out;
}

struct Prepared {
  std::vector<double> f;  // smoothed force
  double band;            // hysteresis band for zero crossings (N)
  double noise;
};

Prepared prepare(const std::vector<CurvePoint>& c, double noise_hint) {
  Prepared p;
  p.noise = noise_hint >= 0 ? noise_hint : estimateNoise(c);
  double scale = 0;
  for (const auto& s : c) scale = std::max(scale, std::abs(s.f_n));
  const bool noisy = p.noise > 1e-5 * std::max(scale, 1e-12);
  // The window: ±k samples reduce the noise by √(2k+1); 10 samples on each side at most, and no more than
  // 1 % of the curve so that peaks and snaps keep their shape.
  const int k = noisy ? std::clamp(static_cast<int>(c.size() / 100), 1, 10) : 0;
  p.f = smooth(c, k);
  const double smoothed_noise = p.noise / std::sqrt(2.0 * k + 1);
  p.band = std::max(4 * smoothed_noise, 1e-9 * std::max(scale, 1.0));
  return p;
}

// Position where the smoothed force changes sign between samples lo and hi (hi > lo), by linear interpolation
// at the last sign change before hi.
double crossingBetween(const std::vector<CurvePoint>& c, const std::vector<double>& f, std::size_t lo,
                       std::size_t hi) {
  for (std::size_t i = hi; i > lo; --i) {
    const double a = f[i - 1], b = f[i];
    if ((a > 0) != (b > 0) || a == 0) {
      if (a == b) return c[i - 1].d_mm;
      const double t = a / (a - b);
      return c[i - 1].d_mm + t * (c[i].d_mm - c[i - 1].d_mm);
    }
  }
  return c[lo].d_mm;
}

// Index of the first sample at or after `from` whose smoothed force is beyond the band on the given side.
std::size_t firstBeyond(const std::vector<double>& f, std::size_t from, double band, bool positive) {
  for (std::size_t i = from; i < f.size(); ++i) {
    if (positive ? f[i] > band : f[i] < -band) return i;
  }
  return f.size();
}

// Work ∫ F dd over the part of the recorded curve between positions a and b (either order): trapezoids of the
// raw samples clipped to [a, b] by linear interpolation, each weighted with its signed step along the
// direction of travel (`direction` +1 for a push recorded with d increasing, −1 for a return), so that
// position jitter that steps back and forth cancels instead of adding area. With zero_ends the force at a and
// b is taken as 0 (they are interpolated zero crossings). A negative lobe gives a negative value.
double integrate(const std::vector<CurvePoint>& c, double a_mm, double b_mm, bool zero_ends,
                 double direction) {
  const double lo = std::min(a_mm, b_mm), hi = std::max(a_mm, b_mm);
  double sum = 0;
  for (std::size_t i = 1; i < c.size(); ++i) {
    const double d0 = c[i - 1].d_mm, f0 = c[i - 1].f_n, d1 = c[i].d_mm, f1 = c[i].f_n;
    if (d1 == d0) continue;
    const double a = std::clamp(d0, lo, hi), b = std::clamp(d1, lo, hi);
    if (a == b) continue;
    auto at = [&](double d) {
      if (zero_ends && (d == lo || d == hi)) return 0.0;
      return f0 + (f1 - f0) * (d - d0) / (d1 - d0);
    };
    sum += 0.5 * (at(a) + at(b)) * (b - a) * direction;
  }
  return sum;
}

// Work of the positive part of the force over a whole curve, along the direction of travel.
double positiveWork(const std::vector<CurvePoint>& c, double direction) {
  double sum = 0;
  for (std::size_t i = 1; i < c.size(); ++i) {
    sum += 0.5 * (std::max(0.0, c[i].f_n) + std::max(0.0, c[i - 1].f_n)) * (c[i].d_mm - c[i - 1].d_mm) *
           direction;
  }
  return sum;
}

}  // namespace

SpringAnalysis analyzeSpring(const std::vector<CurvePoint>& forward, const std::vector<CurvePoint>& back) {
  if (forward.size() < 3) throw std::invalid_argument("spring analysis needs at least 3 forward samples");
  SpringAnalysis out;
  SpringQuantities& q = out.quantities;
  SpringKeyPoints& kp = out.points;
  kp = {kNaN, kNaN, kNaN, kNaN, kNaN, kNaN, kNaN, kNaN};

  const Prepared pf = prepare(forward, -1);
  out.noise_n = pf.noise;
  const auto& f = pf.f;
  const double band = pf.band;

  // Forward: positive lobe (charge), down crossing (unstable), negative lobe, up crossing (stable).
  const std::size_t arm = firstBeyond(f, 0, band, true);
  if (arm == f.size()) {
    // Never pushed against anything: nothing to report.
    q.charge_force_n = 0;
    return out;
  }
  // Start: the last time the force was at or below zero before the lobe (contact), else the first sample.
  std::size_t start_idx = 0;
  for (std::size_t i = arm; i > 0; --i) {
    if (f[i - 1] <= 0) {
      start_idx = i - 1;
      break;
    }
  }
  kp.start_mm =
      start_idx == 0 && f[0] > 0 ? forward[0].d_mm : crossingBetween(forward, f, start_idx, start_idx + 1);
  const std::size_t down = firstBeyond(f, arm, band, false);
  const std::size_t up = down < f.size() ? firstBeyond(f, down, band, true) : f.size();
  q.bistable = down < f.size() && up < f.size();

  const std::size_t peak_end = q.bistable ? down : f.size();
  std::size_t peak_idx = arm;
  for (std::size_t i = arm; i < peak_end; ++i) {
    if (f[i] > f[peak_idx]) peak_idx = i;
  }
  q.charge_force_n = f[peak_idx];
  kp.charge_peak_mm = forward[peak_idx].d_mm;
  kp.charge_peak_n = f[peak_idx];

  if (!q.bistable) {
    // Work of the whole push (positive part) and what comes back (positive part).
    q.charge_energy_mj = positiveWork(forward, 1);
    q.output_energy_mj = positiveWork(back, -1);
    return out;
  }

  kp.unstable_mm = crossingBetween(forward, f, arm, down);
  kp.stable_mm = crossingBetween(forward, f, down, up);
  q.stroke_mm = kp.stable_mm - kp.start_mm;
  q.charge_energy_mj = integrate(forward, kp.start_mm, kp.unstable_mm, true, 1);

  // Return: from the tense side the force goes negative (the pull valley), comes back up at the unstable
  // point and then the spring pushes the gauge home (output).
  q.trigger_force_n = q.trigger_energy_mj = q.output_energy_mj = kNaN;
  if (back.size() < 3) return out;
  const Prepared pb = prepare(back, -1);
  const auto& fb = pb.f;
  const std::size_t neg = firstBeyond(fb, 0, pb.band, false);
  if (neg == fb.size()) return out;
  const std::size_t pos = firstBeyond(fb, neg, pb.band, true);
  // The negative lobe starts where the force last left zero before `neg` (or at the first sample).
  std::size_t lobe_start = 0;
  for (std::size_t i = neg; i > 0; --i) {
    if (fb[i - 1] >= 0) {
      lobe_start = i - 1;
      break;
    }
  }
  const double tense_mm =
      (lobe_start == 0 && fb[0] < 0) ? back[0].d_mm : crossingBetween(back, fb, lobe_start, lobe_start + 1);
  const std::size_t lobe_end = pos < fb.size() ? pos : fb.size() - 1;
  std::size_t valley_idx = neg;
  for (std::size_t i = neg; i <= lobe_end; ++i) {
    if (fb[i] < fb[valley_idx]) valley_idx = i;
  }
  q.trigger_force_n = -fb[valley_idx];
  kp.valley_mm = back[valley_idx].d_mm;
  kp.valley_n = fb[valley_idx];
  if (pos == fb.size()) return out;  // the return stopped inside the negative lobe
  kp.return_unstable_mm = crossingBetween(back, fb, neg, pos);
  q.trigger_energy_mj = -integrate(back, tense_mm, kp.return_unstable_mm, true, -1);
  // Output: the positive lobe from the unstable point to the end of the return (or to where it reaches zero).
  const std::size_t end = firstBeyond(fb, pos, pb.band, false);
  const double end_mm = end < fb.size() ? crossingBetween(back, fb, pos, end) : back.back().d_mm;
  q.output_energy_mj = integrate(back, kp.return_unstable_mm, end_mm, true, -1);
  return out;
}

SpringQuantities springQuantities(const std::vector<CurvePoint>& forward,
                                  const std::vector<CurvePoint>& back) {
  return analyzeSpring(forward, back).quantities;
}

namespace {
SpringPrediction finish(std::vector<CurvePoint> forward, std::vector<CurvePoint> back) {
  SpringPrediction p;
  p.forward = std::move(forward);
  p.back = std::move(back);
  SpringAnalysis a = analyzeSpring(p.forward, p.back);
  p.quantities = a.quantities;
  p.points = a.points;
  return p;
}
}  // namespace

SpringPrediction predictSpring(const sim::SpringModel& model, double travel_mm, int n_points) {
  if (n_points < 3) throw std::invalid_argument("predictSpring needs n_points >= 3");
  if (!(travel_mm > 0)) travel_mm = model.travelMm();
  auto [push, back_path] = sim::springStroke(model, travel_mm, n_points);
  std::vector<CurvePoint> forward, back;
  forward.reserve(push.size());
  back.reserve(back_path.size());
  for (auto [d, f] : push) forward.push_back({d, f});
  for (auto [d, f] : back_path) back.push_back({d, f});
  return finish(std::move(forward), std::move(back));
}

SpringPrediction virtualSpringTruth(const sim::VirtualSpring& specimen, double travel_mm, int n_points) {
  if (n_points < 3) throw std::invalid_argument("virtualSpringTruth needs n_points >= 3");
  if (!(travel_mm > 0)) travel_mm = specimen.trueModel().travelMm();
  auto [fw, bk] = specimen.quasiStaticStroke(travel_mm, n_points);
  std::vector<CurvePoint> forward, back;
  for (auto [d, f] : fw) forward.push_back({d, f});
  for (auto [d, f] : bk) back.push_back({d, f});
  return finish(std::move(forward), std::move(back));
}

}  // namespace metabench::analysis
