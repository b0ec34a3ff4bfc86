// The simulated lab: trapezoidal stage motion and the specimen force through a compliant load frame.
#include "sim/world.h"

#include <algorithm>
#include <cmath>

namespace metabench::sim {

namespace {

double sgn(double v) {
  return v > 0 ? 1.0 : (v < 0 ? -1.0 : 0.0);
}

}  // namespace

World::World(Clock& clock, WorldConfig config) : clock_(clock), config_(config), rng_(config.seed) {}

Kinematics World::evaluate(const Profile& p, double t_s) const {
  double t = std::max(0.0, t_s - p.start_s);
  const double a = p.accel;
  if (p.stopping) {
    double t_stop = std::abs(p.v0) / a;
    if (t >= t_stop) return {p.x0 + p.v0 * t_stop - sgn(p.v0) * a * t_stop * t_stop / 2, 0, false};
    return {p.x0 + p.v0 * t - sgn(p.v0) * a * t * t / 2, p.v0 - sgn(p.v0) * a * t, true};
  }
  double distance = p.target - p.x0;
  if (std::abs(distance) < 1e-12 && std::abs(p.v0) < 1e-12) return {p.target, 0, false};
  double s = distance != 0 ? sgn(distance) : sgn(-p.v0);
  double w0 = s * p.v0;     // speed towards the target
  double d = s * distance;  // distance to go, >= 0
  // Moving away, or too fast to stop in time: brake to rest first, then start again from there.
  if (w0 < 0 || w0 * w0 / (2 * a) > d + 1e-12) {
    double t1 = std::abs(p.v0) / a;
    Profile brake{p.start_s, p.x0, p.v0, 0, 0, a, true};
    if (t < t1) return evaluate(brake, t_s);
    Profile rest = p;
    rest.start_s = p.start_s + t1;
    rest.x0 = p.x0 + p.v0 * t1 - sgn(p.v0) * a * t1 * t1 / 2;
    rest.v0 = 0;
    return evaluate(rest, t_s);
  }
  double vp = std::min(p.vmax, std::sqrt(a * d + w0 * w0 / 2));
  double ta = std::abs(vp - w0) / a;
  double da = std::abs(vp * vp - w0 * w0) / (2 * a);
  double accel_sign = vp >= w0 ? 1.0 : -1.0;
  double td = vp / a;
  double dd = vp * vp / (2 * a);
  double dc = std::max(0.0, d - da - dd);
  double tc = vp > 0 ? dc / vp : 0;
  double u, w;
  bool moving = true;
  if (t < ta) {
    u = w0 * t + accel_sign * a * t * t / 2;
    w = w0 + accel_sign * a * t;
  } else if (t < ta + tc) {
    u = da + vp * (t - ta);
    w = vp;
  } else if (t < ta + tc + td) {
    double r = t - ta - tc;
    u = da + dc + vp * r - a * r * r / 2;
    w = vp - a * r;
  } else {
    u = d;
    w = 0;
    moving = false;
  }
  return {p.x0 + s * u, s * w, moving};
}

void World::commandMove(double target_mm, double speed_mm_s, double accel_mm_s2, double start_s) {
  std::lock_guard lock(mutex_);
  Kinematics k = evaluate(profile_, start_s);
  profile_ = Profile{start_s,   k.position_mm,        k.velocity_mm_s,
                     target_mm, std::abs(speed_mm_s), std::max(1e-6, accel_mm_s2),
                     false};
}

void World::commandStop(double decel_mm_s2, double start_s) {
  std::lock_guard lock(mutex_);
  Kinematics k = evaluate(profile_, start_s);
  profile_ = Profile{start_s, k.position_mm, k.velocity_mm_s, 0, 0, std::max(1e-6, decel_mm_s2), true};
}

void World::setPosition(double position_mm) {
  std::lock_guard lock(mutex_);
  profile_ = Profile{clock_.now_s(), position_mm, 0, position_mm, 0, 1, false};
}

Kinematics World::kinematicsAt(double t_s) const {
  std::lock_guard lock(mutex_);
  return evaluate(profile_, t_s);
}

void World::mount(std::shared_ptr<SpecimenModel> specimen, double contact_mm) {
  std::lock_guard lock(mutex_);
  specimen_ = std::move(specimen);
  if (specimen_) specimen_->reset();
  contact_mm_ = contact_mm;
  last_deflection_mm_ = 0;
}

void World::unmount() {
  std::lock_guard lock(mutex_);
  specimen_.reset();
}

bool World::mounted() const {
  std::lock_guard lock(mutex_);
  return specimen_ != nullptr;
}

std::map<std::string, double> World::specimenTruth() const {
  std::lock_guard lock(mutex_);
  return specimen_ ? specimen_->truth() : std::map<std::string, double>{};
}

double World::contactMm() const {
  std::lock_guard lock(mutex_);
  return contact_mm_;
}

std::vector<SpecimenMarker> World::specimenMarkers() const {
  std::lock_guard lock(mutex_);
  if (!specimen_) return {};
  std::vector<SpecimenMarker> out = specimen_->markers();
  for (auto& m : out) m.x_mm += contact_mm_;
  return out;
}

std::vector<SpecimenOccluder> World::specimenOccluders() const {
  std::lock_guard lock(mutex_);
  if (!specimen_) return {};
  std::vector<SpecimenOccluder> out = specimen_->occluders();
  for (auto& o : out)
    for (auto& v : o.polygon_mm) v.first += contact_mm_;
  return out;
}

double World::lastDeflectionMm() const {
  std::lock_guard lock(mutex_);
  return last_deflection_mm_;
}

double World::forceAt(double t_s) {
  std::lock_guard lock(mutex_);
  if (!specimen_) return 0;
  specimen_->setTime(t_s);
  Kinematics k = evaluate(profile_, t_s);
  double total = k.position_mm - contact_mm_;
  // The gauge tip is clamped to the specimen while it is deflected (so it can pull it back over its snap
  // between the two stable states); behind the rest position the tip comes free and reads nothing.
  if (total <= 0) {
    last_deflection_mm_ = 0;
    return 0;
  }
  // Solve g(d) = d + c * F(d) - total = 0 for the specimen deflection d (g increases while F' > -1/c).
  // Safeguarded secant from the previous solution (readings come in time order, so it is close): a few force
  // evaluations instead of a bisection's thirty-odd; bisection inside the bracket whenever a step leaves it.
  const double c = config_.frame_compliance_mm_per_n;
  double d = total;
  if (c > 0) {
    auto g = [&](double x) { return x + c * specimen_->peekForce(x, k.velocity_mm_s) - total; };
    double lo = total - c * 1e4, hi = total + c * 1e4;
    double x0 = std::clamp(last_deflection_mm_ > 0 ? last_deflection_mm_ : total, lo, hi);
    double g0 = g(x0);
    (g0 > 0 ? hi : lo) = x0;
    double x1 = std::clamp(x0 - g0, lo, hi);  // slope ~1: the frame is stiff next to the specimen
    d = x0;
    for (int i = 0; i < 60 && g0 != 0; ++i) {
      double g1 = g(x1);
      d = x1;
      if (g1 == 0) break;
      (g1 > 0 ? hi : lo) = x1;
      if (hi - lo < 1e-9) {
        d = 0.5 * (lo + hi);
        break;
      }
      double next = g1 != g0 ? x1 - g1 * (x1 - x0) / (g1 - g0) : 0.5 * (lo + hi);
      if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
      if (std::abs(next - x1) < 1e-10) {
        d = next;
        break;
      }
      x0 = x1;
      g0 = g1;
      x1 = next;
    }
  }
  last_deflection_mm_ = d;
  return specimen_->force(d, k.velocity_mm_s);
}

}  // namespace metabench::sim
