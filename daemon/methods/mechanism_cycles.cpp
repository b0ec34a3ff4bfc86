// Durability cycling of mechanisms: the plan and the per-cycle observer.
#include "daemon/methods/mechanism_cycles.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "daemon/format.h"
#include "sim/mechanism/align.h"

namespace metabench::daemon {

namespace {

std::vector<sim::ParamSpec> makeParams() {
  std::vector<sim::ParamSpec> out = mechanismStrokeParams();
  for (auto& spec : out) {
    if (spec.name == "speed_mm_s") {
      spec.fallback = 5.0;
      spec.help = "cycling speed of the handle along the stage axis (displacement control)";
    }
  }
  const std::vector<sim::ParamSpec> cycling = durabilityCyclingParams();
  out.insert(out.end(), cycling.begin(), cycling.end());
  const std::vector<sim::ParamSpec> own = {
      {"stop_path_rms_mm", 0, 0, 1000,
       "mechanisms: stop when stop_consecutive tracked cycles in a row have a path error (RMS) above this; "
       "0 = off"},
      {"track_every", 0, 0, 1e7,
       "mechanisms: cycles the camera tracks: 0 or 'log' = cycles 0-10, 20, 30 .. 100, 200 .. 1000, 2000 ..; "
       "N = every Nth cycle",
       true},
      {"frames_per_cycle", 30, 0, 100000,
       "mechanisms: frames grabbed in a tracked cycle (the capture rate is set from the predicted travel "
       "time, at most the camera's rate); 0 = the [tracking] rate"},
  };
  out.insert(out.end(), own.begin(), own.end());
  return out;
}

// How many of cycles 0..last the policy tracks.
std::int64_t trackedCycles(const TrackPolicy& t, std::int64_t last) {
  if (t.every > 0) return last / t.every + 1;
  std::int64_t n = std::min<std::int64_t>(last, 10) + 1;
  for (std::int64_t decade = 10; decade <= last; decade *= 10) {
    for (std::int64_t k = 1; k <= 9; ++k) n += k * decade > 10 && k * decade <= last;
  }
  return n;
}

std::optional<double> finite(double v) {
  if (!std::isfinite(v)) return std::nullopt;
  return v;
}

}  // namespace

const std::vector<sim::ParamSpec>& mechanismDurabilityParams() {
  static const std::vector<sim::ParamSpec> params = makeParams();
  return params;
}

Prepared prepareMechanismDurability(const SpecimenInfo& specimen, const sim::ParamValues& given,
                                    Bench& bench) {
  sim::ParamValues p;
  try {
    p = sim::resolveParams(mechanismDurabilityParams(), given);
  } catch (const sim::ParamError& e) {
    throw MethodError(e.what());
  }
  if (!given.count("cycles")) throw MethodError("parameter 'cycles' is required (1 .. 10000000)");
  if (p["cycles"] != std::floor(p["cycles"])) throw MethodError("parameter 'cycles' must be a whole number");
  MechanismStroke drive = planMechanismStroke(specimen, p, bench, "durability");
  Prepared out = std::move(drive.prepared);
  const auto& q = out.params;
  const double speed = q.at("speed_mm_s"), dwell = q.at("dwell_s");
  const auto cycles = static_cast<std::int32_t>(q.at("cycles").get<double>());
  Plan& plan = out.plan;
  plan.raw.every = static_cast<std::int32_t>(q.at("raw_every").get<double>());
  plan.raw.keep_last = static_cast<std::int32_t>(q.at("raw_keep_last").get<double>());
  // Tracking: only the scheduled cycles, at a rate that gives them about frames_per_cycle frames over the
  // handle's travel (the dwell at the ends shows nothing new).
  const double travel_s = 2 * drive.stroke_mm / speed;
  const double frames = q.at("frames_per_cycle");
  plan.track.cycles_only = true;
  plan.track.every = static_cast<std::int32_t>(q.at("track_every").get<double>());
  plan.track.frame_rate_hz = frames > 0 ? frames / travel_s : 0.0;

  std::vector<Step> body{
      moveStep(Phase::kPush, drive.stroke_mm, true, speed, "drive the handle through the stroke")};
  if (dwell > 0) body.push_back(holdStep(Phase::kHold, dwell, "dwell at the end of the stroke"));
  body.push_back(moveStep(Phase::kReturn, 0, true, speed, "drive it back to rest"));
  if (dwell > 0) body.push_back(holdStep(Phase::kHold, dwell, "dwell at rest"));
  Step engage = moveStep(Phase::kApproach, drive.rest_mm, false, q.at("approach_speed_mm_s"),
                         "handle at rest on the pin");
  engage.sets_contact = true;
  plan.steps = {
      moveStep(Phase::kSetup, drive.start_mm, false, q.at("approach_speed_mm_s"),
               "go behind the rest position", false),
      tareStep(),
      engage,
      cycleStep(std::move(body), cycles, "cycles"),
      moveStep(Phase::kRetract, drive.start_mm, false, q.at("approach_speed_mm_s"),
               "leave the rest position"),
  };
  if (std::string why = checkPlan(plan, bench); !why.empty()) throw MethodError(why);

  // Of the motion method's prediction and truth, what a cycle summary compares with.
  auto keep = [](const std::vector<ResultRow>& rows) {
    std::vector<ResultRow> kept;
    for (const auto& r : rows) {
      if (r.name == "handle_force_max_n" || r.name == "path_rms_mm" || r.name == "path_max_mm" ||
          r.name == "path_scale")
        kept.push_back(r);
    }
    return kept;
  };
  out.predicted = keep(out.predicted);
  out.truth = keep(out.truth);
  const double cycle_s = travel_s + 2 * dwell;
  out.dry_run["predicted_cycle_s"] = cycle_s;
  out.dry_run["predicted_duration_h"] = cycle_s * (cycles + 1) / 3600.0;
  out.dry_run["tracked_cycles"] = trackedCycles(plan.track, cycles);
  out.dry_run["tracking_frame_rate_hz"] = plan.track.frame_rate_hz;
  return out;
}

// The observer.

MechanismCycleObserver::MechanismCycleObserver(MotionPrediction prediction, MechanismCycleCriteria criteria)
    : p_(std::move(prediction)), c_(criteria), drop_(criteria.ref_cycles, criteria.stop_drop_pct) {}

void MechanismCycleObserver::onSample(const SampleRecord& s) {
  if (s.cycle < 0) return;  // the approach and the retract are not a cycle's
  if (s.cycle != cycle_) {
    cycle_ = s.cycle;
    travel_.clear();
    force_max_n_ = kNaN;
    energy_.begin();
  }
  analysis::Stroke stroke = analysis::Stroke::kOther;
  if (s.phase == Phase::kPush || s.phase == Phase::kReturn) {
    stroke = s.phase == Phase::kPush ? analysis::Stroke::kPush : analysis::Stroke::kReturn;
    travel_.add(s.t_s, s.deflection_mm);
    force_max_n_ =
        std::isfinite(force_max_n_) ? std::max(force_max_n_, std::abs(s.force_n)) : std::abs(s.force_n);
  }
  energy_.add(s.deflection_mm, s.force_n, stroke);
}

void MechanismCycleObserver::onTracks(const TrackRecord* rows, std::size_t n) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (std::size_t i = 0; i < n; ++i) {
    const auto& r = rows[i];
    if (r.truth || !r.has_mm) continue;
    auto it = std::find(p_.marker_ids.begin(), p_.marker_ids.end(), r.marker_id);
    if (it == p_.marker_ids.end()) continue;  // not one of the specimen's markers
    seen_.push_back({r.t_s, r.frame, static_cast<int>(it - p_.marker_ids.begin()), {r.x_mm, r.y_mm}});
  }
}

CycleEnd MechanismCycleObserver::onCycleEnd(std::int32_t cycle, double t_s) {
  CycleEnd out;
  CycleRecord& r = out.row;
  const bool sampled = cycle_ == cycle;
  r.charge_force_n = r.trigger_force_n = r.stroke_mm = kNaN;
  r.snapped.reset();
  if (sampled) {
    const analysis::CycleSummary sum = energy_.summary();
    r.energy_in_mj = sum.energy_in_mj;
    r.energy_out_mj = sum.energy_out_mj;
    r.hysteresis_mj = sum.hysteresis_mj;
    r.handle_force_max_n = force_max_n_;
  } else {
    r.energy_in_mj = r.energy_out_mj = r.hysteresis_mj = kNaN;
  }
  // The cycle's marker observations: those taken up to its end (a later frame belongs to the next cycle).
  std::vector<MarkerObservation> mine;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto later =
        std::stable_partition(seen_.begin(), seen_.end(), [&](const auto& o) { return o.t_s <= t_s; });
    mine.assign(seen_.begin(), later);
    seen_.erase(seen_.begin(), later);
  }
  const bool tracked = c_.track.tracks(cycle);
  double scale = kNaN;
  if (tracked) {
    std::vector<char> any(p_.marker_ids.size(), 0);
    for (const auto& o : mine) any[static_cast<std::size_t>(o.marker)] = 1;
    r.markers_tracked = static_cast<int>(std::count(any.begin(), any.end(), 1));
    if (sampled) {
      const PairedPaths paired = pairWithPrediction(p_, mine, travel_);
      if (paired.pairs() >= 3) {
        const auto cmp = sim::mechanism::comparePaths(paired.predicted, paired.measured);
        r.path_rms_mm = cmp.path_rms_mm;
        r.path_max_mm = cmp.path_max_mm;
        scale = cmp.alignment.scale;
      }
    }
  }
  const double force = r.handle_force_max_n;
  last_cycle_ = cycle;
  last_force_n_ = force;
  if (std::isfinite(r.path_rms_mm)) {
    last_path_rms_mm_ = r.path_rms_mm;
    last_tracked_cycle_ = cycle;
  }
  cycle_ = -1;  // the next sample starts the next cycle afresh
  travel_.clear();

  if (cycle == 0) {
    first_force_n_ = force;
    first_rms_mm_ = r.path_rms_mm;
    first_max_mm_ = r.path_max_mm;
    first_scale_ = scale;
    first_markers_ = r.markers_tracked;
  } else {
    drop_.add(std::isfinite(force) ? force : 0.0);
    if (tracked) {
      const bool above = c_.stop_path_rms_mm > 0 && r.path_rms_mm > c_.stop_path_rms_mm;
      path_streak_ = above ? path_streak_ + 1 : 0;
    }
  }

  if (tracked && r.markers_tracked == 0) {
    out.stop = "no_markers";
    out.detail = "cycle " + std::to_string(cycle) + " was tracked but none of the specimen's " +
                 std::to_string(p_.marker_ids.size()) +
                 " markers was seen (camera, lighting, or markers covered or come off)";
  } else if (c_.stop_path_rms_mm > 0 && path_streak_ >= c_.stop_consecutive) {
    out.stop = "path_error";
    out.detail = std::to_string(path_streak_) + " tracked cycles in a row with a path error above " +
                 fmt(c_.stop_path_rms_mm) + " mm RMS (this cycle " + fmt(r.path_rms_mm) + " mm, cycle 0 " +
                 fmt(first_rms_mm_) + " mm)";
  } else if (c_.stop_drop_pct > 0 && std::isfinite(drop_.reference()) &&
             drop_.consecutive() >= c_.stop_consecutive) {
    out.stop = "force_drop";
    out.detail = std::to_string(drop_.consecutive()) + " cycles in a row with a peak handle force below " +
                 fmt(100 - c_.stop_drop_pct) + " % of the reference " + fmt(drop_.reference()) +
                 " N (this cycle " + fmt(force) + " N)";
  } else if (c_.max_duration_s > 0 && t_s >= c_.max_duration_s) {
    out.stop = "duration";
    out.detail = "run time " + fmt(t_s / 3600) + " h reached max_duration_h " + fmt(c_.max_duration_s / 3600);
  }
  return out;
}

nlohmann::json MechanismCycleObserver::state() const {
  auto value = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); };
  nlohmann::json j{{"last_cycle", last_cycle_},
                   {"path_streak", path_streak_},
                   {"last_force_n", value(last_force_n_)},
                   {"last_path_rms_mm", value(last_path_rms_mm_)},
                   {"last_tracked_cycle", last_tracked_cycle_},
                   {"first",
                    {{"force_n", value(first_force_n_)},
                     {"path_rms_mm", value(first_rms_mm_)},
                     {"path_max_mm", value(first_max_mm_)},
                     {"path_scale", value(first_scale_)},
                     {"markers", first_markers_}}}};
  drop_.save(j);
  return j;
}

void MechanismCycleObserver::restore(const nlohmann::json& j) {
  if (!j.is_object()) throw std::runtime_error("mechanism durability checkpoint: not an object");
  auto number = [](const nlohmann::json& o, const char* key) {
    return o.contains(key) && o[key].is_number() ? o[key].get<double>() : kNaN;
  };
  last_cycle_ = j.value("last_cycle", -1);
  path_streak_ = j.value("path_streak", 0);
  last_force_n_ = number(j, "last_force_n");
  last_path_rms_mm_ = number(j, "last_path_rms_mm");
  last_tracked_cycle_ = j.value("last_tracked_cycle", -1);
  if (j.contains("first") && j["first"].is_object()) {
    const auto& f = j["first"];
    first_force_n_ = number(f, "force_n");
    first_rms_mm_ = number(f, "path_rms_mm");
    first_max_mm_ = number(f, "path_max_mm");
    first_scale_ = number(f, "path_scale");
    first_markers_ = f.value("markers", -1);
  }
  drop_.load(j);
}

std::vector<ResultRow> MechanismCycleObserver::results() const {
  const double reference = drop_.mean();
  const double drop =
      std::isfinite(reference) && reference > 0 && last_cycle_ >= 1 && std::isfinite(last_force_n_)
          ? (reference - last_force_n_) / reference * 100.0
          : kNaN;
  auto count = [](double v) { return v >= 0 ? std::optional<double>(v) : std::nullopt; };
  return {
      {"handle_force_max_n", "measured", finite(first_force_n_), "N"},
      {"path_rms_mm", "measured", finite(first_rms_mm_), "mm"},
      {"path_max_mm", "measured", finite(first_max_mm_), "mm"},
      {"path_scale", "measured", finite(first_scale_), ""},
      {"markers_tracked", "measured", count(first_markers_), ""},
      {"cycles_completed", "measured", count(last_cycle_), "cycles"},
      {"reference_handle_force_n", "measured", finite(reference), "N"},
      {"last_handle_force_max_n", "measured", last_cycle_ >= 1 ? finite(last_force_n_) : std::nullopt, "N"},
      {"handle_force_drop_pct", "measured", finite(drop), "%"},
      {"last_path_rms_mm", "measured", last_tracked_cycle_ >= 1 ? finite(last_path_rms_mm_) : std::nullopt,
       "mm"},
      {"last_tracked_cycle", "measured", count(last_tracked_cycle_), "cycles"}};
}

}  // namespace metabench::daemon
