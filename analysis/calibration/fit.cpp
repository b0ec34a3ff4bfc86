// Bounded robust Levenberg-Marquardt with identifiability checks (see fit.h and README.md).
#include "analysis/calibration/fit.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <numeric>
#include <stdexcept>
#include <thread>

namespace metabench::analysis {

namespace {

using Clock = std::chrono::steady_clock;

// Radical inverse in base `b` (the Halton sequence).
double halton(int index, int base) {
  double f = 1, r = 0;
  for (int i = index; i > 0; i /= base) {
    f /= base;
    r += f * (i % base);
  }
  return r;
}

constexpr int kPrimes[] = {2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37};

class Fitter {
 public:
  Fitter(const FitProblem& problem, const FitOptions& options) : p_(problem), o_(options) {
    const std::size_t n = p_.params.size();
    lo_.resize(n);
    hi_.resize(n);
    scale_.resize(n);
    for (std::size_t j = 0; j < n; ++j) {
      const auto& q = p_.params[j];
      lo_[j] = toU(j, q.min);
      hi_[j] = toU(j, q.max);
      scale_[j] = q.log_space ? 1.0 : std::max(q.max - q.min, 1e-300);
    }
  }

  double toU(std::size_t j, double x) const { return p_.params[j].log_space ? std::log(x) : x; }
  double toX(std::size_t j, double u) const { return p_.params[j].log_space ? std::exp(u) : u; }

  std::vector<double> natural(const Eigen::VectorXd& u) const {
    std::vector<double> x(u.size());
    for (Eigen::Index j = 0; j < u.size(); ++j) x[j] = toX(j, u[j]);
    return x;
  }

  bool evaluate(const Eigen::VectorXd& u, Eigen::VectorXd& r) {
    const auto t0 = Clock::now();
    p_.residuals(natural(u), r);
    eval_seconds_ += std::chrono::duration<double>(Clock::now() - t0).count();
    ++evaluations_;
    return r.allFinite();
  }

  double robustScale(const Eigen::VectorXd& r) const {
    std::vector<double> a(r.size());
    for (Eigen::Index i = 0; i < r.size(); ++i) a[i] = std::abs(r[i]);
    auto mid = a.begin() + a.size() / 2;
    std::nth_element(a.begin(), mid, a.end());
    return 1.4826 * *mid;
  }

  // Huber cost and weights at threshold c (c <= 0: squares).
  static double cost(const Eigen::VectorXd& r, double c) {
    if (c <= 0) return 0.5 * r.squaredNorm();
    double s = 0;
    for (Eigen::Index i = 0; i < r.size(); ++i) {
      const double a = std::abs(r[i]);
      s += a <= c ? 0.5 * a * a : c * (a - 0.5 * c);
    }
    return s;
  }
  static Eigen::VectorXd weights(const Eigen::VectorXd& r, double c) {
    Eigen::VectorXd w = Eigen::VectorXd::Ones(r.size());
    if (c <= 0) return w;
    for (Eigen::Index i = 0; i < r.size(); ++i) {
      const double a = std::abs(r[i]);
      if (a > c) w[i] = c / a;
    }
    return w;
  }

  double threshold(const Eigen::VectorXd& r) const {
    if (o_.huber_k <= 0) return 0;
    return o_.huber_k * std::max(robustScale(r), 1e-12 * (r.cwiseAbs().maxCoeff() + 1e-300));
  }

  // Forward-difference Jacobian over the free columns; the columns are evaluated on up to options.threads
  // threads (the residual function is called concurrently).
  Eigen::MatrixXd jacobian(const Eigen::VectorXd& u, const Eigen::VectorXd& r, const std::vector<int>& free) {
    Eigen::MatrixXd J(r.size(), free.size());
    std::vector<std::string> errors(free.size());
    auto column = [&](std::size_t k) {
      const int j = free[k];
      Eigen::VectorXd r2(r.size());
      double h = 1e-6 * std::max(1.0, std::abs(u[j])) * (p_.params[j].log_space ? 1.0 : scale_[j]);
      if (u[j] + h > hi_[j]) h = -h;
      Eigen::VectorXd v = u;
      v[j] += h;
      if (!evaluateConcurrent(v, r2)) {
        v[j] = u[j] - h;
        h = -h;
        if (!evaluateConcurrent(v, r2)) {
          errors[k] = "residuals not finite next to the current point";
          return;
        }
      }
      J.col(k) = (r2 - r) / h;
    };
    const std::size_t threads = std::clamp<std::size_t>(o_.threads, 1, free.size());
    if (threads == 1) {
      for (std::size_t k = 0; k < free.size(); ++k) column(k);
    } else {
      std::vector<std::thread> pool;
      for (std::size_t t = 0; t < threads; ++t)
        pool.emplace_back([&, t] {
          for (std::size_t k = t; k < free.size(); k += threads) column(k);
        });
      for (auto& th : pool) th.join();
    }
    for (const auto& e : errors)
      if (!e.empty()) throw std::runtime_error(e);
    return J;
  }

  // evaluate() for the Jacobian's threads: the counters under a lock.
  bool evaluateConcurrent(const Eigen::VectorXd& u, Eigen::VectorXd& r) {
    const auto t0 = Clock::now();
    p_.residuals(natural(u), r);
    const double dt = std::chrono::duration<double>(Clock::now() - t0).count();
    std::lock_guard lock(counter_mutex_);
    eval_seconds_ += dt;
    ++evaluations_;
    return r.allFinite();
  }

  bool atBound(std::size_t j, double u) const {
    const double tol = 1e-9 * std::max(1.0, std::abs(hi_[j] - lo_[j]));
    return u <= lo_[j] + tol || u >= hi_[j] - tol;
  }

  struct Run {
    Eigen::VectorXd u, r;
    bool converged = false;
  };

  // LM on the Huber cost with threshold c (0: squares), fixed for the whole sequence so that every accepted
  // step lowers one and the same objective.
  Run levenbergMarquardt(Eigen::VectorXd u, const std::vector<int>& free, double c) {
    Run out;
    Eigen::VectorXd r;
    if (!evaluate(u, r)) throw std::invalid_argument("residuals are not finite at the start point");
    double lambda = 1e-3;
    for (int it = 0; it < o_.max_iterations && !free.empty(); ++it) {
      ++iterations_;
      // The Gauss-Newton model of the Huber cost: curvature 1 inside the threshold and 0 outside, gradient
      // psi(r) = r inside and c sign(r) outside (Newton on rho, which converges faster than reweighting).
      Eigen::VectorXd curvature = Eigen::VectorXd::Ones(r.size()), psi = r;
      if (c > 0) {
        for (Eigen::Index i = 0; i < r.size(); ++i) {
          if (std::abs(r[i]) > c) {
            curvature[i] = 0;
            psi[i] = r[i] > 0 ? c : -c;
          }
        }
      }
      const double f0 = cost(r, c);
      const Eigen::MatrixXd J = jacobian(u, r, free);
      const Eigen::MatrixXd A = J.transpose() * curvature.asDiagonal() * J;
      const Eigen::VectorXd g = J.transpose() * psi;
      bool accepted = false;
      double decrease = 0;
      while (lambda < 1e14) {
        Eigen::MatrixXd M = A;
        for (Eigen::Index k = 0; k < M.rows(); ++k) M(k, k) += lambda * std::max(A(k, k), 1e-12);
        const Eigen::VectorXd step = M.ldlt().solve(-g);
        Eigen::VectorXd v = u;
        for (std::size_t k = 0; k < free.size(); ++k) {
          const int j = free[k];
          v[j] = std::clamp(u[j] + step[k], lo_[j], hi_[j]);
        }
        Eigen::VectorXd r2;
        if (evaluate(v, r2)) {
          const double f1 = cost(r2, c);
          if (f1 < f0) {
            decrease = (f0 - f1) / std::max(f0, 1e-300);
            const double moved = (v - u).cwiseAbs().maxCoeff();
            u = v;
            r = r2;
            lambda = std::max(lambda / 3, 1e-9);
            accepted = true;
            if (moved < o_.step_tolerance) decrease = 0;
            break;
          }
        }
        lambda *= 4;
      }
      if (!accepted || decrease < o_.tolerance) {
        out.converged = true;
        break;
      }
    }
    if (free.empty()) out.converged = true;
    out.u = u;
    out.r = r;
    return out;
  }

  FitResult solve() {
    const auto t0 = Clock::now();
    const std::size_t n = p_.params.size();
    Eigen::VectorXd start(n);
    for (std::size_t j = 0; j < n; ++j) start[j] = toU(j, p_.params[j].start);

    FitResult res;
    for (const auto& q : p_.params) res.names.push_back(q.name);
    Eigen::VectorXd r0;
    if (!evaluate(start, r0)) throw std::invalid_argument("residuals are not finite at the start point");
    if (static_cast<std::size_t>(r0.size()) < n)
      throw std::invalid_argument("fewer residuals (" + std::to_string(r0.size()) + ") than parameters (" +
                                  std::to_string(n) + ")");
    res.residual_count = r0.size();

    std::vector<bool> held(n, false);
    Run best;
    double huber_c = 0;
    for (;;) {
      std::vector<int> free;
      for (std::size_t j = 0; j < n; ++j)
        if (!held[j]) free.push_back(static_cast<int>(j));
      // The given start, then the extra starts spread over the bounds (held parameters at their start).
      best = Run{};
      double best_rms = std::numeric_limits<double>::infinity();
      for (int s = 0; s <= o_.extra_starts; ++s) {
        Eigen::VectorXd u = start;
        if (s > 0) {
          for (std::size_t k = 0; k < free.size(); ++k) {
            const int j = free[k];
            const double t = halton(s, kPrimes[k % 12]);
            u[j] = lo_[j] + t * (hi_[j] - lo_[j]);
          }
        }
        Run run;
        try {
          run = levenbergMarquardt(u, free, 0);
        } catch (const std::invalid_argument&) {
          if (s == 0) throw;
          continue;  // an extra start where the model cannot be evaluated
        }
        ++res.starts;
        const double rms = std::sqrt(run.r.squaredNorm() / run.r.size());
        if (rms < best_rms) {
          best_rms = rms;
          best = run;
        }
      }
      // The robust fit from the best least-squares point, its Huber threshold set by that point's residuals.
      huber_c = threshold(best.r);
      if (huber_c > 0 && !free.empty()) best = levenbergMarquardt(best.u, free, huber_c);
      // Identifiability at the best point, in scaled fitting space, of the parameters the bounds leave free
      // (one at a bound is determined by it).
      std::vector<int> inner;
      for (int j : free)
        if (!atBound(j, best.u[j])) inner.push_back(j);
      free = inner;
      if (free.empty()) break;
      const double c = huber_c;
      const Eigen::VectorXd w = weights(best.r, c);
      const Eigen::MatrixXd J = jacobian(best.u, best.r, free);
      const std::size_t nf = free.size();
      Eigen::VectorXd sc(nf);
      for (std::size_t a = 0; a < nf; ++a) sc[a] = scale_[free[a]];
      // Scaled fitting space (log factors as they are, linear parameters over their range).
      const Eigen::MatrixXd Js = J * sc.asDiagonal();
      const Eigen::MatrixXd As = Js.transpose() * w.asDiagonal() * Js;
      const double dof = std::max<double>(1, static_cast<double>(best.r.size()) - nf);
      const double s2 = (w.asDiagonal() * best.r).dot(best.r) / dof;
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigA(As);
      const double topA = std::max(eigA.eigenvalues().maxCoeff(), 1e-300);
      int worst = -1;
      double worst_sigma = 0;
      Eigen::VectorXd worst_v;
      auto consider = [&](const Eigen::VectorXd& v, double sigma) {
        if (sigma > o_.max_direction_sigma && sigma > worst_sigma) {
          worst = 1;
          worst_sigma = sigma;
          worst_v = v;
        }
      };
      for (Eigen::Index i = 0; i < eigA.eigenvalues().size(); ++i)
        if (eigA.eigenvalues()[i] <= 1e-9 * topA)
          consider(eigA.eigenvectors().col(i), std::numeric_limits<double>::infinity());
      Eigen::MatrixXd cov_s;
      if (worst < 0) {
        const Eigen::MatrixXd Ainv = As.ldlt().solve(Eigen::MatrixXd::Identity(nf, nf));
        cov_s = s2 * Ainv;  // the noise part
        // The run-to-run part: each block (a run, a print) is one cluster of correlated residuals; its score
        // J_b' W r_b varies from print to print (cluster-robust sandwich, small-sample factor G / (G - 1)).
        std::size_t from = 0, clusters = 0;
        Eigen::MatrixXd B = Eigen::MatrixXd::Zero(nf, nf);
        const std::vector<std::size_t> unclustered;
        for (std::size_t end : p_.blocks_are_clusters ? p_.block_ends : unclustered) {
          if (end > from) {
            const auto rows = static_cast<Eigen::Index>(end - from);
            const Eigen::VectorXd g = Js.middleRows(from, rows).transpose() *
                                      (w.segment(from, rows).asDiagonal() * best.r.segment(from, rows));
            B += g * g.transpose();
            ++clusters;
          }
          from = end;
        }
        if (clusters >= 1) {
          // Fewer runs than parameters + 1 cannot tell the batch from one print: the directions their scores
          // do not span are not identified.
          Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigB(B);
          const std::size_t rank = clusters - 1;
          for (std::size_t i = 0; i + rank < nf; ++i)
            consider(eigB.eigenvectors().col(static_cast<Eigen::Index>(i)),
                     std::numeric_limits<double>::infinity());
          if (clusters >= 2) cov_s += static_cast<double>(clusters) / (clusters - 1) * Ainv * B * Ainv;
        }
        res.clusters = clusters;
        if (worst < 0) {
          Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigC(cov_s);
          for (Eigen::Index i = 0; i < eigC.eigenvalues().size(); ++i)
            consider(eigC.eigenvectors().col(i), std::sqrt(std::max(eigC.eigenvalues()[i], 0.0)));
        }
      }
      if (worst < 0) {
        // Standard errors and correlations of the fitted parameters (back from scaled space).
        res.correlation = Eigen::MatrixXd::Identity(n, n);
        res.sigma.assign(n, std::numeric_limits<double>::quiet_NaN());
        for (std::size_t a = 0; a < nf; ++a) {
          const int j = free[a];
          const double su = std::sqrt(std::max(cov_s(a, a), 0.0)) * sc[a];
          res.sigma[j] = p_.params[j].log_space ? toX(j, best.u[j]) * su : su;
          for (std::size_t b = 0; b < nf; ++b) {
            const double d = std::sqrt(std::max(cov_s(a, a) * cov_s(b, b), 1e-300));
            res.correlation(j, free[b]) = cov_s(a, b) / d;
          }
        }
        break;
      }
      // Hold the free parameter that the undetermined direction is most made of, and fit again.
      const Eigen::VectorXd v = worst_v;
      UnidentifiedDirection dir;
      dir.sigma = worst_sigma;
      std::vector<std::size_t> order(free.size());
      std::iota(order.begin(), order.end(), 0);
      std::sort(order.begin(), order.end(),
                [&](std::size_t a, std::size_t b) { return std::abs(v[a]) > std::abs(v[b]); });
      const double sign = v[order[0]] < 0 ? -1 : 1;
      for (std::size_t k : order) {
        if (std::abs(v[k]) < 1e-3) continue;
        dir.weights.emplace_back(p_.params[free[k]].name, sign * v[k]);
      }
      const int hold = free[order[0]];
      dir.held = p_.params[hold].name;
      held[hold] = true;
      res.unidentified.push_back(dir);
    }
    if (!res.sigma.size()) {
      res.sigma.assign(n, std::numeric_limits<double>::quiet_NaN());
      res.correlation = Eigen::MatrixXd::Identity(n, n);
    }

    res.value = natural(best.u);
    res.held = held;
    res.at_bound.resize(n);
    for (std::size_t j = 0; j < n; ++j) res.at_bound[j] = !held[j] && atBound(j, best.u[j]);
    res.converged = best.converged;
    auto rms = [](const Eigen::VectorXd& r, std::size_t from, std::size_t to) {
      if (to <= from) return 0.0;
      return std::sqrt(r.segment(from, to - from).squaredNorm() / static_cast<double>(to - from));
    };
    res.rms_start = rms(r0, 0, r0.size());
    res.rms = rms(best.r, 0, best.r.size());
    std::size_t from = 0;
    for (std::size_t end : p_.block_ends) {
      res.block_rms_start.push_back(rms(r0, from, end));
      res.block_rms.push_back(rms(best.r, from, end));
      from = end;
    }
    res.clusters_are = p_.clusters_are;
    res.iterations = iterations_;
    res.evaluations = evaluations_;
    res.seconds_per_evaluation = evaluations_ ? eval_seconds_ / evaluations_ : 0;
    res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    return res;
  }

 private:
  const FitProblem& p_;
  const FitOptions& o_;
  std::vector<double> lo_, hi_, scale_;
  std::mutex counter_mutex_;
  int evaluations_ = 0;
  int iterations_ = 0;
  double eval_seconds_ = 0;
};

}  // namespace

FitResult fitLeastSquares(const FitProblem& problem, const FitOptions& options) {
  if (problem.params.empty()) throw std::invalid_argument("nothing to fit: no parameters");
  if (!problem.residuals) throw std::invalid_argument("no residual function");
  for (const auto& q : problem.params) {
    if (!(q.min <= q.max)) throw std::invalid_argument("parameter " + q.name + ": min > max");
    if (q.log_space && !(q.min > 0))
      throw std::invalid_argument("parameter " + q.name + ": log space needs min > 0");
    if (!(q.start >= q.min && q.start <= q.max))
      throw std::invalid_argument("parameter " + q.name + ": start outside [min, max]");
  }
  if (!problem.block_ends.empty() && !std::is_sorted(problem.block_ends.begin(), problem.block_ends.end()))
    throw std::invalid_argument("residual blocks must be in order");
  Fitter fitter(problem, options);
  return fitter.solve();
}

}  // namespace metabench::analysis
