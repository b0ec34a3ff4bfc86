// Motion of a mechanism along its handle path: per-frame results and the two formulations (reduced, direct).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/nlp.h"

namespace metabench::sim::mechanism {

struct Frame {
  Eigen::Vector2d target = Eigen::Vector2d::Zero();  // path sample
  Eigen::Vector2d handle = Eigen::Vector2d::Zero();  // handle position reached
  bool reached = false;                              // |handle - target| <= reach tolerance
  bool fallback = false;  // the unreachable-target fallback of thesis 4.5.1 ran for this frame
  // The frame's solves ended with Ipopt status 0: the held solve, or in the fallback the distance
  // minimisation (stage 1). A frame that did not converge is a solver failure: its result is neither the
  // target nor the closest reachable point, whatever `reached` says.
  bool converged = false;
  double energy = 0;  // sum k_i (alpha_i - pi/2)^2 at the result
  // Force on the handle, dE/dp_handle along the directions the handle can move (from the multipliers of the
  // handle rows, F = -lambda); in energy units per cell length (stiffness units / cell size).
  Eigen::Vector2d force = Eigen::Vector2d::Zero();
  int mobile_directions = 0;             // rank of the handle's mobility at the result (0, 1 or 2)
  int iterations = 0;                    // Ipopt iterations of all solves of this frame
  std::vector<Eigen::Vector2d> tracked;  // positions of MechanismSpec::track, same order
};

struct MotionOptions {
  double reach_tolerance = 1e-6;  // cell units
  NlpOptions nlp;
};

// A formulation of the mechanism as an NLP in some unknowns y, with two modes: "energy" (minimise the energy
// with the handle held along given directions) and "distance" (minimise the handle's squared distance to a
// target). Implementations: ReducedFormulation (component vectors), DirectFormulation (all vertex
// coordinates).
struct HandleMobility {
  Eigen::Matrix2d gram = Eigen::Matrix2d::Zero();                // H P H^T
  Eigen::Vector2d projected_gradient = Eigen::Vector2d::Zero();  // H P grad(E)
};

class Formulation : public NlpProblem {
 public:
  virtual Eigen::VectorXd restPoint() const = 0;
  virtual Eigen::Vector2d handlePosition(const Eigen::VectorXd& y) const = 0;
  // H P H^T for the handle map H and the projector P onto the tangent space of the equality constraints at y
  // (plus the area constraints active within 1e-7 if `with_active_area`): its eigenvectors with non-zero
  // eigenvalue are the directions in which the handle can move. Also H P grad(E): at an equilibrium with the
  // handle held, P grad(E) = P H^T F, so the handle force F solves gram F = projected_gradient.
  virtual HandleMobility handleMobility(const Eigen::VectorXd& y, bool with_active_area) const = 0;
  virtual double energy(const Eigen::VectorXd& y) const = 0;
  virtual Eigen::Vector2d vertexPosition(const Eigen::VectorXd& y, GridVertex v) const = 0;
  // Energy mode: the last `directions.cols()` constraints are directions^T p_handle = directions^T target.
  virtual void setEnergyMode(const Eigen::MatrixXd& directions, const Eigen::Vector2d& target) = 0;
  virtual void setDistanceMode(const Eigen::Vector2d& target) = 0;
};

// Follows the path sample by sample, warm-starting each solve from the previous frame (extrapolated through
// the last frames where the path is sampled evenly and was followed without fallback). Per frame: the handle
// is held only along its mobile directions (eigen-analysis of handleMobility at the warm start), which keeps
// the solve well-posed for 1-DoF mechanisms whose reachable handle set is a curve; if that solve fails or
// misses the target, the two-stage fallback of thesis 4.5.1 runs (minimise the distance, then the energy with
// the handle held at the closest reachable point along its mobile directions there). Not thread-safe per
// instance; Ipopt calls take the process-wide lock.
class PathFollower {
 public:
  PathFollower(const MechanismSpec& spec, std::unique_ptr<Formulation> formulation,
               const MotionOptions& options);
  Frame step(const Eigen::Vector2d& target);
  const Eigen::VectorXd& state() const { return y_; }
  Formulation& formulation() { return *f_; }

 private:
  struct Solve {
    NlpResult result;
    Eigen::MatrixXd directions;
  };
  // `predict` 1: extrapolate the warm-start multipliers linearly, 2: quadratically (as the state).
  Solve energySolve(const Eigen::VectorXd& from, const Eigen::Vector2d& target, bool with_active_area,
                    int predict = 0);
  Eigen::MatrixXd mobileDirections(const HandleMobility& m) const;
  // The force along the mobile directions at y from the equilibrium relation (no multipliers needed).
  Eigen::Vector2d equilibriumForce(const Eigen::VectorXd& y, bool with_active_area) const;

  const MechanismSpec& spec_;
  std::unique_ptr<Formulation> f_;
  MotionOptions options_;
  NlpSolver solver_;
  Eigen::VectorXd y_;
  // Secant predictor: the state and target of the frame before, valid while the last two frames were reached
  // without fallback.
  Eigen::VectorXd yPrev_, yPrev2_;
  Eigen::Vector2d targetPrev_ = Eigen::Vector2d::Zero(), targetLast_ = Eigen::Vector2d::Zero();
  int smoothFrames_ = 0;
  Eigen::VectorXd lambdaPrev_, lambdaPrev2_;  // multipliers of the energy solves before the last one
  Eigen::VectorXd lambda_;  // multipliers of the last energy solve (for warm starts with the same structure)
  int lambdaRows_ = -1;     // handle rows of that solve
  Eigen::MatrixXd lastDirections_;  // and their directions
};

struct MotionResult {
  int dof = 0;           // constraint-graph components
  int dof_anchored = 0;  // components not fixed by the anchors
  std::vector<GridVertex> track;
  std::vector<Frame> frames;
  int solver_failures = 0;  // frames whose final solve did not converge
};

enum class FormulationKind { kReduced, kDirect };

std::unique_ptr<Formulation> makeFormulation(const MechanismSpec& spec, FormulationKind kind);
// Simulates the whole path. Throws MechanismError if the mechanism cannot be simulated (a part of it is not
// connected to any anchor, or it is beyond the size bound of size_bound.h).
MotionResult simulate(const MechanismSpec& spec, FormulationKind kind = FormulationKind::kReduced,
                      const MotionOptions& options = {});

}  // namespace metabench::sim::mechanism
