// Hinge fatigue of the virtual mechanism: shear-angle tables, damage counting, the wearing print.
#include "sim/mechanism/mechanism_wear.h"

#include <algorithm>
#include <cmath>

#include "sim/seeded_random.h"

namespace metabench::sim::mechanism {

namespace {

constexpr double kTableMargin = 1.05;       // as VirtualMechanism: the tables reach 5 % beyond the stroke
constexpr double kReversalFraction = 0.01;  // a turning point counts 1 % of the stroke after it
constexpr double kMinRangeRad = 1e-9;       // below this a cell's angle does not change (it never wears)

void require(bool ok, const std::string& message) {
  if (!ok) throw MechanismError("mechanism fatigue: " + message);
}

void checkLaw(const MechanismFatigue& f) {
  require(std::isfinite(f.life_cycles) && f.life_cycles >= 0,
          "life_cycles must be >= 0, got " + std::to_string(f.life_cycles));
  require(std::isfinite(f.exponent) && f.exponent >= 1 && f.exponent <= 20,
          "exponent must be in [1, 20], got " + std::to_string(f.exponent));
  require(std::isfinite(f.stiffness_loss) && f.stiffness_loss >= 0 && f.stiffness_loss <= 0.95,
          "stiffness_loss must be in [0, 0.95], got " + std::to_string(f.stiffness_loss));
  require(std::isfinite(f.compliance_mm_per_n) && f.compliance_mm_per_n >= 0,
          "compliance_mm_per_n must be >= 0, got " + std::to_string(f.compliance_mm_per_n));
  require(std::isfinite(f.scatter_pct) && f.scatter_pct >= 0 && f.scatter_pct <= 100,
          "scatter_pct must be in [0, 100], got " + std::to_string(f.scatter_pct));
}

// The axis and stroke VirtualMechanism uses for its printed drive, for the angle drive.
SlotOptions printedSlot(const MechanismSpec& spec, const SlotOptions& slot, const MechanismDeviation& d,
                        int samples) {
  const SlotAxis axis = slotAxis(spec, slot);
  SlotOptions o = slot;
  o.return_stroke = false;
  o.direction = axis.direction;
  o.samples = samples;
  o.cell_size_mm = slot.cell_size_mm * d.scale_factor;
  o.stroke_cells = axis.stroke_cells * slot.cell_size_mm * kTableMargin / o.cell_size_mm;
  return o;
}

std::vector<double> printedStiffness(const MechanismSpec& spec, const MechanismDeviation& d) {
  std::vector<double> k = spec.stiffness;
  for (std::size_t c = 0; c < k.size() && c < d.hinge_factor.size(); ++c) k[c] *= d.hinge_factor[c];
  return k;
}

// The as-printed mechanism driven with every vertex tracked.
SlotPrediction angleDrive(const MechanismSpec& nominal, const SlotOptions& slot,
                          const MechanismDeviation& d) {
  MechanismSpec all = nominal;
  all.stiffness = printedStiffness(nominal, d);
  all.track = all.vertices();
  return predictSlotCached(all, printedSlot(nominal, slot, d, WearingMechanism::kAngleSamples));
}

}  // namespace

MechanismFatigue scatterHingeLives(const MechanismFatigue& batch, const MechanismSpec& spec,
                                   std::uint64_t seed, std::int64_t specimen_id) {
  checkLaw(batch);
  MechanismFatigue f = batch;
  f.life.assign(spec.cells.size(), 0.0);
  // A stream of its own (the seed mixed with a fixed tag), apart from the hinge stiffness draws of the same
  // print; one state per cell from its index, so a cell's life does not depend on the others.
  std::uint64_t state = seed ^ 0x6d6563682d6c6966ULL;
  state = splitMix64(state) ^ static_cast<std::uint64_t>(specimen_id);
  const std::uint64_t print_state = splitMix64(state);
  for (std::size_t c = 0; c < spec.cells.size(); ++c) {
    if (spec.cells[c] == CellType::kVoid) continue;
    if (batch.scatter_pct == 0) {
      f.life[c] = batch.life_cycles;
      continue;
    }
    std::uint64_t cell_state = print_state ^ (0x9e3779b97f4a7c15ULL * (static_cast<std::uint64_t>(c) + 1));
    splitMix64(cell_state);
    const double r = std::sqrt(-2.0 * std::log(unitOpen(cell_state)));
    const double z = std::clamp(r * std::cos(2.0 * M_PI * unitOpen(cell_state)), -3.0, 3.0);
    f.life[c] = batch.life_cycles * std::exp(batch.scatter_pct / 100.0 * z);
  }
  return f;
}

// HingeWear.

HingeWear::HingeWear(const MechanismSpec& spec, const SlotPrediction& drive, double stroke_mm,
                     const std::vector<double>& stiffness, const MechanismFatigue& fatigue)
    : fatigue_(fatigue) {
  checkLaw(fatigue_);
  const std::vector<GridVertex> vertices = spec.vertices();
  auto index = [&](int i, int j) {
    auto it = std::lower_bound(vertices.begin(), vertices.end(), GridVertex{i, j});
    return static_cast<std::size_t>(it - vertices.begin());
  };
  const std::size_t n = spec.cells.size();
  gamma_.assign(n, {});
  weight_.assign(n, 0.0);
  damage_.assign(n, 0.0);
  life_.assign(n, 0.0);
  for (const SlotSample& sample : drive.forward) {
    if (!sample.converged) continue;
    require(sample.tracked_mm.size() == vertices.size(), "the angle drive must track every vertex");
    s_.push_back(sample.s_mm);
    for (int j = 0; j < spec.rows; ++j) {
      for (int i = 0; i < spec.cols; ++i) {
        if (!spec.solid(i, j)) continue;
        const Eigen::Vector2d o = sample.tracked_mm[index(i, j)];
        const Eigen::Vector2d b = sample.tracked_mm[index(i + 1, j)] - o;
        const Eigen::Vector2d l = sample.tracked_mm[index(i, j + 1)] - o;
        // α − π/2 from the bottom and the left edge (rotation and scale of the bench frame leave it as is).
        const double alpha = std::atan2(b.x() * l.y() - b.y() * l.x(), b.dot(l));
        gamma_[static_cast<std::size_t>(j * spec.cols + i)].push_back(alpha - M_PI / 2);
      }
    }
  }
  require(!s_.empty(), "the angle drive of '" + spec.name + "' did not converge at any sample");
  for (std::size_t c = 0; c < n; ++c) {
    if (gamma_[c].empty()) continue;
    const double range = angleRange(c, 0, stroke_mm);
    reference_rad_ = std::max(reference_rad_, range);
    const double k = c < stiffness.size() ? stiffness[c] : 1.0;
    if (range > kMinRangeRad && k > 0) weight_[c] = k * range * range;
    life_[c] = fatigue_.life.empty() ? fatigue_.life_cycles : fatigue_.life[c];
  }
}

double HingeWear::angleRange(std::size_t cell, double s0, double s1) const {
  const auto& g = gamma_[cell];
  if (g.empty()) return 0;
  const double lo = std::min(s0, s1), hi = std::max(s0, s1);
  auto at = [&](double s) {
    if (g.size() == 1 || s <= s_.front()) return g.front();
    if (s >= s_.back()) return g.back();
    const std::size_t k =
        static_cast<std::size_t>(std::upper_bound(s_.begin(), s_.end(), s) - s_.begin()) - 1;
    const double t = (s - s_[k]) / (s_[k + 1] - s_[k]);
    return g[k] + t * (g[k + 1] - g[k]);
  };
  double mn = std::min(at(lo), at(hi)), mx = std::max(at(lo), at(hi));
  for (std::size_t k = 0; k < s_.size(); ++k) {
    if (s_[k] <= lo || s_[k] >= hi) continue;
    mn = std::min(mn, g[k]);
    mx = std::max(mx, g[k]);
  }
  return mx - mn;
}

void HingeWear::addHalfCycle(double s0, double s1) {
  if (!(reference_rad_ > 0)) return;
  for (std::size_t c = 0; c < damage_.size(); ++c) {
    if (!wears(c) || !(life_[c] > 0)) continue;
    damage_[c] += 0.5 * std::pow(angleRange(c, s0, s1) / reference_rad_, fatigue_.exponent) / life_[c];
  }
}

void HingeWear::addCycles(double cycles, double s_mm) {
  if (!(reference_rad_ > 0) || !(cycles > 0)) return;
  for (std::size_t c = 0; c < damage_.size(); ++c) {
    if (!wears(c) || !(life_[c] > 0)) continue;
    damage_[c] += cycles * std::pow(angleRange(c, 0, s_mm) / reference_rad_, fatigue_.exponent) / life_[c];
  }
}

void HingeWear::reset() {
  std::fill(damage_.begin(), damage_.end(), 0.0);
}

double HingeWear::factor(std::size_t cell) const {
  const double d = damage_[cell];
  return d < 1 ? 1 - fatigue_.stiffness_loss * d : kCrackedFactor;
}

int HingeWear::crackedCount() const {
  int n = 0;
  for (std::size_t c = 0; c < damage_.size(); ++c) n += wears(c) && cracked(c);
  return n;
}

double HingeWear::share() const {
  double sum = 0, kept = 0;
  for (std::size_t c = 0; c < weight_.size(); ++c) {
    sum += weight_[c];
    kept += weight_[c] * factor(c);
  }
  return sum > 0 ? kept / sum : 1.0;
}

// WearingMechanism.

WearingMechanism::WearingMechanism(const MechanismSpec& nominal, const SlotOptions& slot,
                                   const MechanismDeviation& deviation, const MechanismFatigue& fatigue,
                                   int marker_id_base, std::vector<int> marker_ids)
    : spec_(nominal),
      slot_(slot),
      deviation_(deviation),
      fatigue_(fatigue),
      marker_id_base_(marker_id_base),
      marker_ids_(std::move(marker_ids)) {
  checkLaw(fatigue_);
  as_new_ = std::make_shared<VirtualMechanism>(spec_, slot_, deviation_, marker_id_base_, marker_ids_);
  print_ = std::make_shared<VirtualMechanism>(*as_new_);
  const double stroke_mm = as_new_->truePath().stroke_mm;
  wear_ = HingeWear(spec_, angleDrive(spec_, slot_, deviation_), stroke_mm,
                    printedStiffness(spec_, deviation_), fatigue_);
  reversal_mm_ = kReversalFraction * stroke_mm;
}

WearingMechanism::~WearingMechanism() {
  if (pending_.valid()) pending_.wait();
}

MechanismDeviation WearingMechanism::wornDeviation(double share) const {
  MechanismDeviation d = deviation_;
  if (d.hinge_factor.empty()) d.hinge_factor.assign(spec_.cells.size(), 1.0);
  for (std::size_t c = 0; c < d.hinge_factor.size() && c < wear_.cells(); ++c) {
    if (wear_.wears(c)) d.hinge_factor[c] *= wear_.factor(c);
  }
  d.hinge_compliance_mm_per_n += fatigue_.compliance_mm_per_n * (1 / share - 1);
  return d;
}

double WearingMechanism::force(double d, double v) {
  double f = print_->force(d, v);
  if (fatigue_.life_cycles > 0) {
    std::shared_ptr<VirtualMechanism> before = print_;
    track(print_->handleMm());
    if (print_ != before) f = print_->force(d, v);  // new tables took over at this turning point
  }
  return f;
}

double WearingMechanism::peekForce(double d, double v) const {
  return print_->peekForce(d, v);
}

void WearingMechanism::track(double s) {
  // As the virtual spring counts its deflection: a turning point counts once the handle has gone reversal_mm_
  // back from it, so the wiggles of a stop never count as cycles.
  Reversals& r = reversals_;
  if (r.direction > 0) {
    if (s > r.extreme_mm) {
      r.extreme_mm = s;
    } else if (r.extreme_mm - s >= reversal_mm_) {
      wear_.addHalfCycle(r.turn_mm, r.extreme_mm);
      r.turn_mm = r.extreme_mm;
      r.extreme_mm = s;
      r.direction = -1;
      launchIfMeaningful();
    }
  } else if (r.direction < 0) {
    if (s < r.extreme_mm) {
      r.extreme_mm = s;
    } else if (s - r.extreme_mm >= reversal_mm_) {
      wear_.addHalfCycle(r.turn_mm, r.extreme_mm);
      r.turn_mm = r.extreme_mm;
      r.extreme_mm = s;
      r.direction = 1;
      // Turned at rest: the tables solved during the travel take over, then the next ones are asked for.
      takePending();
      launchIfMeaningful();
    }
  } else if (std::abs(s - r.turn_mm) >= reversal_mm_) {
    r.direction = s > r.turn_mm ? 1 : -1;
    r.extreme_mm = s;
  }
}

void WearingMechanism::launchIfMeaningful() {
  if (pending_.valid()) return;  // one solve at a time; the next is asked for when it has taken over
  const double share = wear_.share();
  if (asked_share_ - share < kResolveStep) return;
  asked_share_ = share;
  ++resolves_;
  // Everything the solve needs is copied: it runs while this print goes on being driven.
  SlotOptions slot = slot_;
  slot.samples = kWornSamples;
  pending_ = std::async(std::launch::async, [spec = spec_, slot, worn = wornDeviation(share),
                                             base = marker_id_base_, ids = marker_ids_]() {
    return std::make_shared<VirtualMechanism>(spec, slot, worn, base, ids);
  });
  pending_share_ = share;
}

void WearingMechanism::takePending() {
  if (!pending_.valid()) return;
  try {
    print_ = pending_.get();
    print_share_ = pending_share_;
  } catch (const std::exception&) {
    // The worn drive could not be solved: the print goes on with the tables it has.
    ++resolve_failures_;
  }
}

void WearingMechanism::reset() {
  if (pending_.valid()) pending_.wait();
  pending_ = {};
  wear_.reset();
  print_ = std::make_shared<VirtualMechanism>(*as_new_);
  print_share_ = asked_share_ = 1;
  reversals_ = Reversals{};
}

void WearingMechanism::wearCycles(double cycles, double travel_mm) {
  if (!(fatigue_.life_cycles > 0) || !(cycles > 0)) return;
  if (pending_.valid()) pending_.wait();
  takePending();
  wear_.addCycles(cycles, as_new_->handleAt(travel_mm));
  const double share = wear_.share();
  if (print_share_ - share < 1e-12) return;
  SlotOptions slot = slot_;
  slot.samples = kWornSamples;
  print_ =
      std::make_shared<VirtualMechanism>(spec_, slot, wornDeviation(share), marker_id_base_, marker_ids_);
  print_share_ = asked_share_ = share;
  ++resolves_;
}

std::vector<SpecimenMarker> WearingMechanism::markers() const {
  return print_->markers();
}

std::vector<SpecimenOccluder> WearingMechanism::occluders() const {
  return print_->occluders();
}

std::map<std::string, double> WearingMechanism::truth() const {
  std::map<std::string, double> t = print_->truth();
  // The print as it came off the printer; its wear apart.
  t["hinge_compliance_mm_per_n"] = deviation_.hinge_compliance_mm_per_n;
  t["fatigue_life_cycles"] = fatigue_.life_cycles;
  t["fatigue_exponent"] = fatigue_.exponent;
  for (int j = 0; j < spec_.rows; ++j) {
    for (int i = 0; i < spec_.cols; ++i) {
      if (!spec_.solid(i, j)) continue;
      const std::size_t c = static_cast<std::size_t>(j * spec_.cols + i);
      const std::string key = std::to_string(i) + "_" + std::to_string(j);
      t["hinge_factor_" + key] = c < deviation_.hinge_factor.size() ? deviation_.hinge_factor[c] : 1.0;
      if (!wear_.wears(c)) continue;
      t["hinge_life_" + key] = wear_.life(c);
      t["hinge_damage_" + key] = wear_.damage(c);
      t["hinge_wear_factor_" + key] = wear_.factor(c);
    }
  }
  t["hinges_cracked"] = wear_.crackedCount();
  t["hinge_share"] = wear_.share();
  t["wear_compliance_mm_per_n"] = fatigue_.compliance_mm_per_n * (1 / print_share_ - 1);
  t["wear_resolves"] = resolves_;
  t["wear_resolve_failures"] = resolve_failures_;
  return t;
}

}  // namespace metabench::sim::mechanism
