// The direct formulation: every free vertex coordinate is an unknown; edge lengths, parallel opposite edges
// and right angles of rigid cells are explicit constraints. The reference and baseline for the reduced one.
#pragma once

#include <array>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "sim/mechanism/motion.h"

namespace metabench::sim::mechanism {

// Anchored vertices are constants (not unknowns). Explicit equalities are redundant in general (four unit
// sides already make a rhombus; rigid cells along a cycle of rows and columns imply each other's right
// angle), and redundant rows break Ipopt's constraint qualification, so construction keeps a maximal linearly
// independent subset of them, chosen by a column-pivoted QR of the constraint Jacobian at rest. Construction
// is O(n^2 m) in dense algebra: intended for grids up to about 16 x 16. Throws MechanismError for unanchored
// parts.
class DirectFormulation : public Formulation {
 public:
  explicit DirectFormulation(const MechanismSpec& spec);

  int candidateEqualities() const { return candidates_; }
  int keptEqualities() const { return static_cast<int>(equalities_.size()); }

  int numVariables() const override { return n_; }
  int numConstraints() const override;
  void constraintBounds(double* g_l, double* g_u) const override;
  void jacobianStructure(std::vector<int>& rows, std::vector<int>& cols) const override;
  void hessianStructure(std::vector<int>& rows, std::vector<int>& cols) const override;
  double objective(const double* y) const override;
  void gradient(const double* y, double* grad) const override;
  void constraints(const double* y, double* g) const override;
  void jacobianValues(const double* y, double* values) const override;
  void hessianValues(const double* y, double obj_factor, const double* lambda, double* values) const override;

  Eigen::VectorXd restPoint() const override { return rest_; }
  Eigen::Vector2d handlePosition(const Eigen::VectorXd& y) const override;
  HandleMobility handleMobility(const Eigen::VectorXd& y, bool with_active_area) const override;
  double energy(const Eigen::VectorXd& y) const override;
  Eigen::Vector2d vertexPosition(const Eigen::VectorXd& y, GridVertex v) const override;
  void setEnergyMode(const Eigen::MatrixXd& directions, const Eigen::Vector2d& target) override;
  void setDistanceMode(const Eigen::Vector2d& target) override;

  // A bilinear constraint B(d1, d2) = d1^T M d2 with d1 = p[1] - p[0], d2 = p[3] - p[2] (M = I: dot product,
  // M = [[0, 1], [-1, 0]]: cross product). Lengths, parallelism, right angles and areas all have this form.
  struct Bilinear {
    std::array<int, 4> point;  // vertex ids
    bool cross;
  };
  // Energy term k (alpha - pi/2)^2 of a cell with corner p00 and neighbours p10 (bottom edge), p01 (left
  // edge).
  struct AngleTerm {
    std::array<int, 3> point;
    double stiffness;
  };

 private:
  struct Scatter {  // precomputed sparsity of one term: local coordinate -> Jacobian entry, local pairs ->
                    // Hessian
    std::vector<std::pair<int, int>> jac;  // (local coordinate, Jacobian value index)
    std::vector<std::array<int, 3>> hess;  // (local a, local b, Hessian value index)
  };
  Eigen::Vector2d point(const double* y, int vertex) const;
  int var(int vertex, int d) const {
    return varOf_[static_cast<size_t>(vertex)] < 0 ? -1 : varOf_[static_cast<size_t>(vertex)] + d;
  }
  void buildStructure();
  void energyGradient(const double* y, double* grad) const;
  Eigen::SparseMatrix<double> equalityJacobian(const Eigen::VectorXd& y, bool with_active_area) const;

  int rows_;
  std::vector<GridVertex> verts_;
  std::vector<int> vertexId_;  // (i * (rows + 1) + j) -> id
  std::vector<int> varOf_;     // id -> first variable index or -1 (anchored)
  std::vector<Eigen::Vector2d> restPos_;
  int n_ = 0;
  Eigen::VectorXd rest_;
  int handle_;
  int candidates_ = 0;
  std::vector<Bilinear> equalities_, areas_;
  std::vector<AngleTerm> angles_;
  bool distance_ = false;
  Eigen::MatrixXd U_;
  Eigen::Vector2d target_ = Eigen::Vector2d::Zero();
  // structure of the current mode
  std::vector<int> jr_, jc_, hr_, hc_;
  std::vector<Scatter> eqScatter_, areaScatter_, angleScatter_;
  Scatter handleScatter_;  // distance objective / handle rows
};

}  // namespace metabench::sim::mechanism
