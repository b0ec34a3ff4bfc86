// Features of a bistable spring's displacement-controlled force curve: forces, stroke, energies, bistability.
#pragma once

#include <vector>

#include "sim/spring/spring_model.h"
#include "sim/spring/virtual_spring.h"

namespace metabench::analysis {

struct CurvePoint {
  double d_mm;
  double f_n;
};

// What a spring test reports (definitions in analysis/spring/README.md). Energies in mJ (= N·mm).
// For a spring that is not bistable: charge_force_n is the largest push, charge_energy_mj the work of the
// whole push (positive part), output_energy_mj the work returned on the way back (positive part), and
// trigger_force_n, trigger_energy_mj and stroke_mm are 0. A quantity that the recorded strokes do not reach
// (e.g. a return stroke that stops before the negative lobe) is NaN.
struct SpringQuantities {
  double charge_force_n = 0;
  double trigger_force_n = 0;
  double stroke_mm = 0;
  double charge_energy_mj = 0;
  double trigger_energy_mj = 0;
  double output_energy_mj = 0;
  bool bistable = false;
};

// Where the features were found (for plots): NaN when absent.
struct SpringKeyPoints {
  double start_mm;            // first stable zero-force position (forward)
  double charge_peak_mm;      // position of the charge peak (forward)
  double charge_peak_n;       // its (smoothed) force
  double unstable_mm;         // unstable zero crossing (forward)
  double stable_mm;           // second stable zero crossing (forward)
  double valley_mm;           // position of the pull valley on the return stroke
  double valley_n;            // the valley force (negative)
  double return_unstable_mm;  // unstable zero crossing on the return stroke
};

struct SpringAnalysis {
  SpringQuantities quantities;
  SpringKeyPoints points;
  double noise_n;  // estimated force noise (standard deviation) of the forward curve
};

// forward: the push stroke (d increasing), back: the return stroke (d decreasing, in the order recorded).
// Robust to sensor noise and quantisation: the force is smoothed locally (window chosen from the estimated
// noise), zero crossings need the force to leave a noise band on the other side (hysteresis) and are placed
// by linear interpolation; energies are trapezoidal integrals of the raw samples. Pure; throws
// std::invalid_argument when forward has fewer than 3 points.
SpringQuantities springQuantities(const std::vector<CurvePoint>& forward,
                                  const std::vector<CurvePoint>& back);
SpringAnalysis analyzeSpring(const std::vector<CurvePoint>& forward, const std::vector<CurvePoint>& back);

struct SpringPrediction {
  std::vector<CurvePoint> forward;
  std::vector<CurvePoint> back;
  SpringQuantities quantities;
  SpringKeyPoints points;
};

// Evaluates the model push (0 → travel_mm) and return (travel_mm → 0), n_points each way, carrying one
// SpringState along the whole path, and analyses the result. travel_mm <= 0 means model.travelMm().
// Throws std::invalid_argument for n_points < 3.
SpringPrediction predictSpring(const sim::SpringModel& model, double travel_mm, int n_points);

// The noise-free truth of a virtual specimen along a push to travel_mm and back (a fresh copy; quasi-static):
// what a perfect measurement of it would report.
SpringPrediction virtualSpringTruth(const sim::VirtualSpring& specimen, double travel_mm, int n_points);

}  // namespace metabench::analysis
