// Bounded robust nonlinear least squares for calibrations: Levenberg-Marquardt on a Huber loss, positive
// parameters in log space, several starts, standard errors and correlations from the Jacobian, and the
// directions the data cannot identify held at their start instead of fitted (README.md).
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Dense>

namespace metabench::analysis {

struct FitParameter {
  std::string name;
  double start;
  double min;
  double max;
  bool log_space = false;  // fitted as log(value) (min > 0)
};

// r = residuals(x): the same length for every x, in one unit (forces in N, say); called from several threads
// at once (FitOptions::threads), so it must not change shared state. The caller's blocks of
// residuals (one per run) are named by `blocks`: the end index of each, in order.
struct FitProblem {
  std::vector<FitParameter> params;
  std::function<void(const std::vector<double>& x, Eigen::VectorXd& r)> residuals;
  std::vector<std::size_t> block_ends;
  // Whether the blocks are the clusters of the standard errors (residuals of one block scatter together: one
  // print) and of the rule that fewer blocks than parameters + 1 identify nothing; false: the blocks only
  // group the residuals for FitResult::block_rms, and every residual is an independent observation (the
  // noise part alone). `clusters_are` says what a cluster is (or why there are none), for the record.
  bool blocks_are_clusters = true;
  std::string clusters_are = "blocks";
};

struct FitOptions {
  int max_iterations = 60;
  // Extra starts besides FitParameter::start, spread over the bounds (a Halton set in fitting space); the
  // best end point is kept.
  int extra_starts = 0;
  // Huber threshold in units of the robust residual scale (1.4826 MAD), re-estimated each iteration; 0 =
  // plain least squares.
  double huber_k = 1.345;
  // A direction is not identified when its standard error, in fitting space, exceeds this (0.05: about 5 %
  // on a log-space factor) or its singular value is below 1e-9 of the largest.
  double max_direction_sigma = 0.05;
  double tolerance = 1e-8;       // a relative cost decrease below this ends an iteration sequence
  double step_tolerance = 1e-7;  // so does a step below this in fitting space
  unsigned threads = 2;          // for the Jacobian's columns (the residual function runs concurrently)
};

// A combination of parameters (fitting space: log for log-space ones) that the data leave undetermined.
struct UnidentifiedDirection {
  std::vector<std::pair<std::string, double>> weights;  // unit vector, largest first
  double sigma;                                         // its standard error in fitting space (inf: singular)
  std::string held;                                     // the parameter held at its start because of it
};

struct FitResult {
  std::vector<std::string> names;
  std::vector<double> value;
  std::vector<double> sigma;  // standard error (natural units); NaN for a held parameter
  std::vector<bool> held;     // held at its start (unidentified), not fitted
  std::vector<bool> at_bound;
  Eigen::MatrixXd
      correlation;  // of the fitted ones, in fitting space; held rows and columns are 0 (1 on the diagonal)
  std::vector<UnidentifiedDirection> unidentified;
  double rms_start = 0, rms = 0;                   // plain RMS of the residuals at the start and the end
  std::vector<double> block_rms_start, block_rms;  // per block
  int iterations = 0;                              // LM iterations over all starts and refits
  int evaluations = 0;  // residual evaluations (finite-difference columns included)
  double seconds_per_evaluation = 0;
  double seconds = 0;
  int starts = 0;
  bool converged = false;
  std::size_t residual_count = 0;
  std::size_t clusters =
      0;  // clusters the standard errors were computed over (0: none, residuals independent)
  std::string clusters_are;  // FitProblem::clusters_are
};

// Throws std::invalid_argument for an empty problem, bad bounds (min > max, log-space min <= 0, a start
// outside), fewer residuals than parameters or non-finite residuals at the start.
FitResult fitLeastSquares(const FitProblem& problem, const FitOptions& options = {});

}  // namespace metabench::analysis
