// The summary of one cycle of a bistable spring cycled between its stable states, accumulated sample by
// sample as the samples arrive (a cycling run is never read back whole).
//
// Definitions (README "The durability method"): charge force = largest force while pushing; trigger force =
// largest pull while returning (NaN without a pull beyond the band); stroke = the deflection where the push's
// force comes back up through zero after its pull lobe (the second stable state; NaN if it does not); energy
// in / out = the positive / negative parts of the work F·dd done on the specimen over the cycle (trapezoids),
// hysteresis their difference; snapped through = the push went below -band after exceeding +band; snapped
// back = the return went below -band and then above +band.
#pragma once

namespace metabench::analysis {

enum class Stroke { kPush, kReturn, kOther };

struct CycleSummary {
  double charge_force_n;
  double trigger_force_n;
  double stroke_mm;
  double energy_in_mj;
  double energy_out_mj;
  double hysteresis_mj;
  bool snapped_through;
  bool snapped_back;
  double max_push_mm;  // deepest deflection of the push (where it turned)
  bool snapped() const { return snapped_through && snapped_back; }
};

class CycleAccumulator {
 public:
  // snap_band_n: |force| a lobe must exceed to count (above the noise).
  explicit CycleAccumulator(double snap_band_n) : band_(snap_band_n) { begin(); }
  // Starts a new cycle; the work integral continues from the last sample (a cycle boundary is not a jump).
  void begin();
  // The next sample, in time order (deflection in mm, force in N, compression positive).
  void add(double deflection_mm, double force_n, Stroke stroke);
  // Before any push sample the charge force is NaN.
  CycleSummary summary() const;
  bool empty() const { return samples_ == 0; }

 private:
  double band_;
  long samples_ = 0;
  double charge_ = 0, pull_ = 0, e_in_ = 0, e_out_ = 0, stroke_ = 0, max_push_ = 0;
  bool have_charge_ = false, push_peak_ = false, push_snap_ = false, ret_pull_ = false, ret_snap_ = false;
  bool have_prev_ = false;
  double prev_d_ = 0, prev_f_ = 0;
};

}  // namespace metabench::analysis
