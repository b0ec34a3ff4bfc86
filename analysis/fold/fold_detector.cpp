// Online fold-event detection: spike filter, noise estimate, fast-fall test, sustain, re-arm (README.md).
#include "analysis/fold/fold_detector.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace metabench::analysis {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::size_t kNoiseWindow = 512;  // |second differences| the noise median is taken over
constexpr long kNoiseMinSamples = 16;      // before this many, no fold can be detected
constexpr long kNoiseRecomputeEvery = 16;  // the median is refreshed every this many new differences
// 1.4826 turns a median absolute value into a Gaussian sd; a second difference of white noise has sd √6 σ.
const double kNoiseScale = 1.4826 / std::sqrt(6.0);
constexpr long kMinFallSamples = 3;  // the fall may always take this many samples, whatever max_drop_s
constexpr std::size_t kPrefoldCapacity = 4096;
constexpr double kStiffnessLow = 0.2, kStiffnessHigh = 0.8;  // band of the fold force for the slope
constexpr std::size_t kStiffnessMinPoints = 5;
constexpr double kTimeEpsilonS = 1e-9;  // sample times are sums of floating-point steps

double median3(double a, double b, double c) {
  return std::max(std::min(a, b), std::min(std::max(a, b), c));
}

void requireNonNegative(const char* field, double v) {
  if (!std::isfinite(v) || v < 0) {
    throw std::invalid_argument(std::string("FoldDetectorSettings.") + field +
                                " must be finite and >= 0 (got " + std::to_string(v) + ")");
  }
}

}  // namespace

FoldDetector::FoldDetector(FoldDetectorSettings s) : s_(s) {
  requireNonNegative("min_drop_n", s_.min_drop_n);
  requireNonNegative("drop_noise_factor", s_.drop_noise_factor);
  requireNonNegative("drop_peak_fraction", s_.drop_peak_fraction);
  requireNonNegative("min_drop_floor_n", s_.min_drop_floor_n);
  requireNonNegative("max_drop_s", s_.max_drop_s);
  requireNonNegative("sustain_s", s_.sustain_s);
  requireNonNegative("rearm_rise_n", s_.rearm_rise_n);
  requireNonNegative("spike_noise_factor", s_.spike_noise_factor);
  if (s_.sustain_samples < 1) {
    throw std::invalid_argument("FoldDetectorSettings.sustain_samples must be >= 1 (got " +
                                std::to_string(s_.sustain_samples) + ")");
  }
  noise_ring_.resize(kNoiseWindow);
  noise_scratch_.resize(kNoiseWindow);
  window_.resize(64);
  prefold_.reserve(kPrefoldCapacity);
}

std::optional<DetectedFold> FoldDetector::add(double t_s, double position_mm, double force_n) {
  if (!std::isfinite(t_s) || !std::isfinite(position_mm) || !std::isfinite(force_n)) return std::nullopt;
  for (int i = 0; i < 2; ++i) {
    raw_t_[i] = raw_t_[i + 1];
    raw_x_[i] = raw_x_[i + 1];
    raw_f_[i] = raw_f_[i + 1];
  }
  raw_t_[2] = t_s;
  raw_x_[2] = position_mm;
  raw_f_[2] = force_n;
  if (++raw_count_ < 3) return std::nullopt;

  // The middle sample is judged now that both its neighbours are known.
  const double f = raw_f_[1];
  const double med = median3(raw_f_[0], f, raw_f_[2]);
  // A spike stands out from both neighbours (from their median). A sample above both is kept if it lies on
  // the line through the two samples before it: the last sample of a steep rise, the peak, stands out from
  // its left neighbour by one step of the ramp. Below both, it is a spike whatever the line says (after a
  // one-sample snap the line through the peak and the first low sample points far below the valley).
  const double spike_n = std::max(s_.spike_noise_factor * noise_n_, s_.min_drop_floor_n);
  const bool on_line = f > med && judged_ >= 2 && std::abs(f - (2 * filtered_[1] - filtered_[0])) <= spike_n;
  const Point p{judged_++, raw_t_[1], raw_x_[1], std::abs(f - med) > spike_n && !on_line ? med : f};
  filtered_[0] = filtered_[1];
  filtered_[1] = p.force_n;
  return judge(p, raw_f_[2] - 2 * f + raw_f_[0]);
}

std::optional<DetectedFold> FoldDetector::judge(const Point& p, double second_difference_n) {
  if (folds_.empty()) storePrefold(p);

  switch (state_) {
    case State::kWarmup:
      pushNoise(second_difference_n);
      if (noise_count_ >= kNoiseMinSamples) {
        state_ = State::kArmed;
        windowClear();
        windowPush(p);
      }
      return std::nullopt;

    case State::kAfterFold: {
      valley_n_ = std::min(valley_n_, p.force_n);
      DetectedFold& last = folds_.back();
      last.force_after_n = valley_n_;
      last.drop_n = last.force_n - valley_n_;
      if (p.force_n > valley_n_ + rearmRiseN()) {
        state_ = State::kArmed;
        windowClear();
        windowPush(p);
      }
      return std::nullopt;
    }

    case State::kArmed: break;
  }

  windowPush(p);
  if (candidate_) {
    if (p.force_n >= candidate_peak_.force_n - candidate_drop_n_) {
      candidate_ = false;  // came back up before it was sustained: a glitch, not a fold
      return std::nullopt;
    }
    ++candidate_count_;
    candidate_low_n_ = std::min(candidate_low_n_, p.force_n);
  } else {
    const Point& peak = windowFront();
    const double drop_n = minDropN(peak.force_n);
    if (p.force_n >= peak.force_n - drop_n) {
      pushNoise(second_difference_n);
      return std::nullopt;
    }
    candidate_ = true;
    candidate_peak_ = peak;
    candidate_drop_n_ = drop_n;
    candidate_first_t_s_ = p.t_s;
    candidate_count_ = 1;
    candidate_low_n_ = p.force_n;
  }

  if (candidate_count_ < s_.sustain_samples || p.t_s - candidate_first_t_s_ < s_.sustain_s - kTimeEpsilonS) {
    return std::nullopt;
  }
  candidate_ = false;
  const DetectedFold fold{candidate_peak_.t_s, candidate_peak_.force_n, candidate_peak_.position_mm,
                          candidate_low_n_, candidate_peak_.force_n - candidate_low_n_};
  if (folds_.empty()) {
    prefold_stiffness_ = stiffnessUpTo(fold.t_s, fold.force_n);
    prefold_.clear();
    prefold_.shrink_to_fit();
  }
  folds_.push_back(fold);
  valley_n_ = candidate_low_n_;
  state_ = State::kAfterFold;
  return fold;
}

void FoldDetector::pushNoise(double second_difference_n) {
  noise_ring_[static_cast<std::size_t>(noise_count_) % kNoiseWindow] = std::abs(second_difference_n);
  ++noise_count_;
  if (noise_count_ < kNoiseMinSamples || noise_count_ % kNoiseRecomputeEvery != 0) return;
  const std::size_t n = std::min<std::size_t>(static_cast<std::size_t>(noise_count_), kNoiseWindow);
  std::copy_n(noise_ring_.begin(), n, noise_scratch_.begin());
  const auto mid = noise_scratch_.begin() + static_cast<std::ptrdiff_t>(n / 2);
  std::nth_element(noise_scratch_.begin(), mid, noise_scratch_.begin() + static_cast<std::ptrdiff_t>(n));
  double median = *mid;
  if (n % 2 == 0) median = 0.5 * (median + *std::max_element(noise_scratch_.begin(), mid));
  noise_n_ = kNoiseScale * median;
}

void FoldDetector::storePrefold(const Point& p) {
  prefold_peak_n_ = std::max(prefold_peak_n_, p.force_n);
  if (prefold_seen_ % prefold_stride_ == 0) {
    if (prefold_.size() == kPrefoldCapacity) {
      // Keep every other point: the buffer covers the whole pre-fold ramp at half the density.
      for (std::size_t i = 0; 2 * i < prefold_.size(); ++i) prefold_[i] = prefold_[2 * i];
      prefold_.resize(kPrefoldCapacity / 2);
      prefold_stride_ *= 2;
    }
    if (prefold_seen_ % prefold_stride_ == 0) prefold_.push_back(p);
  }
  ++prefold_seen_;
}

double FoldDetector::minDropN(double peak_n) const {
  if (s_.min_drop_n > 0) return s_.min_drop_n;
  return std::max(
      {s_.drop_noise_factor * noise_n_, s_.drop_peak_fraction * std::max(peak_n, 0.0), s_.min_drop_floor_n});
}

double FoldDetector::rearmRiseN() const {
  if (s_.rearm_rise_n > 0) return s_.rearm_rise_n;
  return std::max(s_.drop_noise_factor * noise_n_, s_.min_drop_floor_n);
}

void FoldDetector::windowPush(const Point& p) {
  const std::size_t cap = window_.size();
  // Drop the samples at the tail that can never be the maximum again, then the ones too old at the head.
  while (window_size_ > 0 && window_[(window_head_ + window_size_ - 1) % cap].force_n <= p.force_n) {
    --window_size_;
  }
  while (window_size_ > 0) {
    const Point& front = windowFront();
    const bool old =
        front.index < p.index - kMinFallSamples && front.t_s < p.t_s - s_.max_drop_s - kTimeEpsilonS;
    if (!old) break;
    window_head_ = (window_head_ + 1) % cap;
    --window_size_;
  }
  if (window_size_ == cap) {
    std::vector<Point> grown(2 * cap);
    for (std::size_t i = 0; i < window_size_; ++i) grown[i] = window_[(window_head_ + i) % cap];
    window_.swap(grown);
    window_head_ = 0;
  }
  window_[(window_head_ + window_size_) % window_.size()] = p;
  ++window_size_;
}

double FoldDetector::stiffnessUpTo(double t_max_s, double reference_force_n) const {
  if (!(reference_force_n > 0)) return kNaN;
  const double lo = kStiffnessLow * reference_force_n, hi = kStiffnessHigh * reference_force_n;
  auto in_band = [&](const Point& q) { return q.t_s <= t_max_s && q.force_n >= lo && q.force_n <= hi; };
  std::size_t n = 0;
  double sx = 0, sf = 0;
  for (const Point& q : prefold_) {
    if (!in_band(q)) continue;
    ++n;
    sx += q.position_mm;
    sf += q.force_n;
  }
  if (n < kStiffnessMinPoints) return kNaN;
  const double mx = sx / static_cast<double>(n), mf = sf / static_cast<double>(n);
  double sxx = 0, sxf = 0;
  for (const Point& q : prefold_) {
    if (!in_band(q)) continue;
    sxx += (q.position_mm - mx) * (q.position_mm - mx);
    sxf += (q.position_mm - mx) * (q.force_n - mf);
  }
  return sxx > 0 ? sxf / sxx : kNaN;
}

double FoldDetector::prefoldStiffnessNPerMm() const {
  if (!folds_.empty()) return prefold_stiffness_;
  // Provisional: a fall in progress is not part of the ramp.
  const double t_max = candidate_ ? candidate_peak_.t_s : std::numeric_limits<double>::infinity();
  return stiffnessUpTo(t_max, candidate_ ? candidate_peak_.force_n : prefold_peak_n_);
}

std::vector<DetectedFold> detectFolds(const std::vector<double>& t_s, const std::vector<double>& position_mm,
                                      const std::vector<double>& force_n, FoldDetectorSettings s) {
  if (t_s.size() != position_mm.size() || t_s.size() != force_n.size()) {
    throw std::invalid_argument("detectFolds: t_s, position_mm and force_n differ in length (" +
                                std::to_string(t_s.size()) + ", " + std::to_string(position_mm.size()) +
                                ", " + std::to_string(force_n.size()) + ")");
  }
  FoldDetector detector(s);
  for (std::size_t i = 0; i < t_s.size(); ++i) detector.add(t_s[i], position_mm[i], force_n[i]);
  return detector.folds();
}

}  // namespace metabench::analysis
