// The virtual printed mechanism: tables of the as-printed slot drive, the lag through the pin's compliance,
// and the hidden truth against the nominal prediction.
#include "sim/mechanism/virtual_mechanism.h"

#include <algorithm>
#include <cmath>

#include "sim/mechanism/align.h"
#include "sim/seeded_random.h"

namespace metabench::sim::mechanism {

namespace {

constexpr double kTableMargin = 1.05;  // the tables reach 5 % beyond the stroke (the lag, an overshoot)

void require(bool ok, const std::string& message) {
  if (!ok) throw MechanismError("virtual mechanism: " + message);
}

const MechanismDeviation& checked(const MechanismDeviation& d, const MechanismSpec& spec) {
  require(std::isfinite(d.hinge_scatter_pct) && d.hinge_scatter_pct >= 0 && d.hinge_scatter_pct <= 100,
          "hinge_scatter_pct must be in [0, 100], got " + std::to_string(d.hinge_scatter_pct));
  require(std::isfinite(d.scale_factor) && d.scale_factor >= 0.5 && d.scale_factor <= 2,
          "scale_factor must be in [0.5, 2], got " + std::to_string(d.scale_factor));
  require(std::isfinite(d.hinge_compliance_mm_per_n) && d.hinge_compliance_mm_per_n >= 0,
          "hinge_compliance_mm_per_n must be >= 0, got " + std::to_string(d.hinge_compliance_mm_per_n));
  require(std::isfinite(d.friction_n) && d.friction_n >= 0,
          "friction_n must be >= 0, got " + std::to_string(d.friction_n));
  require(d.hinge_factor.empty() || d.hinge_factor.size() == spec.cells.size(),
          "hinge_factor needs one value per cell (" + std::to_string(spec.cells.size()) + "), got " +
              std::to_string(d.hinge_factor.size()));
  for (double f : d.hinge_factor) require(std::isfinite(f) && f > 0, "a hinge factor must be positive");
  return d;
}

MechanismSpec printedSpec(const MechanismSpec& nominal, const MechanismDeviation& d) {
  MechanismSpec s = nominal;
  for (std::size_t c = 0; c < s.stiffness.size() && !d.hinge_factor.empty(); ++c)
    s.stiffness[c] *= d.hinge_factor[c];
  return s;
}

SlotOptions forwardOnly(SlotOptions o) {
  o.return_stroke = false;
  return o;
}

}  // namespace

MechanismDeviation scatterMechanismDeviation(const MechanismDeviation& batch, const MechanismSpec& spec,
                                             std::uint64_t seed, std::int64_t specimen_id) {
  require(std::isfinite(batch.hinge_scatter_pct) && batch.hinge_scatter_pct >= 0 &&
              batch.hinge_scatter_pct <= 100,
          "hinge_scatter_pct must be in [0, 100], got " + std::to_string(batch.hinge_scatter_pct));
  require(std::isfinite(batch.hinge_stiffness_factor) && batch.hinge_stiffness_factor >= 0.1 &&
              batch.hinge_stiffness_factor <= 10,
          "hinge_stiffness_factor must be in [0.1, 10], got " + std::to_string(batch.hinge_stiffness_factor));
  MechanismDeviation d = batch;
  d.hinge_factor.assign(spec.cells.size(), batch.hinge_stiffness_factor);
  if (batch.hinge_scatter_pct == 0) return d;
  // A stream of its own (the seed mixed with a fixed tag), apart from the other virtual prints' draws of the
  // same specimen; then one state per cell from its index, so a cell's draw does not depend on the others.
  std::uint64_t state = seed ^ 0x6d6563682d707274ULL;
  state = splitMix64(state) ^ static_cast<std::uint64_t>(specimen_id);
  const std::uint64_t print_state = splitMix64(state);
  for (std::size_t c = 0; c < spec.cells.size(); ++c) {
    if (spec.cells[c] == CellType::kVoid) continue;
    std::uint64_t cell_state = print_state ^ (0xd1b54a32d192ed03ULL * (static_cast<std::uint64_t>(c) + 1));
    splitMix64(cell_state);
    const double r = std::sqrt(-2.0 * std::log(unitOpen(cell_state)));
    const double z = std::clamp(r * std::cos(2.0 * M_PI * unitOpen(cell_state)), -3.0, 3.0);
    d.hinge_factor[c] = batch.hinge_stiffness_factor * std::exp(batch.hinge_scatter_pct / 100.0 * z);
  }
  return d;
}

VirtualMechanism::VirtualMechanism(const MechanismSpec& nominal, const SlotOptions& slot,
                                   const MechanismDeviation& deviation, int marker_id_base,
                                   std::vector<int> marker_ids)
    : spec_(nominal), deviation_(checked(deviation, nominal)), marker_ids_(std::move(marker_ids)) {
  const SlotAxis axis = slotAxis(nominal, slot);
  // The drives also follow the corners of every cover's cell, after the file's tracked vertices.
  MechanismSpec driven = nominal;
  for (const auto& cover : nominal.covers) {
    CoverPose pose;
    const GridVertex c = cover.cell;
    for (GridVertex v : {GridVertex{c.i, c.j}, GridVertex{c.i + 1, c.j}, GridVertex{c.i + 1, c.j + 1},
                         GridVertex{c.i, c.j + 1}}) {
      auto it = std::find(driven.track.begin(), driven.track.end(), v);
      if (it == driven.track.end()) it = driven.track.insert(driven.track.end(), v);
      pose.corner_rows.push_back(static_cast<std::size_t>(it - driven.track.begin()));
    }
    covers_.push_back(std::move(pose));
  }
  const double stroke_mm = axis.stroke_cells * slot.cell_size_mm;
  SlotOptions nominalSlot = forwardOnly(slot);
  nominalSlot.direction = axis.direction;
  nominalSlot.stroke_cells = axis.stroke_cells * kTableMargin;
  nominal_ = predictSlotCached(driven, nominalSlot);
  nominal_.stroke_mm = stroke_mm;
  // The printed cells are scale_factor larger: the same stage stroke is fewer printed cell lengths.
  SlotOptions printedSlot = nominalSlot;
  printedSlot.cell_size_mm = slot.cell_size_mm * deviation_.scale_factor;
  printedSlot.stroke_cells = stroke_mm * kTableMargin / printedSlot.cell_size_mm;
  printed_ = predictSlotCached(printedSpec(driven, deviation_), printedSlot);
  printed_.stroke_mm = stroke_mm;
  for (std::size_t k = 0; k < covers_.size(); ++k) {
    CoverPose& pose = covers_[k];
    for (std::size_t row : pose.corner_rows) {
      const GridVertex v = driven.track[row];
      pose.rest_corners_mm.push_back(printed_.axis.toBench(Eigen::Vector2d(v.i, v.j), printed_.cell_size_mm));
    }
    for (const auto& p : nominal.covers[k].polygon)
      pose.polygon_mm.push_back(printed_.axis.toBench(p, printed_.cell_size_mm));
  }

  for (std::size_t k = 0; k < printed_.forward.size(); ++k) {
    if (!printed_.forward[k].converged) continue;
    rows_.push_back(k);
    s_.push_back(printed_.forward[k].s_mm);
    f_.push_back(printed_.forward[k].force_n);
  }
  require(!rows_.empty(), "the as-printed mechanism '" + nominal.name + "' did not converge at any sample");
  f_min_ = *std::min_element(f_.begin(), f_.end());
  f_max_ = *std::max_element(f_.begin(), f_.end());
  if (marker_ids_.empty()) {
    for (std::size_t m = 0; m < nominal.track.size(); ++m)
      marker_ids_.push_back(marker_id_base + static_cast<int>(m));
  }
  require(marker_ids_.size() == nominal.track.size(),
          "marker ids: " + std::to_string(marker_ids_.size()) + " given for " +
              std::to_string(nominal.track.size()) + " tracked vertices");
}

std::size_t VirtualMechanism::segment(double s_mm) const {
  if (s_.size() < 2 || s_mm <= s_.front()) return 0;
  if (s_mm >= s_.back()) return s_.size() - 2;
  return static_cast<std::size_t>(std::upper_bound(s_.begin(), s_.end(), s_mm) - s_.begin()) - 1;
}

double VirtualMechanism::mechanismForce(double s_mm) const {
  if (s_.size() == 1 || s_mm <= s_.front()) return f_.front();
  if (s_mm >= s_.back()) return f_.back();
  const std::size_t k = segment(s_mm);
  const double t = (s_mm - s_[k]) / (s_[k + 1] - s_[k]);
  return f_[k] + t * (f_[k + 1] - f_[k]);
}

double VirtualMechanism::handleAt(double d) const {
  if (!(d > 0)) return 0;
  const double c = deviation_.hinge_compliance_mm_per_n;
  if (c == 0) return d;
  // g(s) = s + c F(s) - d is increasing (1 + c F' > 0) and its root lies in [d - c F_max, d - c F_min].
  auto g = [&](double s) { return s + c * mechanismForce(s) - d; };
  double lo = d - c * f_max_, hi = d - c * f_min_;
  for (int it = 0; it < 100; ++it) {
    // Once the bracket lies within one linear piece of the table (or beyond its ends, where F is constant)
    // the root is exact.
    const bool oneBefore = hi <= s_.front(), oneAfter = lo >= s_.back();
    if (oneBefore || oneAfter) return d - c * (oneBefore ? f_.front() : f_.back());
    if (s_.size() >= 2 && lo >= s_.front() && hi <= s_.back() && segment(lo) == segment(hi)) {
      const std::size_t k = segment(lo);
      const double slope = (f_[k + 1] - f_[k]) / (s_[k + 1] - s_[k]);
      // s + c (f_k + slope (s - s_k)) = d
      return (d - c * (f_[k] - slope * s_[k])) / (1 + c * slope);
    }
    const double mid = 0.5 * (lo + hi);
    (g(mid) > 0 ? hi : lo) = mid;
    if (hi - lo <= 1e-12 * std::max(1.0, std::abs(d))) break;
  }
  return 0.5 * (lo + hi);
}

double VirtualMechanism::peekForce(double d, double v) const {
  if (!(d > 0)) return 0;
  const double friction = v > 0 ? deviation_.friction_n : v < 0 ? -deviation_.friction_n : 0.0;
  return mechanismForce(handleAt(d)) + friction;
}

double VirtualMechanism::force(double d, double v) {
  s_mm_ = handleAt(d);
  return peekForce(d, v);
}

std::vector<SpecimenMarker> VirtualMechanism::markers() const {
  std::vector<SpecimenMarker> out;
  const SlotSample at = interpolateSlot(printed_.forward, s_mm_);
  for (std::size_t m = 0; m < marker_ids_.size() && m < at.tracked_mm.size(); ++m)
    out.push_back({marker_ids_[m], at.tracked_mm[m].x(), at.tracked_mm[m].y()});
  return out;
}

std::vector<SpecimenOccluder> VirtualMechanism::occluders() const {
  std::vector<SpecimenOccluder> out;
  if (covers_.empty()) return out;
  const SlotSample at = interpolateSlot(printed_.forward, s_mm_);
  for (const auto& pose : covers_) {
    std::vector<Eigen::Vector2d> now;
    for (std::size_t row : pose.corner_rows) now.push_back(at.tracked_mm[row]);
    const Similarity ride = alignSimilarity(pose.rest_corners_mm, now);
    SpecimenOccluder o;
    for (const auto& p : pose.polygon_mm) {
      const Eigen::Vector2d q = ride.apply(p);
      o.polygon_mm.emplace_back(q.x(), q.y());
    }
    out.push_back(std::move(o));
  }
  return out;
}

std::map<std::string, double> VirtualMechanism::truth() const {
  std::map<std::string, double> t;
  t["path_scale"] = deviation_.scale_factor;
  t["hinge_scatter_pct"] = deviation_.hinge_scatter_pct;
  t["hinge_stiffness_factor"] = deviation_.hinge_stiffness_factor;
  t["hinge_compliance_mm_per_n"] = deviation_.hinge_compliance_mm_per_n;
  t["friction_n"] = deviation_.friction_n;
  t["stroke_mm"] = printed_.stroke_mm;
  t["handle_mm"] = s_mm_;
  for (int j = 0; j < spec_.rows; ++j) {
    for (int i = 0; i < spec_.cols; ++i) {
      if (!spec_.solid(i, j)) continue;
      const std::size_t c = static_cast<std::size_t>(j * spec_.cols + i);
      t["hinge_factor_" + std::to_string(i) + "_" + std::to_string(j)] =
          deviation_.hinge_factor.empty() ? 1.0 : deviation_.hinge_factor[c];
    }
  }
  // The handle positions the stroke reaches, and the paths there.
  const double s_end = handleAt(printed_.stroke_mm);
  double fmax = f_.front();
  std::vector<std::vector<Eigen::Vector2d>> truePaths(spec_.track.size()), predicted(spec_.track.size());
  for (std::size_t r = 0; r < rows_.size(); ++r) {
    if (s_[r] > s_end + 1e-9) break;
    fmax = std::max(fmax, f_[r]);
    const SlotSample& real = printed_.forward[rows_[r]];
    const SlotSample nominal = interpolateSlot(nominal_.forward, real.handle_mm.x());
    for (std::size_t m = 0; m < spec_.track.size(); ++m) {
      truePaths[m].push_back(real.tracked_mm[m]);
      predicted[m].push_back(nominal.tracked_mm[m]);
    }
  }
  fmax = std::max(fmax, mechanismForce(s_end));
  t["handle_force_max_n"] = fmax + deviation_.friction_n;
  const PathComparison cmp = comparePaths(predicted, truePaths);
  for (std::size_t m = 0; m < spec_.track.size(); ++m) {
    t["marker_" + std::to_string(spec_.track[m].i) + "_" + std::to_string(spec_.track[m].j) + "_rms_mm"] =
        cmp.marker_rms_mm[m];
  }
  t["path_rms_mm"] = cmp.path_rms_mm;
  t["path_max_mm"] = cmp.path_max_mm;
  return t;
}

}  // namespace metabench::sim::mechanism
