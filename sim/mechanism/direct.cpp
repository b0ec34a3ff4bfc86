// Direct full-vertex formulation with explicit constraints (reference and benchmark baseline).
#include "sim/mechanism/direct.h"

#include <cmath>
#include <map>
#include <numbers>

#include <Eigen/QR>
#include <Eigen/SparseLU>

#include "sim/mechanism/reduced.h"

namespace metabench::sim::mechanism {

namespace {

const Eigen::Matrix2d kCross = (Eigen::Matrix2d() << 0, 1, -1, 0).finished();

inline Eigen::Vector2d thetaGrad(const Eigen::Vector2d& w) {
  return Eigen::Vector2d(-w.y(), w.x()) / w.squaredNorm();
}
inline Eigen::Matrix2d thetaHess(const Eigen::Vector2d& w) {
  const double r4 = w.squaredNorm() * w.squaredNorm();
  Eigen::Matrix2d h;
  h << 2 * w.x() * w.y(), w.y() * w.y() - w.x() * w.x(), w.y() * w.y() - w.x() * w.x(), -2 * w.x() * w.y();
  return h / r4;
}

struct Local8 {
  double value;
  Eigen::Matrix<double, 8, 1> grad;
  Eigen::Matrix<double, 8, 8> hess;
};

// Value, local gradient and Hessian of d1^T M d2 in the 4 points' coordinates.
Local8 evalBilinear(const std::array<Eigen::Vector2d, 4>& p, bool cross, bool want_hess) {
  const Eigen::Matrix2d M = cross ? kCross : Eigen::Matrix2d::Identity();
  const Eigen::Vector2d d1 = p[1] - p[0], d2 = p[3] - p[2];
  Local8 out;
  out.value = d1.dot(M * d2);
  out.grad.setZero();
  out.grad.segment<2>(2) += M * d2;
  out.grad.segment<2>(0) -= M * d2;
  out.grad.segment<2>(6) += M.transpose() * d1;
  out.grad.segment<2>(4) -= M.transpose() * d1;
  if (want_hess) {
    out.hess.setZero();
    const double s[4] = {-1, 1, -1, 1};
    for (int i = 0; i < 2; ++i)
      for (int j = 2; j < 4; ++j) {
        out.hess.block<2, 2>(2 * i, 2 * j) += s[i] * s[j] * M;
        out.hess.block<2, 2>(2 * j, 2 * i) += s[i] * s[j] * M.transpose();
      }
  }
  return out;
}

}  // namespace

DirectFormulation::DirectFormulation(const MechanismSpec& spec) : rows_(spec.rows) {
  ReducedModel connectivity(spec);  // validates that every part is anchored (same error as the reduced model)
  (void)connectivity;
  verts_ = spec.vertices();
  vertexId_.assign(static_cast<size_t>((spec.cols + 1) * (spec.rows + 1)), -1);
  for (size_t k = 0; k < verts_.size(); ++k)
    vertexId_[static_cast<size_t>(verts_[k].i * (rows_ + 1) + verts_[k].j)] = static_cast<int>(k);
  auto id = [&](int i, int j) { return vertexId_[static_cast<size_t>(i * (rows_ + 1) + j)]; };
  varOf_.assign(verts_.size(), 0);
  for (const GridVertex& a : spec.anchors) varOf_[static_cast<size_t>(id(a.i, a.j))] = -1;
  std::vector<double> rest;
  for (size_t k = 0; k < verts_.size(); ++k) {
    restPos_.emplace_back(verts_[k].i, verts_[k].j);
    if (varOf_[k] < 0) continue;
    varOf_[k] = n_;
    n_ += 2;
    rest.push_back(verts_[k].i);
    rest.push_back(verts_[k].j);
  }
  rest_ = Eigen::Map<Eigen::VectorXd>(rest.data(), n_);
  handle_ = id(spec.handle.i, spec.handle.j);

  // Candidate equalities: every edge has unit length, opposite edges of every cell are parallel, rigid cells
  // keep a right angle. Every cell keeps a positive area; every cell contributes k (alpha - pi/2)^2.
  std::vector<Bilinear> candidates;
  for (int j = 0; j <= spec.rows; ++j)
    for (int i = 0; i <= spec.cols; ++i) {
      if (i < spec.cols && (spec.solid(i, j) || spec.solid(i, j - 1)))
        candidates.push_back({{id(i, j), id(i + 1, j), id(i, j), id(i + 1, j)}, false});
      if (j < spec.rows && (spec.solid(i, j) || spec.solid(i - 1, j)))
        candidates.push_back({{id(i, j), id(i, j + 1), id(i, j), id(i, j + 1)}, false});
    }
  for (int j = 0; j < spec.rows; ++j)
    for (int i = 0; i < spec.cols; ++i) {
      if (!spec.solid(i, j)) continue;
      const int p00 = id(i, j), p10 = id(i + 1, j), p01 = id(i, j + 1), p11 = id(i + 1, j + 1);
      candidates.push_back({{p00, p10, p01, p11}, true});  // bottom x top = 0
      candidates.push_back({{p00, p01, p10, p11}, true});  // left x right = 0
      if (spec.cell(i, j) == CellType::kRigid) candidates.push_back({{p00, p10, p00, p01}, false});
      areas_.push_back({{p00, p10, p00, p01}, true});
      angles_.push_back({{p00, p10, p01}, spec.stiffness[static_cast<size_t>(j * spec.cols + i)]});
    }
  candidates_ = static_cast<int>(candidates.size());

  // Keep a maximal independent subset (rank-revealing QR of J^T at rest).
  if (n_ > 0 && !candidates.empty()) {
    Eigen::MatrixXd Jt = Eigen::MatrixXd::Zero(n_, static_cast<Eigen::Index>(candidates.size()));
    for (size_t r = 0; r < candidates.size(); ++r) {
      std::array<Eigen::Vector2d, 4> p;
      for (int s = 0; s < 4; ++s)
        p[static_cast<size_t>(s)] =
            restPos_[static_cast<size_t>(candidates[r].point[static_cast<size_t>(s)])];
      const Local8 l = evalBilinear(p, candidates[r].cross, false);
      for (int a = 0; a < 8; ++a) {
        const int v = var(candidates[r].point[static_cast<size_t>(a / 2)], a % 2);
        if (v >= 0) Jt(v, static_cast<Eigen::Index>(r)) += l.grad(a);
      }
    }
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(Jt);
    qr.setThreshold(1e-9);
    const Eigen::Index rank = qr.rank();
    std::vector<int> keep;
    for (Eigen::Index k = 0; k < rank; ++k) keep.push_back(qr.colsPermutation().indices()(k));
    std::sort(keep.begin(), keep.end());
    for (int k : keep) equalities_.push_back(candidates[static_cast<size_t>(k)]);
  }
  U_.resize(2, 0);
  buildStructure();
}

void DirectFormulation::buildStructure() {
  std::map<std::pair<int, int>, int> hIndex;
  auto hess = [&](int va, int vb) {
    auto key = std::make_pair(std::max(va, vb), std::min(va, vb));
    auto [it, inserted] = hIndex.try_emplace(key, static_cast<int>(hIndex.size()));
    return it->second;
  };
  jr_.clear();
  jc_.clear();
  int row = 0;
  auto scatterFor = [&](const int* points, int slots, bool with_jac) {
    Scatter s;
    std::map<int, int> rowVars;
    for (int a = 0; a < 2 * slots; ++a) {
      const int va = var(points[a / 2], a % 2);
      if (va < 0) continue;
      if (with_jac) {
        auto [it, inserted] = rowVars.try_emplace(va, static_cast<int>(jr_.size()));
        if (inserted) {
          jr_.push_back(row);
          jc_.push_back(va);
        }
        s.jac.push_back({a, it->second});
      }
      for (int b = 0; b < 2 * slots; ++b) {
        const int vb = var(points[b / 2], b % 2);
        if (vb < 0 || vb > va) continue;
        s.hess.push_back({a, b, hess(va, vb)});
      }
    }
    return s;
  };
  eqScatter_.clear();
  areaScatter_.clear();
  angleScatter_.clear();
  for (const auto& e : equalities_) {
    eqScatter_.push_back(scatterFor(e.point.data(), 4, true));
    ++row;
  }
  for (const auto& a : areas_) {
    areaScatter_.push_back(scatterFor(a.point.data(), 4, true));
    ++row;
  }
  for (const auto& t : angles_) angleScatter_.push_back(scatterFor(t.point.data(), 3, false));
  handleScatter_ = scatterFor(&handle_, 1, false);
  if (!distance_) {
    for (Eigen::Index r = 0; r < U_.cols(); ++r, ++row)
      for (int d = 0; d < 2; ++d)
        if (var(handle_, d) >= 0) {
          jr_.push_back(row);
          jc_.push_back(var(handle_, d));
        }
  }
  hr_.assign(hIndex.size(), 0);
  hc_.assign(hIndex.size(), 0);
  for (const auto& [key, k] : hIndex) {
    hr_[static_cast<size_t>(k)] = key.first;
    hc_[static_cast<size_t>(k)] = key.second;
  }
}

Eigen::Vector2d DirectFormulation::point(const double* y, int vertex) const {
  const int v = varOf_[static_cast<size_t>(vertex)];
  return v < 0 ? restPos_[static_cast<size_t>(vertex)] : Eigen::Vector2d(y[v], y[v + 1]);
}

int DirectFormulation::numConstraints() const {
  return static_cast<int>(equalities_.size() + areas_.size()) + (distance_ ? 0 : static_cast<int>(U_.cols()));
}

void DirectFormulation::constraintBounds(double* g_l, double* g_u) const {
  int k = 0;
  for (const auto& e : equalities_) {
    // lengths: |d|^2 = 1; parallel (cross) and right angle (dot of different edges): 0
    const bool length = !e.cross && e.point[0] == e.point[2] && e.point[1] == e.point[3];
    g_l[k] = g_u[k] = length ? 1.0 : 0.0;
    ++k;
  }
  for (size_t a = 0; a < areas_.size(); ++a, ++k) {
    g_l[k] = 0.0;
    g_u[k] = 2e19;
  }
  if (!distance_)
    for (Eigen::Index r = 0; r < U_.cols(); ++r, ++k) g_l[k] = g_u[k] = U_.col(r).dot(target_);
}

void DirectFormulation::jacobianStructure(std::vector<int>& rows, std::vector<int>& cols) const {
  rows = jr_;
  cols = jc_;
}

void DirectFormulation::hessianStructure(std::vector<int>& rows, std::vector<int>& cols) const {
  rows = hr_;
  cols = hc_;
}

Eigen::Vector2d DirectFormulation::handlePosition(const Eigen::VectorXd& y) const {
  return point(y.data(), handle_);
}

Eigen::Vector2d DirectFormulation::vertexPosition(const Eigen::VectorXd& y, GridVertex v) const {
  return point(y.data(), vertexId_[static_cast<size_t>(v.i * (rows_ + 1) + v.j)]);
}

namespace {
// alpha - pi/2 and its derivatives in (p00, p10, p01).
struct AngleLocal {
  double phi;
  Eigen::Matrix<double, 6, 1> grad;
  Eigen::Matrix<double, 6, 6> hess;
};
AngleLocal evalAngle(const Eigen::Vector2d& p00, const Eigen::Vector2d& p10, const Eigen::Vector2d& p01,
                     bool want_hess) {
  const Eigen::Vector2d b = p10 - p00, l = p01 - p00;
  AngleLocal out;
  out.phi = std::atan2(b.x() * l.y() - b.y() * l.x(), b.dot(l)) - std::numbers::pi / 2;
  Eigen::Vector4d g;  // in (b, l)
  g << -thetaGrad(b), thetaGrad(l);
  Eigen::Matrix<double, 4, 6> D = Eigen::Matrix<double, 4, 6>::Zero();
  D.block<2, 2>(0, 0) = -Eigen::Matrix2d::Identity();
  D.block<2, 2>(0, 2) = Eigen::Matrix2d::Identity();
  D.block<2, 2>(2, 0) = -Eigen::Matrix2d::Identity();
  D.block<2, 2>(2, 4) = Eigen::Matrix2d::Identity();
  out.grad = D.transpose() * g;
  if (want_hess) {
    Eigen::Matrix4d h = Eigen::Matrix4d::Zero();
    h.topLeftCorner<2, 2>() = -thetaHess(b);
    h.bottomRightCorner<2, 2>() = thetaHess(l);
    out.hess = D.transpose() * h * D;
  }
  return out;
}
}  // namespace

double DirectFormulation::energy(const Eigen::VectorXd& y) const {
  double e = 0;
  for (const auto& t : angles_) {
    const AngleLocal a = evalAngle(point(y.data(), t.point[0]), point(y.data(), t.point[1]),
                                   point(y.data(), t.point[2]), false);
    e += t.stiffness * a.phi * a.phi;
  }
  return e;
}

double DirectFormulation::objective(const double* y) const {
  if (distance_) return 0.5 * (point(y, handle_) - target_).squaredNorm();
  return energy(Eigen::Map<const Eigen::VectorXd>(y, n_));
}

void DirectFormulation::gradient(const double* y, double* grad) const {
  std::fill(grad, grad + n_, 0.0);
  if (distance_) {
    const Eigen::Vector2d d = point(y, handle_) - target_;
    for (int k = 0; k < 2; ++k)
      if (var(handle_, k) >= 0) grad[var(handle_, k)] += d(k);
    return;
  }
  energyGradient(y, grad);
}

void DirectFormulation::energyGradient(const double* y, double* grad) const {
  std::fill(grad, grad + n_, 0.0);
  for (const auto& t : angles_) {
    const AngleLocal a = evalAngle(point(y, t.point[0]), point(y, t.point[1]), point(y, t.point[2]), false);
    for (int k = 0; k < 6; ++k) {
      const int v = var(t.point[static_cast<size_t>(k / 2)], k % 2);
      if (v >= 0) grad[v] += 2 * t.stiffness * a.phi * a.grad(k);
    }
  }
}

void DirectFormulation::constraints(const double* y, double* g) const {
  int k = 0;
  auto eval = [&](const Bilinear& b) {
    std::array<Eigen::Vector2d, 4> p;
    for (int s = 0; s < 4; ++s) p[static_cast<size_t>(s)] = point(y, b.point[static_cast<size_t>(s)]);
    return evalBilinear(p, b.cross, false).value;
  };
  for (const auto& e : equalities_) g[k++] = eval(e);
  for (const auto& a : areas_) g[k++] = eval(a);
  if (!distance_) {
    const Eigen::Vector2d h = point(y, handle_);
    for (Eigen::Index r = 0; r < U_.cols(); ++r) g[k++] = U_.col(r).dot(h);
  }
}

void DirectFormulation::jacobianValues(const double* y, double* values) const {
  std::fill(values, values + jr_.size(), 0.0);
  auto fill = [&](const Bilinear& b, const Scatter& s) {
    std::array<Eigen::Vector2d, 4> p;
    for (int q = 0; q < 4; ++q) p[static_cast<size_t>(q)] = point(y, b.point[static_cast<size_t>(q)]);
    const Local8 l = evalBilinear(p, b.cross, false);
    for (const auto& [a, idx] : s.jac) values[idx] += l.grad(a);
  };
  for (size_t k = 0; k < equalities_.size(); ++k) fill(equalities_[k], eqScatter_[k]);
  for (size_t k = 0; k < areas_.size(); ++k) fill(areas_[k], areaScatter_[k]);
  if (!distance_) {
    // handle rows come last in jr_/jc_, in row order, d = 0 then 1 for the free handle coordinates
    size_t idx = jr_.size() - static_cast<size_t>(U_.cols()) *
                                  static_cast<size_t>((var(handle_, 0) >= 0) + (var(handle_, 1) >= 0));
    for (Eigen::Index r = 0; r < U_.cols(); ++r)
      for (int d = 0; d < 2; ++d)
        if (var(handle_, d) >= 0) values[idx++] = U_(d, r);
  }
}

void DirectFormulation::hessianValues(const double* y, double obj_factor, const double* lambda,
                                      double* values) const {
  std::fill(values, values + hr_.size(), 0.0);
  if (distance_) {
    for (const auto& [a, b, idx] : handleScatter_.hess)
      if (a == b) values[idx] += obj_factor;
  } else {
    for (size_t k = 0; k < angles_.size(); ++k) {
      const auto& t = angles_[k];
      const AngleLocal a = evalAngle(point(y, t.point[0]), point(y, t.point[1]), point(y, t.point[2]), true);
      const Eigen::Matrix<double, 6, 6> h =
          2 * t.stiffness * obj_factor * (a.grad * a.grad.transpose() + a.phi * a.hess);
      for (const auto& [i, j, idx] : angleScatter_[k].hess) values[idx] += h(i, j);
    }
  }
  int row = 0;
  auto add = [&](const Bilinear& b, const Scatter& s) {
    const double w = lambda[row++];
    if (w == 0) return;
    std::array<Eigen::Vector2d, 4> p;
    for (int q = 0; q < 4; ++q) p[static_cast<size_t>(q)] = point(y, b.point[static_cast<size_t>(q)]);
    const Local8 l = evalBilinear(p, b.cross, true);
    for (const auto& [i, j, idx] : s.hess) values[idx] += w * l.hess(i, j);
  };
  for (size_t k = 0; k < equalities_.size(); ++k) add(equalities_[k], eqScatter_[k]);
  for (size_t k = 0; k < areas_.size(); ++k) add(areas_[k], areaScatter_[k]);
}

Eigen::SparseMatrix<double> DirectFormulation::equalityJacobian(const Eigen::VectorXd& y,
                                                                bool with_active_area) const {
  std::vector<Eigen::Triplet<double>> t;
  int row = 0;
  auto add = [&](const Bilinear& b, bool only_active) {
    std::array<Eigen::Vector2d, 4> p;
    for (int q = 0; q < 4; ++q) p[static_cast<size_t>(q)] = point(y.data(), b.point[static_cast<size_t>(q)]);
    const Local8 l = evalBilinear(p, b.cross, false);
    if (only_active && l.value > 1e-7) return;
    for (int a = 0; a < 8; ++a) {
      const int v = var(b.point[static_cast<size_t>(a / 2)], a % 2);
      if (v >= 0) t.emplace_back(row, v, l.grad(a));
    }
    ++row;
  };
  for (const auto& e : equalities_) add(e, false);
  if (with_active_area)
    for (const auto& a : areas_) add(a, true);
  Eigen::SparseMatrix<double> J(row, n_);
  J.setFromTriplets(t.begin(), t.end());
  return J;
}

HandleMobility DirectFormulation::handleMobility(const Eigen::VectorXd& y, bool with_active_area) const {
  HandleMobility out;
  if (var(handle_, 0) < 0) return out;  // anchored handle
  const Eigen::SparseMatrix<double> J = equalityJacobian(y, with_active_area);
  const int m = static_cast<int>(J.rows());
  // t = v - J^T (J J^T + eps I)^-1 J v from the sparse system [I J^T; J -eps I] [t; mu] = [v; 0].
  std::vector<Eigen::Triplet<double>> t;
  for (int k = 0; k < n_; ++k) t.emplace_back(k, k, 1.0);
  for (int k = 0; k < J.outerSize(); ++k)
    for (Eigen::SparseMatrix<double>::InnerIterator it(J, k); it; ++it) {
      t.emplace_back(n_ + it.row(), it.col(), it.value());
      t.emplace_back(it.col(), n_ + it.row(), it.value());
    }
  for (int k = 0; k < m; ++k) t.emplace_back(n_ + k, n_ + k, -1e-12);
  Eigen::SparseMatrix<double> K(n_ + m, n_ + m);
  K.setFromTriplets(t.begin(), t.end());
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.analyzePattern(K);
  lu.factorize(K);
  if (lu.info() != Eigen::Success) return out;
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n_ + m, 3);
  rhs(var(handle_, 0), 0) = 1.0;
  rhs(var(handle_, 1), 1) = 1.0;
  energyGradient(y.data(), rhs.col(2).data());
  const Eigen::MatrixXd sol = lu.solve(rhs);
  const int hx = var(handle_, 0), hy = var(handle_, 1);
  Eigen::Matrix2d M;
  M << sol(hx, 0), sol(hx, 1), sol(hy, 0), sol(hy, 1);
  out.gram = 0.5 * (M + M.transpose());
  out.projected_gradient = Eigen::Vector2d(sol(hx, 2), sol(hy, 2));
  return out;
}

void DirectFormulation::setEnergyMode(const Eigen::MatrixXd& directions, const Eigen::Vector2d& target) {
  const bool rebuild = distance_ || directions.cols() != U_.cols();
  distance_ = false;
  U_ = directions;
  target_ = target;
  if (rebuild) buildStructure();
}

void DirectFormulation::setDistanceMode(const Eigen::Vector2d& target) {
  const bool rebuild = !distance_;
  distance_ = true;
  U_.resize(2, 0);
  target_ = target;
  if (rebuild) buildStructure();
}

}  // namespace metabench::sim::mechanism
