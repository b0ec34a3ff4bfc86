// A small smooth-NLP interface and its Ipopt driver (one IpoptApplication reused across solves).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

namespace metabench::sim::mechanism {

// A problem min f(x) s.t. g_l <= g(x) <= g_u, with exact first and second derivatives. The structure may
// change between solves (the driver asks for it each time) but not during one. Hessian entries are the lower
// triangle.
class NlpProblem {
 public:
  virtual ~NlpProblem() = default;
  virtual int numVariables() const = 0;
  virtual int numConstraints() const = 0;
  virtual void constraintBounds(double* g_l, double* g_u) const = 0;
  virtual void jacobianStructure(std::vector<int>& rows, std::vector<int>& cols) const = 0;
  virtual void hessianStructure(std::vector<int>& rows, std::vector<int>& cols) const = 0;
  virtual double objective(const double* x) const = 0;
  virtual void gradient(const double* x, double* grad) const = 0;
  virtual void constraints(const double* x, double* g) const = 0;
  virtual void jacobianValues(const double* x, double* values) const = 0;
  virtual void hessianValues(const double* x, double obj_factor, const double* lambda,
                             double* values) const = 0;
};

struct NlpOptions {
  double tol = 1e-10;
  double constr_viol_tol = 1e-10;
  int max_iterations = 300;
  // Barrier parameter of warm-started solves: the previous frame is close to optimal, so a small value saves
  // the iterations that would otherwise only drive the complementarity of the area constraints down to tol.
  double warm_mu_init = 1e-11;
  int print_level = 0;
};

struct NlpResult {
  int status = -100;    // Ipopt ApplicationReturnStatus (0 solved, 1 acceptable, <0 failure)
  bool solved = false;  // status 0 (status 1 is treated as not solved: it is suspect on these problems)
  int iterations = 0;
  double objective = 0;
  double max_violation = 0;  // of the returned point, computed here
  Eigen::VectorXd x;
  Eigen::VectorXd lambda;  // constraint multipliers, Ipopt sign: L = f + lambda^T g
};

// Drives Ipopt. Every call takes the process-wide Ipopt lock (sim/ipopt_lock.h) for its whole duration, so
// solvers may live on different threads; one NlpSolver must not be used by two threads at once.
class NlpSolver {
 public:
  explicit NlpSolver(const NlpOptions& options = {});
  ~NlpSolver();
  NlpSolver(const NlpSolver&) = delete;
  NlpSolver& operator=(const NlpSolver&) = delete;

  // Solves from x0; with `lambda0` (size numConstraints()) it warm-starts primal and dual. Never throws for a
  // failed solve (see NlpResult::status); throws std::runtime_error if Ipopt cannot be initialised.
  NlpResult solve(NlpProblem& problem, const Eigen::VectorXd& x0, const Eigen::VectorXd* lambda0 = nullptr);

 private:
  struct Impl;
  Impl* impl_;
};

}  // namespace metabench::sim::mechanism
