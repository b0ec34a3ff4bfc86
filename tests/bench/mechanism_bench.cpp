// Mechanism simulator benchmarks: per-frame solve time by grid size and DoF, reduced vs direct, enumeration.
#include <cmath>
#include <cstdio>

#include <benchmark/benchmark.h>

#include "sim/mechanism/enumeration.h"
#include "sim/mechanism/motion.h"
#include "sim/mechanism/reduced.h"

namespace mech = metabench::sim::mechanism;

namespace {

// An n x n rigid grid cut by `cuts` full shear rows and as many full shear columns (at interior positions):
// 2 * cuts free DoF after anchoring the bottom-left edge. The top-right corner follows a 100-sample line.
mech::MechanismSpec benchGrid(int n, int cuts, int samples = 100) {
  std::vector<std::string> rows(static_cast<size_t>(n), std::string(static_cast<size_t>(n), 'R'));
  for (int c = 1; c <= cuts; ++c) {
    const int k = c * n / (cuts + 1);
    for (int t = 0; t < n; ++t) {
      rows[static_cast<size_t>(n - 1 - k)][static_cast<size_t>(t)] = 'S';  // row j = k
      rows[static_cast<size_t>(t)][static_cast<size_t>(k)] = 'S';          // column i = k
    }
  }
  mech::MechanismSpec s = mech::makeGrid(rows);
  s.name = std::to_string(n) + "x" + std::to_string(n) + " cuts " + std::to_string(cuts);
  s.anchors = {{0, 0}, {1, 0}};
  s.handle = {n, n};
  for (int k = 0; k < samples; ++k) {
    const double t = static_cast<double>(k) / (samples - 1);
    s.path.emplace_back(n - 0.4 * t, n - 0.25 * t);
  }
  s.track = {{n, 0}, {0, n}, {n / 2, n / 2}};
  return s;
}

void runPath(benchmark::State& state, mech::FormulationKind kind) {
  const int n = static_cast<int>(state.range(0)), cuts = static_cast<int>(state.range(1));
  const mech::MechanismSpec spec = benchGrid(n, cuts);
  int reached = 0, frames = 0;
  for (auto _ : state) {
    state.PauseTiming();
    mech::PathFollower follower(spec, mech::makeFormulation(spec, kind), {});
    state.ResumeTiming();
    for (const auto& target : spec.path) {
      const mech::Frame f = follower.step(target);
      reached += f.reached ? 1 : 0;
      ++frames;
    }
  }
  state.counters["dof_anchored"] = mech::ReducedModel(spec).freeComponents();
  state.counters["reached_pct"] = 100.0 * reached / std::max(frames, 1);
  state.counters["frame_ms"] = benchmark::Counter(static_cast<double>(frames) * 1e-3,
                                                  benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

void BM_ReducedPath100(benchmark::State& state) {
  runPath(state, mech::FormulationKind::kReduced);
}
void BM_DirectPath100(benchmark::State& state) {
  runPath(state, mech::FormulationKind::kDirect);
}

BENCHMARK(BM_ReducedPath100)
    ->ArgsProduct({{4, 8, 16, 32}, {1, 2, 3}})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5);
BENCHMARK(BM_DirectPath100)->Args({16, 1})->Args({16, 2})->Unit(benchmark::kMillisecond)->Iterations(2);

// Same 16 x 16 mechanism and path in both formulations: largest deviation of any tracked vertex or handle.
void BM_ReducedVsDirectDeviation16(benchmark::State& state) {
  const mech::MechanismSpec spec = benchGrid(16, static_cast<int>(state.range(0)));
  double worst = 0;
  for (auto _ : state) {
    const mech::MotionResult a = mech::simulate(spec, mech::FormulationKind::kReduced);
    const mech::MotionResult b = mech::simulate(spec, mech::FormulationKind::kDirect);
    for (size_t k = 0; k < a.frames.size(); ++k) {
      worst = std::max(worst, (a.frames[k].handle - b.frames[k].handle).norm());
      for (size_t v = 0; v < a.frames[k].tracked.size(); ++v)
        worst = std::max(worst, (a.frames[k].tracked[v] - b.frames[k].tracked[v]).norm());
    }
  }
  state.counters["max_deviation"] = worst;
}
BENCHMARK(BM_ReducedVsDirectDeviation16)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(1);

// Whole simulations (set-up included: constraint graph and elimination, or the direct constraint selection).
void simulateWhole(benchmark::State& state, mech::FormulationKind kind) {
  const mech::MechanismSpec spec = benchGrid(16, static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(mech::simulate(spec, kind));
}
void BM_SimulateReduced16(benchmark::State& state) {
  simulateWhole(state, mech::FormulationKind::kReduced);
}
void BM_SimulateDirect16(benchmark::State& state) {
  simulateWhole(state, mech::FormulationKind::kDirect);
}
BENCHMARK(BM_SimulateReduced16)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->MinTime(0.5);
BENCHMARK(BM_SimulateDirect16)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(2);

void BM_Enumerate4x4(benchmark::State& state) {
  std::uint64_t unique = 0;
  for (auto _ : state) unique = mech::enumerateBruteForce(4, 4).unique;
  state.counters["unique"] = static_cast<double>(unique);
}
BENCHMARK(BM_Enumerate4x4)->Unit(benchmark::kMillisecond);

void BM_FormulaUpTo9x9(benchmark::State& state) {
  std::uint64_t unique = 0;
  for (auto _ : state)
    for (int n = 1; n <= 9; ++n)
      for (int m = 1; m <= 9; ++m) unique = mech::countByFormula(n, m).unique;
  state.counters["unique_9x9"] = static_cast<double>(unique);
}
BENCHMARK(BM_FormulaUpTo9x9)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
