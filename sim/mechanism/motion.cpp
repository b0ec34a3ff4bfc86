// Path following with the handle held along its mobile directions, and the unreachable-target fallback.
#include "sim/mechanism/motion.h"

#include <Eigen/Eigenvalues>

#include "sim/mechanism/direct.h"
#include "sim/mechanism/reduced.h"
#include "sim/mechanism/size_bound.h"

namespace metabench::sim::mechanism {

namespace {
constexpr double kViolationTol = 1e-7;
}

PathFollower::PathFollower(const MechanismSpec& spec, std::unique_ptr<Formulation> formulation,
                           const MotionOptions& options)
    : spec_(spec), f_(std::move(formulation)), options_(options), solver_(options.nlp) {
  y_ = f_->restPoint();
}

Eigen::MatrixXd PathFollower::mobileDirections(const HandleMobility& m) const {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(m.gram);
  const Eigen::Vector2d mu = eig.eigenvalues();  // ascending
  if (!(mu(1) > 1e-12)) return Eigen::MatrixXd(2, 0);
  if (mu(0) <= 1e-8 * mu(1)) return eig.eigenvectors().col(1);
  return Eigen::Matrix2d::Identity();
}

Eigen::Vector2d PathFollower::equilibriumForce(const Eigen::VectorXd& y, bool with_active_area) const {
  const HandleMobility m = f_->handleMobility(y, with_active_area);
  const Eigen::MatrixXd U = mobileDirections(m);
  if (U.cols() == 0) return Eigen::Vector2d::Zero();
  // gram F = projected_gradient restricted to the mobile subspace
  const Eigen::MatrixXd G = U.transpose() * m.gram * U;
  return U * G.ldlt().solve(U.transpose() * m.projected_gradient);
}

PathFollower::Solve PathFollower::energySolve(const Eigen::VectorXd& from, const Eigen::Vector2d& target,
                                              bool with_active_area, int predict) {
  Solve s;
  s.directions = mobileDirections(f_->handleMobility(from, with_active_area));
  // An eigenvector's sign is arbitrary; keep a single direction's sign from solve to solve so that the
  // warm-start multiplier of its handle row keeps its meaning.
  if (s.directions.cols() == 1 && lastDirections_.cols() == 1 &&
      s.directions.col(0).dot(lastDirections_.col(0)) < 0)
    s.directions *= -1;
  f_->setEnergyMode(s.directions, target);
  const bool warm = lambdaRows_ == s.directions.cols() && lambda_.size() == f_->numConstraints();
  Eigen::VectorXd lambda0;
  if (warm) {
    lambda0 = lambda_;
    if (predict == 2 && lambdaPrev2_.size() == lambda_.size())
      lambda0 = 3 * lambda_ - 3 * lambdaPrev_ + lambdaPrev2_;
    else if (predict >= 1 && lambdaPrev_.size() == lambda_.size())
      lambda0 = 2 * lambda_ - lambdaPrev_;
  }
  s.result = solver_.solve(*f_, from, warm ? &lambda0 : nullptr);
  if (s.result.solved) {
    lambdaPrev2_ = warm ? lambdaPrev_ : Eigen::VectorXd();
    lambdaPrev_ = warm ? lambda_ : Eigen::VectorXd();
    lambda_ = s.result.lambda;
    lambdaRows_ = static_cast<int>(s.directions.cols());
    lastDirections_ = s.directions;
  }
  return s;
}

Frame PathFollower::step(const Eigen::Vector2d& target) {
  Frame frame;
  frame.target = target;
  auto finish = [&](const Eigen::VectorXd& y) {
    yPrev2_ = yPrev_;
    yPrev_ = y_;
    y_ = y;
    frame.handle = f_->handlePosition(y_);
    frame.reached = (frame.handle - target).norm() <= options_.reach_tolerance;
    frame.energy = f_->energy(y_);
    frame.tracked.clear();
    for (const GridVertex& v : spec_.track) frame.tracked.push_back(f_->vertexPosition(y_, v));
    smoothFrames_ = frame.reached && !frame.fallback ? smoothFrames_ + 1 : 0;
    targetPrev_ = targetLast_;
    targetLast_ = target;
    return frame;
  };
  if (f_->numVariables() == 0) {  // nothing can move
    frame.converged = true;
    return finish(y_);
  }
  // F = dE/dp_handle = -U lambda_handle (Ipopt's Lagrangian is f + lambda^T g; the handle rows come last).
  // The rows were chosen at the warm start; where the handle has a single mobile direction t at the result,
  // only F . t is defined by the energy (the rest is a reaction of the structure), so F is reported as (F .
  // t) t.
  auto forceOf = [&](const Solve& s, const Eigen::VectorXd& y) -> Eigen::Vector2d {
    const Eigen::Index r = s.directions.cols();
    if (r == 0) return Eigen::Vector2d::Zero();
    Eigen::Vector2d force = -(s.directions * s.result.lambda.tail(r));
    const Eigen::MatrixXd now = mobileDirections(f_->handleMobility(y, false));
    frame.mobile_directions = static_cast<int>(now.cols());
    if (now.cols() == 1) force = now.col(0) * now.col(0).dot(force);
    if (now.cols() == 0) force.setZero();
    return force;
  };

  // Start from the previous frame, extrapolated along the path where it is sampled evenly and the last frames
  // were reached without fallback (polynomial predictor through the last two or three states). Ipopt then
  // needs fewer iterations; the fallback below always restarts from the previous frame itself.
  Eigen::VectorXd start = y_;
  int predict = 0;
  if (smoothFrames_ >= 2) {
    const Eigen::Vector2d stepNew = target - targetLast_, stepOld = targetLast_ - targetPrev_;
    if (stepOld.norm() > 0 && (stepNew - stepOld).norm() <= 0.05 * stepOld.norm()) {
      predict = smoothFrames_ >= 3 && yPrev2_.size() == y_.size() ? 2 : 1;
      start =
          predict == 2 ? Eigen::VectorXd(3 * y_ - 3 * yPrev_ + yPrev2_) : Eigen::VectorXd(2 * y_ - yPrev_);
    }
  }
  Solve held = energySolve(start, target, false, predict);
  frame.iterations += held.result.iterations;
  if (held.result.solved && held.result.max_violation <= kViolationTol &&
      (f_->handlePosition(held.result.x) - target).norm() <= options_.reach_tolerance) {
    frame.converged = true;
    frame.force = forceOf(held, held.result.x);
    return finish(held.result.x);
  }

  // Thesis 4.5.1: bring the handle as close as it can go, then minimise the energy with it held there.
  frame.fallback = true;
  f_->setDistanceMode(target);
  const NlpResult near = solver_.solve(*f_, y_, nullptr);
  frame.iterations += near.iterations;
  const bool nearOk = near.max_violation <= kViolationTol;
  const Eigen::VectorXd y1 = nearOk ? near.x : y_;
  const Eigen::Vector2d reachable = f_->handlePosition(y1);
  Solve settle = energySolve(y1, reachable, true);
  frame.iterations += settle.result.iterations;
  if (settle.result.solved && settle.result.max_violation <= kViolationTol &&
      (f_->handlePosition(settle.result.x) - reachable).norm() <= options_.reach_tolerance) {
    // Only a solved stage 1 makes `reachable` the closest reachable point; otherwise stage 2 merely settled
    // wherever stage 1 stopped, and the frame is a solver failure.
    frame.converged = near.solved;
    frame.force = forceOf(settle, settle.result.x);
    return finish(settle.result.x);
  }
  // At a singular limit of reach (e.g. fully stretched) the closest configuration is locally unique: holding
  // the handle only along its mobile directions would let it slide back, so stage 1's point is kept and the
  // force comes from the equilibrium relation there.
  frame.converged = near.solved;
  frame.force = equilibriumForce(y1, true);
  frame.mobile_directions = static_cast<int>(mobileDirections(f_->handleMobility(y1, true)).cols());
  return finish(y1);
}

std::unique_ptr<Formulation> makeFormulation(const MechanismSpec& spec, FormulationKind kind) {
  if (kind == FormulationKind::kDirect) return std::make_unique<DirectFormulation>(spec);
  return std::make_unique<ReducedFormulation>(spec);
}

MotionResult simulate(const MechanismSpec& spec, FormulationKind kind, const MotionOptions& options) {
  requireWithinSizeBound(spec, spec.name, kind == FormulationKind::kDirect);
  MotionResult out;
  {
    ReducedModel model(spec);
    out.dof = model.components();
    out.dof_anchored = model.freeComponents();
  }
  out.track = spec.track;
  PathFollower follower(spec, makeFormulation(spec, kind), options);
  for (const Eigen::Vector2d& target : spec.path) {
    out.frames.push_back(follower.step(target));
    out.solver_failures += out.frames.back().converged ? 0 : 1;
  }
  return out;
}

}  // namespace metabench::sim::mechanism
