// The calibration fit's speed: 20 spring runs of 5,000 samples each (ten geometries, two prints each, with
// their own stiffness and geometry scatter, 0.01 N gauge noise), all four spring calibration parameters.
// Prints the fit time, iterations, residual evaluations and the time per evaluation; the target is a
// whole fit in under 2 s on the 2-core machine.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "analysis/calibration/fit.h"
#include "analysis/calibration/spring_fit.h"
#include "sim/spring/spring_cell.h"

using namespace metabench;

int main(int argc, char** argv) {
  const int runs_wanted = argc > 1 ? std::atoi(argv[1]) : 20;
  const int samples = argc > 2 ? std::atoi(argv[2]) : 5000;
  const double angles[] = {20, 25, 30, 35, 40};
  const double lengths[] = {0.45, 0.65};
  std::vector<analysis::SpringRunData> runs;
  sim::ParamValues world;  // the simulated bench's defaults
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0, 0.01);
  for (int i = 0; i < runs_wanted; ++i) {
    sim::ParamValues geometry{{"arm_angle_deg", angles[i % 5]},
                              {"bridge_length_ratio", lengths[(i / 5) % 2]}};
    sim::CellSpec spec = sim::BistableSpringType().resolve({"bistable_spring", "", "", geometry, {}, "", {}});
    sim::SpringDeviation d = sim::springPrintDeviation(world, 7, i + 1);
    d.viscous_n_s_per_mm = 0;
    d.fatigue_life_cycles = 0;
    sim::VirtualSpring print(spec.model, spec.params, d);
    auto [push, back] = print.quasiStaticStroke(print.trueModel().travelMm(), samples / 2);
    analysis::SpringRunData run;
    run.run_id = i + 1;
    run.spec = spec;
    for (const auto& s : {push, back})
      for (auto [x, f] : s) {
        run.path_mm.push_back(x);
        run.force_n.push_back(f + noise(rng));
      }
    runs.push_back(std::move(run));
  }
  std::size_t total = 0;
  for (const auto& r : runs) total += r.path_mm.size();
  analysis::FitOptions options;
  options.extra_starts = 2;  // as `metabench calibrate` fits
  if (const char* k = std::getenv("HUBER_K")) options.huber_k = std::atof(k);
  if (const char* k = std::getenv("STARTS")) options.extra_starts = std::atoi(k);
  if (const char* k = std::getenv("TOL")) options.tolerance = std::atof(k);
  const auto t0 = std::chrono::steady_clock::now();
  const auto fit = analysis::fitLeastSquares(
      analysis::springFitProblem(runs, {"modulus_factor", "thickness_factor", "loss_factor", "loss_width_mm"},
                                 {}),
      options);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("fit of %zu runs, %zu samples (%d starts): %.3f s wall\n", runs.size(), total, fit.starts,
              wall);
  std::printf("  iterations %d, residual evaluations %d, %.2f ms per evaluation (%.1f ns per sample)\n",
              fit.iterations, fit.evaluations, fit.seconds_per_evaluation * 1e3,
              fit.seconds_per_evaluation * 1e9 / static_cast<double>(total));
  std::printf("  residual RMS %.4f N -> %.4f N\n", fit.rms_start, fit.rms);
  for (std::size_t j = 0; j < fit.names.size(); ++j)
    std::printf("  %-18s %.5f ± %.5f\n", fit.names[j].c_str(), fit.value[j], fit.sigma[j]);
  return 0;
}
