// The durability test method and its online observer.
#include "daemon/methods/durability_method.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "daemon/format.h"
#include "daemon/methods/mechanism_cycles.h"
#include "daemon/methods/virtual_specimen.h"
#include "sim/mechanism/mechanism_cell.h"
#include "sim/mechanism/mechanism_wear.h"

namespace metabench::daemon {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A spring's durability run: the stroke parameters of `spring`, the cycling ones and the snap criteria.
std::vector<sim::ParamSpec> makeSpringParams() {
  std::vector<sim::ParamSpec> out = springStrokeParams();
  for (auto& spec : out) {
    if (spec.name == "speed_mm_s") {
      spec.fallback = 5.0;
      spec.help = "cycling speed (displacement control)";
    }
  }
  const std::vector<sim::ParamSpec> cycling = durabilityCyclingParams();
  out.insert(out.end(), cycling.begin(), cycling.end());
  const std::vector<sim::ParamSpec> own = {
      {"stop_on_no_snap", 1, 0, 1, "springs: stop at the first cycle that does not snap both ways (1 = on)"},
      {"break_force_n", 0, 0, 1e6,
       "springs: a cycle whose charge force stays below this counts as broken and stops the run; 0 = 20 % of "
       "the predicted charge force"},
  };
  out.insert(out.end(), own.begin(), own.end());
  return out;
}

const std::vector<sim::ParamSpec>& springDurabilityParams() {
  static const std::vector<sim::ParamSpec> params = makeSpringParams();
  return params;
}

// Both lists, for `metabench methods`: the spring's, then the mechanism's own keys.
const std::vector<sim::ParamSpec>& allDurabilityParams() {
  static const std::vector<sim::ParamSpec> params = [] {
    std::vector<sim::ParamSpec> out = springDurabilityParams();
    for (const auto& spec : mechanismDurabilityParams()) {
      bool known = false;
      for (const auto& s : out) known = known || s.name == spec.name;
      if (!known) out.push_back(spec);
    }
    return out;
  }();
  return params;
}

bool has(const std::vector<sim::ParamSpec>& specs, const std::string& name) {
  for (const auto& s : specs)
    if (s.name == name) return true;
  return false;
}

// A parameter of the other kind of durability run is refused with what it is for.
void refuseOtherKinds(const sim::ParamValues& given, const std::vector<sim::ParamSpec>& own,
                      const SpecimenInfo& specimen, const char* belongs_to) {
  for (const auto& [key, value] : given) {
    if (!has(own, key) && has(allDurabilityParams(), key)) {
      throw MethodError("parameter '" + key + "' of the durability method applies to " + belongs_to +
                        ", not to " + specimen.label + " (a " + specimen.cell_type + ")");
    }
  }
}

std::optional<double> number(const nlohmann::json& j, const char* key) {
  if (!j.contains(key) || !j[key].is_number()) return std::nullopt;
  return j[key].get<double>();
}

}  // namespace

std::vector<sim::ParamSpec> durabilityCyclingParams() {
  return {
      {"cycles", 0, 1, 1e7, "required: the number of cycles after the characterisation cycle 0"},
      {"dwell_s", 0, 0, 3600, "pause at each turning point"},
      {"stop_drop_pct", 0, 0, 100,
       "stop when stop_consecutive cycles in a row have a charge force (springs) or peak handle force "
       "(mechanisms) this far below the reference; 0 = off"},
      {"stop_consecutive", 3, 1, 1000, "cycles in a row beyond a stop threshold that stop the run"},
      {"ref_cycles", 10, 1, 1000, "the reference force is the mean of cycles 1..ref_cycles"},
      {"max_duration_h", 0, 0, 1e5, "stop at the end of the cycle that passes this run time; 0 = no limit"},
      {"raw_every", 0, 0, 1e7,
       "cycles whose raw samples are kept: 0 or 'log' = cycles 0-10, 20, 30 .. 100, 200 .. 1000, 2000 ..; "
       "N = every Nth cycle"},
      {"raw_keep_last", 20, 0, 1000, "also keep the raw samples of this many cycles before the run ends"},
  };
}

void ReferenceDrop::add(double force_n) {
  if (n_ < ref_cycles_) {
    sum_ += force_n;
    ++n_;
    early_.push_back(force_n);
    if (n_ == ref_cycles_) {
      reference_ = sum_ / n_;
      // Cycles 1..ref_cycles are judged now that the reference is known: the trailing run below it counts.
      consecutive_ = 0;
      for (auto it = early_.rbegin(); it != early_.rend() && *it < threshold(); ++it) ++consecutive_;
      early_.clear();
      early_.shrink_to_fit();
    }
    return;
  }
  consecutive_ = force_n < threshold() ? consecutive_ + 1 : 0;
}

double ReferenceDrop::mean() const {
  return std::isfinite(reference_) ? reference_ : n_ > 0 ? sum_ / n_ : kNaN;
}

void ReferenceDrop::save(nlohmann::json& j) const {
  j["ref_sum_n"] = sum_;
  j["ref_n"] = n_;
  j["consecutive"] = consecutive_;
  j["reference_n"] = std::isfinite(reference_) ? nlohmann::json(reference_) : nlohmann::json();
  if (!early_.empty()) j["early_n"] = early_;
}

void ReferenceDrop::load(const nlohmann::json& j) {
  sum_ = j.value("ref_sum_n", 0.0);
  n_ = j.value("ref_n", 0);
  consecutive_ = j.value("consecutive", 0);
  reference_ = number(j, "reference_n").value_or(kNaN);
  early_.clear();
  if (j.contains("early_n")) early_ = j["early_n"].get<std::vector<double>>();
}

const std::vector<sim::ParamSpec>& DurabilityMethod::params() const {
  return allDurabilityParams();
}

std::optional<double> DurabilityMethod::paramWord(const std::string& name, const std::string& word) const {
  if ((name == "raw_every" || name == "track_every") && word == "log") return 0.0;
  if (name == "stop_on_no_snap" && (word == "on" || word == "off")) return word == "on" ? 1.0 : 0.0;
  return std::nullopt;
}

Prepared DurabilityMethod::prepare(const SpecimenInfo& specimen, const sim::ParamValues& given,
                                   Bench& bench) const {
  if (specimen.cell_type == sim::MechanismType().name()) {
    refuseOtherKinds(given, mechanismDurabilityParams(), specimen, "bistable springs");
    return prepareMechanismDurability(specimen, given, bench);
  }
  refuseOtherKinds(given, springDurabilityParams(), specimen, "mechanisms");
  sim::ParamValues p;
  try {
    p = sim::resolveParams(springDurabilityParams(), given);
  } catch (const sim::ParamError& e) {
    throw MethodError(e.what());
  }
  if (!given.count("cycles")) throw MethodError("parameter 'cycles' is required (1 .. 10000000)");
  if (p["cycles"] != std::floor(p["cycles"])) throw MethodError("parameter 'cycles' must be a whole number");
  SpringStroke stroke = planSpringStroke(specimen, p, bench);
  const auto& q = stroke.along.quantities;
  if (!stroke.stop_early) {
    throw MethodError("durability cycles a bistable spring through both snaps; the model predicts that " +
                      specimen.label + " does not snap (not bistable)");
  }
  if (p["break_force_n"] == 0) p["break_force_n"] = 0.2 * q.charge_force_n;

  Prepared out;
  Plan& plan = out.plan;
  plan.sample_rate_hz = p["sample_rate_hz"];
  plan.frame_compliance_mm_per_n = bench.frameComplianceMmPerN();
  plan.limits = stroke.limits;
  plan.max_stiffness_n_per_mm = stroke.k_series;
  plan.raw.every = static_cast<std::int32_t>(p["raw_every"]);
  plan.raw.keep_last = static_cast<std::int32_t>(p["raw_keep_last"]);
  const double start = p["start_mm"];
  Step push = pushUntilStep(Phase::kPush, p["travel_mm"], p["speed_mm_s"], p["stop_force_n"],
                            stroke.arm_below_n, "push through the snap to the turning point");
  push.sets_turn = true;
  std::vector<Step> body{push};
  if (p["dwell_s"] > 0)
    body.push_back(holdStep(Phase::kHold, p["dwell_s"], "dwell in the second stable state"));
  body.push_back(moveStep(Phase::kReturn, 0, true, p["speed_mm_s"], "pull back through the snap to contact"));
  if (p["dwell_s"] > 0)
    body.push_back(holdStep(Phase::kHold, p["dwell_s"], "dwell in the first stable state"));
  plan.steps = {
      moveStep(Phase::kSetup, start, false, p["approach_speed_mm_s"], "go to start", false),
      tareStep(),
      approachStep(start + p["search_mm"], p["approach_speed_mm_s"], p["contact_force_n"],
                   "approach to contact"),
      cycleStep(std::move(body), static_cast<std::int32_t>(p["cycles"]), "cycles"),
      moveStep(Phase::kRetract, start, false, p["approach_speed_mm_s"], "retract"),
  };
  if (std::string why = checkPlan(plan, bench); !why.empty()) throw MethodError(why);
  out.params = p;
  auto keep = [](const std::vector<ResultRow>& rows) {
    std::vector<ResultRow> kept;
    for (const auto& r : rows) {
      if (r.name == "charge_force_n" || r.name == "trigger_force_n" || r.name == "stroke_mm")
        kept.push_back(r);
    }
    return kept;
  };
  out.predicted = keep(springRows(q, "predicted"));
  out.truth = keep(springTruthRows(specimen, stroke, p, bench));
  double cycle_s = 2 * stroke.predicted_stop_mm / p["speed_mm_s"] + 2 * p["dwell_s"];
  out.dry_run = stroke.dry_run;
  out.dry_run["predicted_cycle_s"] = cycle_s;
  out.dry_run["predicted_duration_h"] = cycle_s * (p["cycles"] + 1) / 3600.0;
  return out;
}

void DurabilityMethod::mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench,
                             const ResumePoint* resume) const {
  if (specimen.cell_type == sim::MechanismType().name()) {
    auto print = virtualPrint(specimen, bench.worldSettings());
    bench.world()->mount(print, prepared.params.at("rest_mm").get<double>());  // mounting resets it
    // A resumed run meets the print with the wear of the full strokes it has been through.
    auto* wearing = dynamic_cast<sim::mechanism::WearingMechanism*>(print.get());
    if (resume && resume->next_cycle > 0 && wearing) {
      std::lock_guard lock(bench.world()->mutex());
      wearing->wearCycles(resume->next_cycle, prepared.params.at("stroke_mm").get<double>());
    }
    return;
  }
  auto spring = virtualSpring(specimen, bench.worldSettings());
  bench.world()->mount(spring, bench.worldSettings().contact_mm);  // a fresh print (mounting resets it)
  if (resume && resume->next_cycle > 0) {
    // The simulated world does not outlive the daemon, but the print does: a resumed run meets the specimen
    // with the wear of the cycles it has been through (the fatigue law's damage for full cycles between
    // contact and the turning point). Set once mounted, before anything moves.
    auto truth = spring->truth();
    double life = truth["fatigue_life_cycles"], m = truth["fatigue_exponent"],
           a_ref = truth["fatigue_reference_mm"];
    double amplitude = resume->turn_mm.value_or(prepared.dry_run.value("predicted_push_end_mm", a_ref));
    if (life > 0 && a_ref > 0) {
      std::lock_guard lock(bench.world()->mutex());
      spring->setDamage(resume->next_cycle * std::pow(amplitude / a_ref, m) / life);
    }
  }
}

std::vector<ResultRow> DurabilityMethod::analyse(const SpecimenInfo&, const Prepared&,
                                                 const RunSamples&) const {
  throw std::logic_error("durability results come from its observer");
}

std::unique_ptr<RunObserver> DurabilityMethod::observer(const SpecimenInfo& specimen,
                                                        const Prepared& prepared) const {
  const auto& p = prepared.params;
  if (specimen.cell_type == sim::MechanismType().name()) {
    MechanismCycleCriteria m;
    m.stop_path_rms_mm = p.at("stop_path_rms_mm");
    m.stop_drop_pct = p.at("stop_drop_pct");
    m.stop_consecutive = p.at("stop_consecutive").get<int>();
    m.ref_cycles = p.at("ref_cycles").get<int>();
    m.max_duration_s = p.at("max_duration_h").get<double>() * 3600.0;
    m.track = prepared.plan.track;
    return std::make_unique<MechanismCycleObserver>(
        motionPredictionFrom(prepared.predicted_curve.at("paths")), m);
  }
  DurabilityCriteria c;
  c.stop_drop_pct = p["stop_drop_pct"];
  c.stop_consecutive = p["stop_consecutive"].get<int>();
  c.ref_cycles = p["ref_cycles"].get<int>();
  c.stop_on_no_snap = p["stop_on_no_snap"].get<double>() != 0;
  c.break_force_n = p["break_force_n"];
  c.max_duration_s = p["max_duration_h"].get<double>() * 3600.0;
  double charge = 0;
  for (const auto& r : prepared.predicted) {
    if (r.name == "charge_force_n" && r.value) charge = *r.value;
  }
  c.snap_band_n = std::max(0.05 * charge, 0.01);
  c.predicted_turn_mm = prepared.dry_run.value("predicted_push_end_mm", 0.0);
  return std::make_unique<DurabilityObserver>(c);
}

// The observer.

void DurabilityObserver::onSample(const SampleRecord& s) {
  // Samples outside the cycles (the approach) only carry the work integral up to cycle 0.
  analysis::Stroke stroke = analysis::Stroke::kOther;
  if (s.cycle >= 0) {
    if (s.cycle != cycle_) {
      cycle_acc_.begin();
      cycle_ = s.cycle;
    }
    if (s.phase == Phase::kPush) stroke = analysis::Stroke::kPush;
    if (s.phase == Phase::kReturn) stroke = analysis::Stroke::kReturn;
  }
  cycle_acc_.add(s.deflection_mm, s.force_n, stroke);
}

CycleEnd DurabilityObserver::onCycleEnd(std::int32_t cycle, double t_s) {
  CycleEnd out;
  if (cycle_ != cycle) cycle_acc_.begin();  // no sample in this cycle: nothing was measured
  const analysis::CycleSummary sum = cycle_acc_.summary();
  CycleRecord& r = out.row;
  r.charge_force_n = sum.charge_force_n;
  r.trigger_force_n = sum.trigger_force_n;
  r.stroke_mm = sum.stroke_mm;
  r.energy_in_mj = sum.energy_in_mj;
  r.energy_out_mj = sum.energy_out_mj;
  r.hysteresis_mj = sum.hysteresis_mj;
  r.snapped = sum.snapped();
  const double charge = std::isfinite(sum.charge_force_n) ? sum.charge_force_n : 0.0;
  const double max_push_mm = sum.max_push_mm;
  last_cycle_ = cycle;
  last_charge_ = charge;
  cycle_ = -1;  // the next sample starts the next cycle afresh

  if (cycle == 0) {
    first_charge_ = charge;
    first_row_ = r;
    // The characterisation cycle found the turning point; it must be where the model expects it.
    if (c_.predicted_turn_mm > 0 &&
        std::abs(max_push_mm - c_.predicted_turn_mm) > c_.turn_tolerance * c_.predicted_turn_mm) {
      out.fail = true;
      out.detail = "characterisation cycle: the push turned at " + fmt(max_push_mm) +
                   " mm from contact, the model expects " + fmt(c_.predicted_turn_mm) + " mm (± " +
                   fmt(c_.turn_tolerance * 100) + " %); check the specimen and its parameters";
      return out;
    }
  } else {
    drop_.add(charge);
  }

  if (charge < c_.break_force_n) {
    out.stop = "break";
    out.detail =
        "charge force " + fmt(charge) + " N stayed below break_force_n " + fmt(c_.break_force_n) + " N";
  } else if (c_.stop_on_no_snap && !sum.snapped()) {
    out.stop = "no_snap";
    out.detail = std::string("the spring did not snap ") +
                 (!sum.snapped_through ? "through on the push" : "back on the return") + " (charge force " +
                 fmt(charge) + " N)";
  } else if (c_.stop_drop_pct > 0 && std::isfinite(drop_.reference()) &&
             drop_.consecutive() >= c_.stop_consecutive) {
    out.stop = "force_drop";
    out.detail = std::to_string(drop_.consecutive()) + " cycles in a row below " +
                 fmt(100 - c_.stop_drop_pct) + " % of the reference " + fmt(drop_.reference()) +
                 " N (this cycle " + fmt(charge) + " N)";
  } else if (c_.max_duration_s > 0 && t_s >= c_.max_duration_s) {
    out.stop = "duration";
    out.detail = "run time " + fmt(t_s / 3600) + " h reached max_duration_h " + fmt(c_.max_duration_s / 3600);
  }
  return out;
}

nlohmann::json DurabilityObserver::state() const {
  nlohmann::json j{
      {"last_cycle", last_cycle_}, {"first_charge_n", first_charge_}, {"last_charge_n", last_charge_}};
  drop_.save(j);
  auto value = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); };
  j["first"] = {value(first_row_.charge_force_n), value(first_row_.trigger_force_n),
                value(first_row_.stroke_mm)};
  return j;
}

void DurabilityObserver::restore(const nlohmann::json& j) {
  if (!j.is_object()) throw std::runtime_error("durability checkpoint: not an object");
  last_cycle_ = j.value("last_cycle", -1);
  first_charge_ = j.value("first_charge_n", 0.0);
  last_charge_ = j.value("last_charge_n", 0.0);
  drop_.load(j);
  if (j.contains("first") && j["first"].is_array() && j["first"].size() == 3) {
    auto at = [&](int i) { return j["first"][i].is_number() ? j["first"][i].get<double>() : kNaN; };
    first_row_.charge_force_n = at(0);
    first_row_.trigger_force_n = at(1);
    first_row_.stroke_mm = at(2);
  }
}

std::vector<ResultRow> DurabilityObserver::results() const {
  auto v = [](double x) -> std::optional<double> {
    if (!std::isfinite(x)) return std::nullopt;
    return x;
  };
  const double reference = drop_.mean();
  double drop = std::isfinite(reference) && reference > 0 && last_cycle_ >= 1
                    ? (reference - last_charge_) / reference * 100.0
                    : kNaN;
  return {{"charge_force_n", "measured", v(first_row_.charge_force_n), "N"},
          {"trigger_force_n", "measured", v(first_row_.trigger_force_n), "N"},
          {"stroke_mm", "measured", v(first_row_.stroke_mm), "mm"},
          {"cycles_completed", "measured",
           last_cycle_ >= 0 ? std::optional<double>(last_cycle_) : std::nullopt, "cycles"},
          {"reference_charge_force_n", "measured", v(reference), "N"},
          {"last_charge_force_n", "measured", last_cycle_ >= 1 ? v(last_charge_) : std::nullopt, "N"},
          {"charge_force_drop_pct", "measured", v(drop), "%"}};
}

}  // namespace metabench::daemon
