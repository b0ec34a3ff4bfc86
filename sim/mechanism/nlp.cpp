// Ipopt glue for NlpProblem.
#include "sim/mechanism/nlp.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>

#include "sim/ipopt_lock.h"

namespace metabench::sim::mechanism {

namespace {

using Ipopt::Index;
using Ipopt::Number;

class Adapter : public Ipopt::TNLP {
 public:
  Adapter(NlpProblem& p, const Eigen::VectorXd& x0, const Eigen::VectorXd* lambda0)
      : p_(p), x0_(&x0), lambda0_(lambda0) {
    p_.jacobianStructure(jr_, jc_);
    p_.hessianStructure(hr_, hc_);
    n_ = p_.numVariables();
    m_ = p_.numConstraints();
  }
  // True if `p` has exactly the structure this adapter was built for (then Ipopt may re-use its algorithm).
  bool sameStructure(const NlpProblem& p) const {
    if (&p != &p_ || p.numVariables() != n_ || p.numConstraints() != m_) return false;
    std::vector<int> jr, jc, hr, hc;
    p.jacobianStructure(jr, jc);
    p.hessianStructure(hr, hc);
    return jr == jr_ && jc == jc_ && hr == hr_ && hc == hc_;
  }
  void restart(const Eigen::VectorXd& x0, const Eigen::VectorXd* lambda0) {
    x0_ = &x0;
    lambda0_ = lambda0;
    x_.resize(0);
  }

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac, Index& nnz_h, IndexStyleEnum& style) override {
    n = p_.numVariables();
    m = p_.numConstraints();
    nnz_jac = static_cast<Index>(jr_.size());
    nnz_h = static_cast<Index>(hr_.size());
    style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l, Number* g_u) override {
    std::fill(x_l, x_l + n, -2e19);
    std::fill(x_u, x_u + n, 2e19);
    if (m > 0) p_.constraintBounds(g_l, g_u);
    return true;
  }
  // Called with init_x only, or (warm start) with init_lambda too; both cases are served.
  bool get_starting_point(Index n, bool init_x, Number* x, bool init_z, Number* z_l, Number* z_u, Index m,
                          bool init_lambda, Number* lambda) override {
    if (init_x) std::copy(x0_->data(), x0_->data() + n, x);
    if (init_z) {  // no variable bounds: their multipliers are irrelevant
      std::fill(z_l, z_l + n, 0.0);
      std::fill(z_u, z_u + n, 0.0);
    }
    if (init_lambda) {
      if (lambda0_ && lambda0_->size() == m)
        std::copy(lambda0_->data(), lambda0_->data() + m, lambda);
      else
        std::fill(lambda, lambda + m, 0.0);
    }
    return true;
  }
  bool eval_f(Index, const Number* x, bool, Number& f) override {
    f = p_.objective(x);
    return std::isfinite(f);
  }
  bool eval_grad_f(Index, const Number* x, bool, Number* g) override {
    p_.gradient(x, g);
    return true;
  }
  bool eval_g(Index, const Number* x, bool, Index m, Number* g) override {
    if (m > 0) p_.constraints(x, g);
    return true;
  }
  bool eval_jac_g(Index, const Number* x, bool, Index, Index, Index* iRow, Index* jCol,
                  Number* values) override {
    if (values == nullptr) {
      for (size_t k = 0; k < jr_.size(); ++k) {
        iRow[k] = jr_[k];
        jCol[k] = jc_[k];
      }
    } else if (!jr_.empty()) {
      p_.jacobianValues(x, values);
    }
    return true;
  }
  bool eval_h(Index, const Number* x, bool, Number obj_factor, Index, const Number* lambda, bool, Index,
              Index* iRow, Index* jCol, Number* values) override {
    if (values == nullptr) {
      for (size_t k = 0; k < hr_.size(); ++k) {
        iRow[k] = hr_[k];
        jCol[k] = hc_[k];
      }
    } else if (!hr_.empty()) {
      p_.hessianValues(x, obj_factor, lambda, values);
    }
    return true;
  }
  void finalize_solution(Ipopt::SolverReturn, Index n, const Number* x, const Number*, const Number*, Index m,
                         const Number*, const Number* lambda, Number obj, const Ipopt::IpoptData*,
                         Ipopt::IpoptCalculatedQuantities*) override {
    x_ = Eigen::Map<const Eigen::VectorXd>(x, n);
    lambda_ = m > 0 ? Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(lambda, m)) : Eigen::VectorXd();
    obj_ = obj;
  }

  NlpProblem& p_;
  const Eigen::VectorXd* x0_;
  const Eigen::VectorXd* lambda0_;
  int n_ = 0, m_ = 0;
  std::vector<int> jr_, jc_, hr_, hc_;
  Eigen::VectorXd x_, lambda_;
  double obj_ = 0;
};

}  // namespace

struct NlpSolver::Impl {
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app;
  Ipopt::SmartPtr<Adapter> last;  // the problem of the previous solve, for ReOptimizeTNLP
  bool warm = false;
  double warmMu = 1e-6;
};

NlpSolver::NlpSolver(const NlpOptions& o) : impl_(new Impl) {
  IpoptGuard guard;
  impl_->app = IpoptApplicationFactory();
  impl_->warmMu = o.warm_mu_init;
  auto opts = impl_->app->Options();
  opts->SetIntegerValue("print_level", o.print_level);
  opts->SetStringValue("sb", "yes");
  opts->SetNumericValue("tol", o.tol);
  opts->SetNumericValue("constr_viol_tol", o.constr_viol_tol);
  opts->SetIntegerValue("max_iter", o.max_iterations);
  opts->SetStringValue("hessian_approximation", "exact");
  opts->SetStringValue("linear_solver", "mumps");
  // These problems are tiny (a few to a few hundred unknowns): MUMPS's default 1000 % workspace head-room and
  // the adaptive mu oracle cost more than the iterations themselves. Monotone mu suits the warm-started path.
  opts->SetStringValue("mu_strategy", "monotone");
  opts->SetIntegerValue("mumps_mem_percent", 50);
  // No options file: a stray ipopt.opt in the working directory must not change the results.
  if (impl_->app->Initialize(std::string()) != Ipopt::Solve_Succeeded) {
    delete impl_;
    throw std::runtime_error("Ipopt failed to initialise");
  }
}

NlpSolver::~NlpSolver() {
  IpoptGuard guard;
  delete impl_;
}

NlpResult NlpSolver::solve(NlpProblem& problem, const Eigen::VectorXd& x0, const Eigen::VectorXd* lambda0) {
  IpoptGuard guard;
  const bool warm = lambda0 != nullptr && lambda0->size() == problem.numConstraints();
  const bool optionsChanged = warm != impl_->warm;
  if (optionsChanged) {
    auto opts = impl_->app->Options();
    if (warm) {
      // Ipopt advice verified on this package (sim-models.md, section 2): warm start with tiny pushes, small
      // mu.
      opts->SetStringValue("warm_start_init_point", "yes");
      opts->SetNumericValue("warm_start_bound_push", 1e-9);
      opts->SetNumericValue("warm_start_mult_bound_push", 1e-9);
      opts->SetNumericValue("mu_init", impl_->warmMu);
    } else {
      opts->SetStringValue("warm_start_init_point", "no");
      opts->SetNumericValue("mu_init", 0.1);
    }
    impl_->warm = warm;
  }
  // Re-using Ipopt's algorithm objects (ReOptimizeTNLP) saves most of the per-solve set-up cost; it needs the
  // same TNLP object with the same structure and unchanged options.
  Ipopt::SmartPtr<Adapter> adapter;
  Ipopt::ApplicationReturnStatus status;
  if (!optionsChanged && IsValid(impl_->last) && impl_->last->sameStructure(problem)) {
    adapter = impl_->last;
    adapter->restart(x0, lambda0);
    status = impl_->app->ReOptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(adapter));
  } else {
    adapter = new Adapter(problem, x0, lambda0);
    status = impl_->app->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(adapter));
  }
  impl_->last = adapter;
  NlpResult r;
  r.status = static_cast<int>(status);
  r.solved = status == Ipopt::Solve_Succeeded;
  if (adapter->x_.size() == problem.numVariables()) {
    r.x = adapter->x_;
    r.lambda = adapter->lambda_;
    r.objective = adapter->obj_;
  } else {
    r.x = x0;
    r.lambda = Eigen::VectorXd::Zero(problem.numConstraints());
    r.objective = problem.objective(x0.data());
    r.solved = false;
  }
  if (auto stats = impl_->app->Statistics(); IsValid(stats)) r.iterations = stats->IterationCount();
  const int m = problem.numConstraints();
  if (m > 0) {
    std::vector<double> g(static_cast<size_t>(m)), gl(g.size()), gu(g.size());
    problem.constraints(r.x.data(), g.data());
    problem.constraintBounds(gl.data(), gu.data());
    for (size_t k = 0; k < g.size(); ++k)
      r.max_violation = std::max({r.max_violation, gl[k] - g[k], g[k] - gu[k]});
  }
  return r;
}

}  // namespace metabench::sim::mechanism
