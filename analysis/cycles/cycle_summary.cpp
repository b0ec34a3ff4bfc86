// Per-cycle summaries, online.
#include "analysis/cycles/cycle_summary.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace metabench::analysis {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}

void CycleAccumulator::begin() {
  samples_ = 0;
  charge_ = pull_ = e_in_ = e_out_ = max_push_ = 0;
  stroke_ = kNaN;
  have_charge_ = push_peak_ = push_snap_ = ret_pull_ = ret_snap_ = false;
}

void CycleAccumulator::add(double d, double f, Stroke stroke) {
  ++samples_;
  if (have_prev_) {
    const double w = 0.5 * (f + prev_f_) * (d - prev_d_);
    (w > 0 ? e_in_ : e_out_) += std::abs(w);
  }
  if (stroke == Stroke::kPush) {
    charge_ = have_charge_ ? std::max(charge_, f) : f;
    have_charge_ = true;
    max_push_ = std::max(max_push_, d);
    push_peak_ = push_peak_ || f > band_;
    if (push_peak_ && f < -band_) push_snap_ = true;
    if (push_snap_ && std::isnan(stroke_) && have_prev_ && prev_f_ < 0 && f >= 0 && f != prev_f_) {
      stroke_ = prev_d_ - prev_f_ * (d - prev_d_) / (f - prev_f_);
    }
  } else if (stroke == Stroke::kReturn) {
    pull_ = std::max(pull_, -f);
    ret_pull_ = ret_pull_ || f < -band_;
    ret_snap_ = ret_snap_ || (ret_pull_ && f > band_);
  }
  prev_d_ = d;
  prev_f_ = f;
  have_prev_ = true;
}

CycleSummary CycleAccumulator::summary() const {
  return {have_charge_ ? charge_ : kNaN,
          ret_pull_ ? pull_ : kNaN,
          stroke_,
          e_in_,
          e_out_,
          e_in_ - e_out_,
          push_snap_,
          ret_snap_,
          max_push_};
}

}  // namespace metabench::analysis
