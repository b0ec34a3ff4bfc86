// The slot drive: energy solves with the handle held along the stage axis only.
#include "sim/mechanism/slot.h"

#include <algorithm>
#include <cmath>
#include <list>
#include <mutex>
#include <sstream>
#include <utility>

#include <Eigen/Eigenvalues>

#include "sim/mechanism/nlp.h"
#include "sim/mechanism/reduced.h"
#include "sim/mechanism/size_bound.h"

namespace metabench::sim::mechanism {

namespace {

constexpr double kViolationTol = 1e-7;  // as PathFollower
constexpr double kHeldTol = 1e-6;       // handle coordinate along d, cell units
// Mobility along d relative to the largest at rest below which the stage cannot drive the handle.
constexpr double kMinRelativeMobility = 1e-6;

std::string vec(const Eigen::Vector2d& v) {
  std::ostringstream o;
  o << "(" << v.x() << ", " << v.y() << ")";
  return o.str();
}

void requireAxis(const MechanismSpec& spec, const ReducedFormulation& f, const SlotAxis& axis) {
  const std::string where = "mechanism '" + spec.name + "': ";
  if (f.numVariables() == 0)
    throw MechanismError(where + "the handle cannot move along the stage axis (d = " + vec(axis.direction) +
                         "): the mechanism has no free degree of freedom");
  const HandleMobility m = f.handleMobility(f.restPoint(), false);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(m.gram);
  const double largest = eig.eigenvalues()(1);
  const double along = axis.direction.dot(m.gram * axis.direction);
  if (!(largest > 1e-12) || !(along > kMinRelativeMobility * largest)) {
    throw MechanismError(where + "the handle cannot move along the stage axis (d = " + vec(axis.direction) +
                         "): at rest it moves only along " + vec(eig.eigenvectors().col(1)) +
                         (largest > 1e-12 ? "" : " (not at all)"));
  }
}

}  // namespace

SlotAxis slotAxis(const MechanismSpec& spec, const SlotOptions& options) {
  const std::string where = "mechanism '" + spec.name + "': ";
  SlotAxis axis;
  axis.handle_rest = Eigen::Vector2d(spec.handle.i, spec.handle.j);
  if (!options.direction.allFinite()) throw MechanismError(where + "the stage axis direction is not finite");
  if (options.direction.norm() > 0) {
    axis.direction = options.direction.normalized();
  } else {
    const Eigen::Vector2d* from = spec.path.empty() ? nullptr : &spec.path.front();
    const Eigen::Vector2d* to = nullptr;
    for (const Eigen::Vector2d& p : spec.path) {
      if ((p - *from).norm() > 1e-9) {
        to = &p;
        break;
      }
    }
    if (!to)
      throw MechanismError(where +
                           "the handle path gives no stage axis (it needs two distinct points); give a "
                           "direction");
    axis.direction = (*to - *from).normalized();
  }
  axis.normal = Eigen::Vector2d(-axis.direction.y(), axis.direction.x());
  // The axis before the stroke: a direction the handle cannot move along is the clearer message.
  requireWithinSizeBound(spec, spec.name);
  requireAxis(spec, ReducedFormulation(spec), axis);
  axis.stroke_cells = options.stroke_cells;
  if (axis.stroke_cells == 0) {
    for (const Eigen::Vector2d& p : spec.path)
      axis.stroke_cells = std::max(axis.stroke_cells, axis.direction.dot(p - axis.handle_rest));
    if (!(axis.stroke_cells > 0))
      throw MechanismError(where + "the handle path does not advance along the stage axis (d = " +
                           vec(axis.direction) + "); give a stroke");
  }
  if (!(axis.stroke_cells > 0) || !std::isfinite(axis.stroke_cells))
    throw MechanismError(where + "the stroke must be positive and finite, got " +
                         std::to_string(axis.stroke_cells) + " cell lengths");
  return axis;
}

SlotPrediction predictSlot(const MechanismSpec& spec, const SlotOptions& options) {
  const std::string where = "mechanism '" + spec.name + "': ";
  if (options.samples < 2) throw MechanismError(where + "a slot drive needs at least 2 samples");
  if (!(options.cell_size_mm > 0) || !std::isfinite(options.cell_size_mm))
    throw MechanismError(where + "cell size must be positive and finite");
  if (!(options.hinge_stiffness_nmm > 0) || !std::isfinite(options.hinge_stiffness_nmm))
    throw MechanismError(where + "hinge stiffness must be positive and finite");

  SlotPrediction out;
  out.axis = slotAxis(spec, options);
  out.cell_size_mm = options.cell_size_mm;
  out.hinge_stiffness_nmm = options.hinge_stiffness_nmm;
  out.stroke_mm = out.axis.stroke_cells * options.cell_size_mm;
  out.track = spec.track;
  const SlotAxis& axis = out.axis;
  const double cell = options.cell_size_mm;

  for (const GridVertex& v : spec.vertices()) {
    out.vertices.push_back(v);
    out.rest_mm.push_back(axis.toBench(Eigen::Vector2d(v.i, v.j), cell));
  }
  for (int j = 0; j < spec.rows; ++j) {
    for (int i = 0; i < spec.cols; ++i) {
      if (!spec.solid(i, j)) continue;
      SlotPrediction::CellOutline o{i, j, spec.cell(i, j), {}};
      for (const auto& [di, dj] : {std::pair{0, 0}, {1, 0}, {1, 1}, {0, 1}})
        o.corners_mm.push_back(axis.toBench(Eigen::Vector2d(i + di, j + dj), cell));
      out.outlines.push_back(std::move(o));
    }
  }

  ReducedFormulation f(spec);
  NlpSolver solver;
  const Eigen::MatrixXd held = axis.direction;  // one handle row: d^T p = d^T target
  Eigen::VectorXd y = f.restPoint(), yPrev;
  Eigen::VectorXd lambda;
  double lambdaHandle = 0;
  int smooth = 0;  // consecutive converged samples (the predictor needs two)

  auto sampleAt = [&](double s_cells) {
    SlotSample sample;
    sample.s_mm = s_cells * cell;
    f.setEnergyMode(held, axis.handle_rest + s_cells * axis.direction);
    auto accept = [&](const NlpResult& r) {
      return r.solved && r.max_violation <= kViolationTol &&
             std::abs(axis.direction.dot(f.handlePosition(r.x) - axis.handle_rest) - s_cells) <= kHeldTol;
    };
    const bool warm = lambda.size() == f.numConstraints();
    const Eigen::VectorXd start = smooth >= 2 ? Eigen::VectorXd(2 * y - yPrev) : y;
    NlpResult r = solver.solve(f, start, warm ? &lambda : nullptr);
    sample.iterations = r.iterations;
    if (!accept(r) && smooth >= 2) {  // the predictor may overshoot a turn: retry from the sample before
      r = solver.solve(f, y, warm ? &lambda : nullptr);
      sample.iterations += r.iterations;
    }
    if (accept(r)) {
      sample.converged = true;
      yPrev = y;
      y = r.x;
      lambda = r.lambda;
      lambdaHandle = r.lambda(r.lambda.size() - 1);
      ++smooth;
    } else {
      smooth = 0;
      ++out.solver_failures;
    }
    // F = dE/ds_mm = k dD/dc / cell = -k lambda / cell (README of slot.h).
    sample.force_n = -options.hinge_stiffness_nmm * lambdaHandle / cell;
    sample.energy_nmm = options.hinge_stiffness_nmm * f.energy(y);
    sample.handle_mm = axis.toBench(f.handlePosition(y), cell);
    for (const GridVertex& v : spec.track)
      sample.tracked_mm.push_back(axis.toBench(f.vertexPosition(y, v), cell));
    return sample;
  };

  const int n = options.samples;
  for (int k = 0; k < n; ++k) out.forward.push_back(sampleAt(axis.stroke_cells * k / (n - 1)));
  if (options.return_stroke) {
    smooth = 0;  // the predictor's direction reverses
    for (int k = n - 1; k >= 0; --k) out.back.push_back(sampleAt(axis.stroke_cells * k / (n - 1)));
  }
  return out;
}

SlotSample interpolateSlot(const std::vector<SlotSample>& samples, double s_mm) {
  std::vector<const SlotSample*> ok;
  for (const SlotSample& s : samples)
    if (s.converged) ok.push_back(&s);
  if (ok.empty()) throw MechanismError("slot drive: no converged sample to interpolate");
  if (ok.size() > 1 && ok.front()->s_mm > ok.back()->s_mm) std::reverse(ok.begin(), ok.end());
  if (s_mm <= ok.front()->s_mm) return *ok.front();
  if (s_mm >= ok.back()->s_mm) return *ok.back();
  const auto hi =
      std::lower_bound(ok.begin(), ok.end(), s_mm, [](const SlotSample* a, double s) { return a->s_mm < s; });
  const SlotSample& b = **hi;
  const SlotSample& a = **(hi - 1);
  const double span = b.s_mm - a.s_mm;
  const double t = span > 0 ? (s_mm - a.s_mm) / span : 0;
  SlotSample out = a;
  out.s_mm = s_mm;
  out.force_n = a.force_n + t * (b.force_n - a.force_n);
  out.energy_nmm = a.energy_nmm + t * (b.energy_nmm - a.energy_nmm);
  out.converged = true;
  out.iterations = 0;
  out.handle_mm = a.handle_mm + t * (b.handle_mm - a.handle_mm);
  for (std::size_t m = 0; m < out.tracked_mm.size(); ++m)
    out.tracked_mm[m] = a.tracked_mm[m] + t * (b.tracked_mm[m] - a.tracked_mm[m]);
  return out;
}

namespace {

// Everything predictSlot reads, written exactly (hex floats).
std::string slotKey(const MechanismSpec& spec, const SlotOptions& o) {
  std::ostringstream k;
  k << std::hexfloat << spec.cols << 'x' << spec.rows << ':';
  for (CellType t : spec.cells) k << static_cast<char>(t);
  k << "|k";
  for (double s : spec.stiffness) k << s << ',';
  k << "|a";
  for (const auto& v : spec.anchors) k << v.i << ',' << v.j << ';';
  k << "|h" << spec.handle.i << ',' << spec.handle.j << "|p";
  for (const auto& p : spec.path) k << p.x() << ',' << p.y() << ';';
  k << "|t";
  for (const auto& v : spec.track) k << v.i << ',' << v.j << ';';
  k << "|o" << o.direction.x() << ',' << o.direction.y() << ',' << o.stroke_cells << ',' << o.samples << ','
    << o.cell_size_mm << ',' << o.hinge_stiffness_nmm << ',' << o.return_stroke << '|' << spec.name;
  return k.str();
}

constexpr std::size_t kCachedDrives = 16;

}  // namespace

SlotPrediction predictSlotCached(const MechanismSpec& spec, const SlotOptions& options) {
  static std::mutex mutex;
  static std::list<std::pair<std::string, SlotPrediction>> recent;  // most recent first
  const std::string key = slotKey(spec, options);
  {
    std::lock_guard lock(mutex);
    for (auto it = recent.begin(); it != recent.end(); ++it) {
      if (it->first != key) continue;
      recent.splice(recent.begin(), recent, it);
      return recent.front().second;
    }
  }
  SlotPrediction solved = predictSlot(spec, options);
  std::lock_guard lock(mutex);
  recent.emplace_front(key, solved);
  if (recent.size() > kCachedDrives) recent.pop_back();
  return solved;
}

}  // namespace metabench::sim::mechanism
