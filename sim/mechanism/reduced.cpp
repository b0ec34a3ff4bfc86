// Reduced formulation: kinematics from the constraint graph and the NLP in the eliminated unknowns.
#include "sim/mechanism/reduced.h"

#include <cmath>
#include <deque>
#include <map>

#include <Eigen/QR>
#include <Eigen/SVD>

namespace metabench::sim::mechanism {

namespace {

// Derivatives of theta(w) = atan2(w1, w0): gradient and Hessian (see README, "Energy").
inline Eigen::Vector2d thetaGrad(const Eigen::Vector2d& w) {
  return Eigen::Vector2d(-w.y(), w.x()) / w.squaredNorm();
}
inline Eigen::Matrix2d thetaHess(const Eigen::Vector2d& w) {
  const double r4 = w.squaredNorm() * w.squaredNorm();
  Eigen::Matrix2d h;
  h << 2 * w.x() * w.y(), w.y() * w.y() - w.x() * w.x(), w.y() * w.y() - w.x() * w.x(), -2 * w.x() * w.y();
  return h / r4;
}
// alpha - pi/2 of a cell whose bottom edge is x_a and whose left edge is x_b rotated by +90 degrees.
inline double shearAngle(const Eigen::Vector2d& u, const Eigen::Vector2d& v) {
  return std::atan2(u.x() * v.y() - u.y() * v.x(), u.dot(v));
}

}  // namespace

ReducedModel::ReducedModel(const MechanismSpec& spec) : graph_(spec), rows_(spec.rows) {
  const int K = graph_.componentCount();
  const int dim = 2 * K;
  std::vector<GridVertex> verts = spec.vertices();
  row_.assign(static_cast<size_t>((spec.cols + 1) * (spec.rows + 1)), -1);
  for (size_t k = 0; k < verts.size(); ++k)
    row_[static_cast<size_t>(verts[k].i * (rows_ + 1) + verts[k].j)] = int(k);
  T_ = Eigen::MatrixXd::Zero(2 * static_cast<Eigen::Index>(verts.size()), dim);
  offset_ = Eigen::Matrix2Xd::Zero(2, static_cast<Eigen::Index>(verts.size()));
  xRest_ = Eigen::VectorXd::Zero(dim);
  for (int c = 0; c < K; ++c) xRest_(2 * c) = 1.0;

  // Edge coefficient block: horizontal edges are x_c, vertical edges R90 x_c.
  auto addEdge = [&](Eigen::Ref<Eigen::MatrixXd> rows2, int comp, bool horizontal, double sign) {
    if (horizontal) {
      rows2(0, 2 * comp) += sign;
      rows2(1, 2 * comp + 1) += sign;
    } else {
      rows2(0, 2 * comp + 1) -= sign;
      rows2(1, 2 * comp) += sign;
    }
  };
  std::vector<Eigen::MatrixXd> eqRows;
  std::vector<Eigen::Vector2d> eqRhs;
  std::vector<bool> visited(verts.size(), false);
  std::vector<bool> isAnchor(row_.size(), false);
  for (const GridVertex& a : spec.anchors) isAnchor[static_cast<size_t>(a.i * (rows_ + 1) + a.j)] = true;

  struct Nb {
    GridVertex w;
    int comp;
    bool horizontal;
    double sign;
  };
  auto neighbours = [&](GridVertex v) {
    std::vector<Nb> out;
    if (int c = graph_.horizontalComponent(v.i, v.j); c >= 0) out.push_back({{v.i + 1, v.j}, c, true, 1});
    if (int c = graph_.horizontalComponent(v.i - 1, v.j); c >= 0)
      out.push_back({{v.i - 1, v.j}, c, true, -1});
    if (int c = graph_.verticalComponent(v.i, v.j); c >= 0) out.push_back({{v.i, v.j + 1}, c, false, 1});
    if (int c = graph_.verticalComponent(v.i, v.j - 1); c >= 0) out.push_back({{v.i, v.j - 1}, c, false, -1});
    return out;
  };
  // Walk every connected part from its first anchor. A non-tree edge closes a loop: its equation is
  // identically satisfied around single cells and gives a real (linear) closure constraint around holes.
  for (const GridVertex& root : spec.anchors) {
    const int r0 = vertexRow(root);
    if (visited[static_cast<size_t>(r0)]) continue;
    visited[static_cast<size_t>(r0)] = true;
    offset_.col(r0) = Eigen::Vector2d(root.i, root.j);
    std::deque<GridVertex> queue{root};
    std::vector<std::pair<GridVertex, Nb>> nonTree;
    std::vector<int> order;
    while (!queue.empty()) {
      GridVertex v = queue.front();
      queue.pop_front();
      const int rv = vertexRow(v);
      for (const Nb& nb : neighbours(v)) {
        const int rw = vertexRow(nb.w);
        if (!visited[static_cast<size_t>(rw)]) {
          visited[static_cast<size_t>(rw)] = true;
          T_.middleRows(2 * rw, 2) = T_.middleRows(2 * rv, 2);
          addEdge(T_.middleRows(2 * rw, 2), nb.comp, nb.horizontal, nb.sign);
          offset_.col(rw) = offset_.col(rv);
          queue.push_back(nb.w);
        } else {
          nonTree.push_back({v, nb});
        }
      }
    }
    for (const auto& [v, nb] : nonTree) {
      Eigen::MatrixXd row = T_.middleRows(2 * vertexRow(v), 2) - T_.middleRows(2 * vertexRow(nb.w), 2);
      addEdge(row, nb.comp, nb.horizontal, nb.sign);
      if (row.cwiseAbs().maxCoeff() > 0.5) {  // integer coefficients: exact test
        eqRows.push_back(row);
        eqRhs.push_back(Eigen::Vector2d::Zero());
      }
    }
  }
  for (size_t k = 0; k < verts.size(); ++k)
    if (!visited[k])
      throw MechanismError(spec.name + ": the cells at vertex [" + std::to_string(verts[k].i) + ", " +
                           std::to_string(verts[k].j) + "] are not connected to any anchor");
  for (const GridVertex& a : spec.anchors) {
    const int ra = vertexRow(a);
    Eigen::MatrixXd row = T_.middleRows(2 * ra, 2);
    Eigen::Vector2d rhs = Eigen::Vector2d(a.i, a.j) - offset_.col(ra);
    if (row.cwiseAbs().maxCoeff() > 0.5 || rhs.norm() > 0) {
      eqRows.push_back(row);
      eqRhs.push_back(rhs);
    }
  }

  if (eqRows.empty()) {
    N_ = Eigen::MatrixXd::Identity(dim, dim);
  } else {
    Eigen::MatrixXd A(2 * static_cast<Eigen::Index>(eqRows.size()), dim);
    for (size_t k = 0; k < eqRows.size(); ++k) A.middleRows(2 * static_cast<Eigen::Index>(k), 2) = eqRows[k];
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
    const auto& s = svd.singularValues();
    int rank = 0;
    for (Eigen::Index k = 0; k < s.size(); ++k)
      if (s(k) > 1e-9 * std::max(1.0, s(0))) ++rank;
    N_ = svd.matrixV().rightCols(dim - rank);
  }
  // A component is fixed if the equalities determine it. A hole closure can tie two components to the same
  // vector (x_e = x_b); the later one is then an alias, so that no unit-length or area row is duplicated
  // (duplicate rows would break Ipopt's constraint qualification).
  std::vector<bool> fixed(static_cast<size_t>(K));
  alias_.assign(static_cast<size_t>(K), -1);
  for (int c = 0; c < K; ++c) {
    fixed[static_cast<size_t>(c)] = N_.middleRows(2 * c, 2).norm() < 1e-9;
    alias_[static_cast<size_t>(c)] = c;
    if (fixed[static_cast<size_t>(c)]) continue;
    for (int d : free_)
      if ((N_.middleRows(2 * c, 2) - N_.middleRows(2 * d, 2)).norm() < 1e-9) {
        alias_[static_cast<size_t>(c)] = d;
        break;
      }
    if (alias_[static_cast<size_t>(c)] == c) free_.push_back(c);
  }
  std::map<std::pair<int, int>, ShearPair> pairs;
  for (int j = 0; j < spec.rows; ++j)
    for (int i = 0; i < spec.cols; ++i) {
      if (!graph_.canShear(i, j)) continue;
      int a = alias_[static_cast<size_t>(graph_.bottomComponent(i, j))];
      int b = alias_[static_cast<size_t>(graph_.leftComponent(i, j))];
      if (a == b || (fixed[static_cast<size_t>(a)] && fixed[static_cast<size_t>(b)])) continue;
      auto [it, inserted] = pairs.try_emplace({std::min(a, b), std::max(a, b)},
                                              ShearPair{std::min(a, b), std::max(a, b), 0.0, 0});
      it->second.stiffness += spec.stiffness[static_cast<size_t>(j * spec.cols + i)];
      it->second.cells += 1;
    }
  for (auto& [key, p] : pairs) pairs_.push_back(p);
}

// ---------------------------------------------------------------------------------------------------------------

ReducedFormulation::ReducedFormulation(const MechanismSpec& spec) : model_(spec) {
  h0_ = model_.position(spec.handle, model_.restState());
  H_ = model_.map(spec.handle) * model_.basis();
  U_.resize(2, 0);
}

int ReducedFormulation::numConstraints() const {
  return model_.freeComponents() + static_cast<int>(model_.pairs().size()) + (distance_ ? 0 : int(U_.cols()));
}

void ReducedFormulation::constraintBounds(double* g_l, double* g_u) const {
  int k = 0;
  for (size_t c = 0; c < model_.freeList().size(); ++c, ++k) g_l[k] = g_u[k] = 1.0;  // |x_c|^2 = 1
  for (size_t p = 0; p < model_.pairs().size(); ++p, ++k) {  // positive area: x_a . x_b > 0
    g_l[k] = 0.0;
    g_u[k] = 2e19;
  }
  if (!distance_)
    for (Eigen::Index r = 0; r < U_.cols(); ++r, ++k) g_l[k] = g_u[k] = U_.col(r).dot(target_ - h0_);
}

void ReducedFormulation::jacobianStructure(std::vector<int>& rows, std::vector<int>& cols) const {
  const int n = numVariables(), m = numConstraints();
  rows.clear();
  cols.clear();
  for (int r = 0; r < m; ++r)
    for (int c = 0; c < n; ++c) {
      rows.push_back(r);
      cols.push_back(c);
    }
}

void ReducedFormulation::hessianStructure(std::vector<int>& rows, std::vector<int>& cols) const {
  const int n = numVariables();
  rows.clear();
  cols.clear();
  for (int r = 0; r < n; ++r)
    for (int c = 0; c <= r; ++c) {
      rows.push_back(r);
      cols.push_back(c);
    }
}

double ReducedFormulation::energy(const Eigen::VectorXd& z) const {
  const Eigen::VectorXd x = model_.state(z);
  double e = 0;
  for (const auto& p : model_.pairs()) {
    const double phi = shearAngle(x.segment<2>(2 * p.a), x.segment<2>(2 * p.b));
    e += p.stiffness * phi * phi;
  }
  return e;
}

double ReducedFormulation::objective(const double* zp) const {
  Eigen::Map<const Eigen::VectorXd> z(zp, numVariables());
  if (distance_) return 0.5 * (handlePosition(z) - target_).squaredNorm();
  return energy(z);
}

void ReducedFormulation::gradient(const double* zp, double* grad) const {
  const int n = numVariables();
  Eigen::Map<const Eigen::VectorXd> z(zp, n);
  Eigen::Map<Eigen::VectorXd> g(grad, n);
  if (distance_)
    g = H_.transpose() * (handlePosition(z) - target_);
  else
    g = energyGradient(z);
}

Eigen::VectorXd ReducedFormulation::energyGradient(const Eigen::VectorXd& z) const {
  const Eigen::VectorXd x = model_.state(z);
  Eigen::VectorXd gx = Eigen::VectorXd::Zero(x.size());
  for (const auto& p : model_.pairs()) {
    const Eigen::Vector2d u = x.segment<2>(2 * p.a), v = x.segment<2>(2 * p.b);
    const double phi = shearAngle(u, v);
    gx.segment<2>(2 * p.a) -= 2 * p.stiffness * phi * thetaGrad(u);
    gx.segment<2>(2 * p.b) += 2 * p.stiffness * phi * thetaGrad(v);
  }
  return model_.basis().transpose() * gx;
}

void ReducedFormulation::constraints(const double* zp, double* g) const {
  Eigen::Map<const Eigen::VectorXd> z(zp, numVariables());
  const Eigen::VectorXd x = model_.state(z);
  int k = 0;
  for (int c : model_.freeList()) g[k++] = x.segment<2>(2 * c).squaredNorm();
  for (const auto& p : model_.pairs()) g[k++] = x.segment<2>(2 * p.a).dot(x.segment<2>(2 * p.b));
  if (!distance_) {
    const Eigen::Vector2d h = H_ * z;
    for (Eigen::Index r = 0; r < U_.cols(); ++r) g[k++] = U_.col(r).dot(h);
  }
}

Eigen::MatrixXd ReducedFormulation::equalityJacobian(const Eigen::VectorXd& x, bool with_active_area) const {
  const Eigen::MatrixXd& N = model_.basis();
  std::vector<Eigen::VectorXd> rows;
  for (int c : model_.freeList())
    rows.push_back(2 * N.middleRows(2 * c, 2).transpose() * x.segment<2>(2 * c));
  if (with_active_area)
    for (const auto& p : model_.pairs()) {
      if (x.segment<2>(2 * p.a).dot(x.segment<2>(2 * p.b)) > 1e-7) continue;
      rows.push_back(N.middleRows(2 * p.a, 2).transpose() * x.segment<2>(2 * p.b) +
                     N.middleRows(2 * p.b, 2).transpose() * x.segment<2>(2 * p.a));
    }
  Eigen::MatrixXd J(static_cast<Eigen::Index>(rows.size()), N.cols());
  for (size_t r = 0; r < rows.size(); ++r) J.row(static_cast<Eigen::Index>(r)) = rows[r].transpose();
  return J;
}

void ReducedFormulation::jacobianValues(const double* zp, double* values) const {
  const int n = numVariables();
  Eigen::Map<const Eigen::VectorXd> z(zp, n);
  const Eigen::VectorXd x = model_.state(z);
  const Eigen::MatrixXd& N = model_.basis();
  Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J(values,
                                                                                       numConstraints(), n);
  int k = 0;
  for (int c : model_.freeList()) J.row(k++) = 2 * x.segment<2>(2 * c).transpose() * N.middleRows(2 * c, 2);
  for (const auto& p : model_.pairs())
    J.row(k++) = x.segment<2>(2 * p.b).transpose() * N.middleRows(2 * p.a, 2) +
                 x.segment<2>(2 * p.a).transpose() * N.middleRows(2 * p.b, 2);
  if (!distance_)
    for (Eigen::Index r = 0; r < U_.cols(); ++r) J.row(k++) = U_.col(r).transpose() * H_;
}

void ReducedFormulation::hessianValues(const double* zp, double obj_factor, const double* lambda,
                                       double* values) const {
  const int n = numVariables();
  Eigen::Map<const Eigen::VectorXd> z(zp, n);
  const Eigen::VectorXd x = model_.state(z);
  const Eigen::MatrixXd& N = model_.basis();
  Eigen::MatrixXd Hz;
  if (distance_) {
    Hz = obj_factor * H_.transpose() * H_;
  } else {
    Eigen::MatrixXd Hx = Eigen::MatrixXd::Zero(x.size(), x.size());
    for (const auto& p : model_.pairs()) {
      const Eigen::Vector2d u = x.segment<2>(2 * p.a), v = x.segment<2>(2 * p.b);
      const double phi = shearAngle(u, v);
      Eigen::Vector4d g;
      g << -thetaGrad(u), thetaGrad(v);
      Eigen::Matrix4d h = g * g.transpose();
      h.topLeftCorner<2, 2>() -= phi * thetaHess(u);
      h.bottomRightCorner<2, 2>() += phi * thetaHess(v);
      h *= 2 * p.stiffness * obj_factor;
      Hx.block<2, 2>(2 * p.a, 2 * p.a) += h.topLeftCorner<2, 2>();
      Hx.block<2, 2>(2 * p.a, 2 * p.b) += h.topRightCorner<2, 2>();
      Hx.block<2, 2>(2 * p.b, 2 * p.a) += h.bottomLeftCorner<2, 2>();
      Hx.block<2, 2>(2 * p.b, 2 * p.b) += h.bottomRightCorner<2, 2>();
    }
    int k = 0;
    for (int c : model_.freeList()) Hx.block<2, 2>(2 * c, 2 * c).diagonal().array() += 2 * lambda[k++];
    for (const auto& p : model_.pairs()) {
      const double l = lambda[k++];
      Hx.block<2, 2>(2 * p.a, 2 * p.b).diagonal().array() += l;
      Hx.block<2, 2>(2 * p.b, 2 * p.a).diagonal().array() += l;
    }
    Hz = N.transpose() * Hx * N;
  }
  if (distance_) {  // constraint curvature still enters in distance mode
    Eigen::MatrixXd Hx = Eigen::MatrixXd::Zero(x.size(), x.size());
    int k = 0;
    for (int c : model_.freeList()) Hx.block<2, 2>(2 * c, 2 * c).diagonal().array() += 2 * lambda[k++];
    for (const auto& p : model_.pairs()) {
      const double l = lambda[k++];
      Hx.block<2, 2>(2 * p.a, 2 * p.b).diagonal().array() += l;
      Hx.block<2, 2>(2 * p.b, 2 * p.a).diagonal().array() += l;
    }
    Hz += N.transpose() * Hx * N;
  }
  int k = 0;
  for (int r = 0; r < n; ++r)
    for (int c = 0; c <= r; ++c) values[k++] = Hz(r, c);
}

HandleMobility ReducedFormulation::handleMobility(const Eigen::VectorXd& z, bool with_active_area) const {
  const Eigen::MatrixXd J = equalityJacobian(model_.state(z), with_active_area);
  Eigen::MatrixXd HP = H_;
  if (J.rows() > 0) {
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(J.transpose());
    qr.setThreshold(1e-10);
    const Eigen::Index rank = qr.rank();
    Eigen::MatrixXd Q = qr.householderQ() * Eigen::MatrixXd::Identity(J.cols(), rank);
    HP = H_ - (H_ * Q) * Q.transpose();
  }
  HandleMobility m;
  m.gram = HP * HP.transpose();
  m.projected_gradient = HP * energyGradient(z);
  return m;
}

void ReducedFormulation::setEnergyMode(const Eigen::MatrixXd& directions, const Eigen::Vector2d& target) {
  distance_ = false;
  U_ = directions;
  target_ = target;
}

void ReducedFormulation::setDistanceMode(const Eigen::Vector2d& target) {
  distance_ = true;
  U_.resize(2, 0);
  target_ = target;
}

}  // namespace metabench::sim::mechanism
