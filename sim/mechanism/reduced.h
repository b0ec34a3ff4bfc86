// The reduced formulation (thesis 4.5): unknowns are the component vectors of the constraint graph, every
// vertex is linear in them, anchors and hole closures are eliminated as linear equalities.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "sim/mechanism/constraint_graph.h"
#include "sim/mechanism/motion.h"

namespace metabench::sim::mechanism {

// Kinematics of a mechanism in its component vectors x (2 per component, rest value (1, 0) each).
// Vertex positions are affine in x: p_v = c_v + T_v x, found by walking the grid from an anchor. Anchors
// other than the walk's start, and loops around holes (voids enclosed by cells), give linear equalities A x =
// b, which are eliminated: x = x_rest + N z with N an orthonormal basis of ker A. The unknowns of the NLP are
// z. Throws MechanismError if some cells are not connected to any anchor. Immutable after construction.
class ReducedModel {
 public:
  explicit ReducedModel(const MechanismSpec& spec);

  struct ShearPair {  // all cells whose two edge directions are the components (a, b), a < b
    int a, b;
    double stiffness;  // sum of the cells' k_i
    int cells;
  };

  const ConstraintGraph& graph() const { return graph_; }
  int components() const { return graph_.componentCount(); }
  // Independent free component vectors: components neither fixed by the anchors nor tied to another one by a
  // hole closure (the DoF left after anchoring).
  int freeComponents() const { return static_cast<int>(free_.size()); }
  int dimension() const { return static_cast<int>(N_.cols()); }
  const Eigen::MatrixXd& basis() const { return N_; }
  const Eigen::VectorXd& restState() const { return xRest_; }
  const std::vector<int>& freeList() const { return free_; }  // representatives of the free components
  const std::vector<ShearPair>& pairs() const { return pairs_; }
  Eigen::VectorXd state(const Eigen::VectorXd& z) const { return xRest_ + N_ * z; }
  // Affine map of a vertex: p = offset + map * x. Precondition: spec.hasVertex(v).
  Eigen::Vector2d offset(GridVertex v) const { return offset_.col(vertexRow(v)); }
  Eigen::Matrix<double, 2, Eigen::Dynamic> map(GridVertex v) const {
    return T_.middleRows(2 * vertexRow(v), 2);
  }
  Eigen::Vector2d position(GridVertex v, const Eigen::VectorXd& x) const {
    return offset(v) + T_.middleRows(2 * vertexRow(v), 2) * x;
  }

 private:
  int vertexRow(GridVertex v) const { return row_[static_cast<size_t>(v.i * (rows_ + 1) + v.j)]; }

  ConstraintGraph graph_;
  int rows_;
  std::vector<int> row_;  // vertex -> index into T_/offset_, -1 if absent
  Eigen::MatrixXd T_;     // 2 rows per vertex
  Eigen::Matrix2Xd offset_;
  Eigen::VectorXd xRest_;
  Eigen::MatrixXd N_;
  std::vector<int> free_;
  std::vector<int> alias_;  // component -> representative with the same vector (itself if none)
  std::vector<ShearPair> pairs_;
};

class ReducedFormulation : public Formulation {
 public:
  explicit ReducedFormulation(const MechanismSpec& spec);
  const ReducedModel& model() const { return model_; }

  int numVariables() const override { return model_.dimension(); }
  int numConstraints() const override;
  void constraintBounds(double* g_l, double* g_u) const override;
  void jacobianStructure(std::vector<int>& rows, std::vector<int>& cols) const override;
  void hessianStructure(std::vector<int>& rows, std::vector<int>& cols) const override;
  double objective(const double* z) const override;
  void gradient(const double* z, double* grad) const override;
  void constraints(const double* z, double* g) const override;
  void jacobianValues(const double* z, double* values) const override;
  void hessianValues(const double* z, double obj_factor, const double* lambda, double* values) const override;

  Eigen::VectorXd restPoint() const override { return Eigen::VectorXd::Zero(model_.dimension()); }
  Eigen::Vector2d handlePosition(const Eigen::VectorXd& z) const override { return h0_ + H_ * z; }
  HandleMobility handleMobility(const Eigen::VectorXd& z, bool with_active_area) const override;
  double energy(const Eigen::VectorXd& z) const override;
  Eigen::Vector2d vertexPosition(const Eigen::VectorXd& z, GridVertex v) const override {
    return model_.position(v, model_.state(z));
  }
  void setEnergyMode(const Eigen::MatrixXd& directions, const Eigen::Vector2d& target) override;
  void setDistanceMode(const Eigen::Vector2d& target) override;

 private:
  Eigen::MatrixXd equalityJacobian(const Eigen::VectorXd& x, bool with_active_area) const;
  Eigen::VectorXd energyGradient(const Eigen::VectorXd& z) const;

  ReducedModel model_;
  Eigen::Vector2d h0_;
  Eigen::Matrix<double, 2, Eigen::Dynamic> H_;
  bool distance_ = false;
  Eigen::MatrixXd U_;  // handle row directions (2 x r)
  Eigen::Vector2d target_ = Eigen::Vector2d::Zero();
};

}  // namespace metabench::sim::mechanism
