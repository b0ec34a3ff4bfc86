// The spring test method.
#include "daemon/methods/spring_method.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "analysis/spring/spring_features.h"
#include "daemon/format.h"
#include "daemon/methods/virtual_specimen.h"
#include "sim/spring/spring_cell.h"

namespace metabench::daemon {

namespace {

const std::vector<sim::ParamSpec> kSpringParams = {
    {"speed_mm_s", 1.0, 0.001, 1000, "stroke speed (displacement control)"},
    {"approach_speed_mm_s", 2.0, 0.001, 1000, "speed while seeking contact and retracting"},
    {"max_force_n", 0.0, 0.0, 1e12,
     "run force limit: |force| above it stops the stage; 0 = twice the predicted peak, at most the bench "
     "limit"},
    {"travel_mm", 0.0, 0.0, 1000,
     "longest push from contact; 0 = the model's travel past its second stable state"},
    {"stop_force_n", 0.0, 0.0, 1e6,
     "past the snap, the push stops once the force is back up to this; 0 = half the predicted charge force"},
    {"contact_force_n", 0.0, 0.0, 1000,
     "force that counts as contact; 0 = the bench's [safety] contact_force_n"},
    {"start_mm", -1e9, -1e9, 1e9,
     "stage position the approach starts from; default: the stage's lower limit"},
    {"search_mm", 20.0, 0.01, 1000, "longest approach before giving up on contact"},
    {"sample_rate_hz", 0.0, 0.0, 100000,
     "recording rate; 0 = the bench's sample_rate_hz (safety always checks at least at the bench rate)"},
};

}  // namespace

std::vector<ResultRow> springRows(const analysis::SpringQuantities& q, const std::string& source) {
  auto v = [](double x) -> std::optional<double> {
    if (!std::isfinite(x)) return std::nullopt;
    return x;
  };
  return {{"charge_force_n", source, v(q.charge_force_n), "N"},
          {"trigger_force_n", source, q.bistable ? v(q.trigger_force_n) : std::nullopt, "N"},
          {"stroke_mm", source, q.bistable ? v(q.stroke_mm) : std::nullopt, "mm"},
          {"charge_energy_mj", source, q.bistable ? v(q.charge_energy_mj) : std::nullopt, "mJ"},
          {"trigger_energy_mj", source, q.bistable ? v(q.trigger_energy_mj) : std::nullopt, "mJ"},
          {"output_energy_mj", source, q.bistable ? v(q.output_energy_mj) : std::nullopt, "mJ"},
          {"bistable", source, q.bistable ? 1.0 : 0.0, ""}};
}

namespace {

nlohmann::json curveJson(const std::vector<analysis::CurvePoint>& points) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& p : points) out.push_back({p.d_mm, p.f_n});
  return out;
}

// The prediction as stored for reports (NaN key points become null).
nlohmann::json predictionJson(const analysis::SpringPrediction& p) {
  const auto& k = p.points;
  return {{"push", curveJson(p.forward)},
          {"return", curveJson(p.back)},
          {"key_points",
           {{"start_mm", k.start_mm},
            {"charge_peak_mm", k.charge_peak_mm},
            {"charge_peak_n", k.charge_peak_n},
            {"unstable_mm", k.unstable_mm},
            {"stable_mm", k.stable_mm},
            {"valley_mm", k.valley_mm},
            {"valley_n", k.valley_n},
            {"return_unstable_mm", k.return_unstable_mm}}}};
}

}  // namespace

const std::vector<SpringQuantity>& springQuantityNames() {
  static const std::vector<SpringQuantity> names = {{"charge_force_n", "N"},
                                                    {"trigger_force_n", "N"},
                                                    {"stroke_mm", "mm"},
                                                    {"charge_energy_mj", "mJ"},
                                                    {"trigger_energy_mj", "mJ"},
                                                    {"output_energy_mj", "mJ"},
                                                    {"bistable", ""}};
  return names;
}

const std::vector<sim::ParamSpec>& SpringMethod::params() const {
  return kSpringParams;
}

const std::vector<sim::ParamSpec>& springStrokeParams() {
  return kSpringParams;
}

std::unique_ptr<sim::VirtualSpring> specimenSpringPredictor(const SpecimenInfo& specimen) {
  if (specimen.cell_type != sim::BistableSpringType().name()) {
    throw MethodError("this method needs a bistable_spring specimen; " + specimen.label + " is a " +
                      specimen.cell_type);
  }
  try {
    return sim::springPredictorOf(specimen.cell());
  } catch (const sim::ParamError& e) {
    throw MethodError(std::string("specimen parameters: ") + e.what());
  }
}

analysis::SpringPrediction predictSpecimenSpring(const SpecimenInfo& specimen, double travel_mm) {
  return analysis::virtualSpringTruth(*specimenSpringPredictor(specimen), travel_mm, 800);
}

SpringAlong predictSpringAlong(const SpecimenInfo& specimen, sim::ParamValues& p) {
  SpringAlong out;
  // The prediction (with the specimen's calibration) doubles as the dry run.
  auto predictor = specimenSpringPredictor(specimen);
  double travel_mm = p["travel_mm"] > 0 ? p["travel_mm"] : predictor->trueModel().travelMm();
  p["travel_mm"] = travel_mm;
  out.prediction = analysis::virtualSpringTruth(*predictor, travel_mm, 800);
  const auto& q = out.prediction.quantities;
  // Past the snap the curve climbs steeply into the second stable state's wall: push only until the force is
  // back up to stop_force_n, once it has been clearly negative (the pull valley).
  out.stop_early = q.bistable && q.trigger_force_n > 0;
  if (p["stop_force_n"] == 0) p["stop_force_n"] = 0.5 * q.charge_force_n;
  out.arm_below_n = -0.25 * q.trigger_force_n;
  double predicted_peak = 0, predicted_stop_mm = travel_mm;
  bool armed = false;
  for (const auto& pt : out.prediction.forward) {
    predicted_peak = std::max(predicted_peak, std::abs(pt.f_n));
    armed = armed || pt.f_n < out.arm_below_n;
    if (out.stop_early && armed && pt.f_n >= p["stop_force_n"]) {
      predicted_stop_mm = pt.d_mm;
      break;
    }
  }
  for (const auto& pt : out.prediction.back) {
    if (pt.d_mm <= predicted_stop_mm) predicted_peak = std::max(predicted_peak, std::abs(pt.f_n));
  }
  out.predicted_stop_mm = predicted_stop_mm;
  out.predicted_peak_n = predicted_peak;
  // What this run is predicted to record: the predictor along the plan's path (push to the predicted stop,
  // then back), as the hidden truth follows the virtual specimen's own path.
  out.along = out.stop_early && predicted_stop_mm < travel_mm
                  ? analysis::virtualSpringTruth(*predictor, predicted_stop_mm, 800)
                  : out.prediction;
  return out;
}

SpringStroke planSpringStroke(const SpecimenInfo& specimen, sim::ParamValues& p, Bench& bench) {
  const auto& cfg = bench.config();
  drivers::TravelLimits travel = bench.safety().machineTravel();
  if (p["start_mm"] == -1e9) p["start_mm"] = travel.min_mm;
  if (p["contact_force_n"] == 0) p["contact_force_n"] = cfg.safety.contact_force_n;
  if (p["sample_rate_hz"] == 0) p["sample_rate_hz"] = cfg.sample_rate_hz;

  SpringStroke out;
  static_cast<SpringAlong&>(out) = predictSpringAlong(specimen, p);
  const double travel_mm = p["travel_mm"];
  const double predicted_peak = out.predicted_peak_n, predicted_stop_mm = out.predicted_stop_mm;

  if (p["max_force_n"] == 0)
    p["max_force_n"] = std::min(2.0 * predicted_peak, bench.safety().machineMaxForceN());
  // The steepest slope along the predicted path (both strokes, up to where the push turns), in series with
  // the load frame: how fast the force can rise while the stage stops.
  double k_specimen = 0;
  auto slopes = [&](const std::vector<analysis::CurvePoint>& curve) {
    for (std::size_t i = 1; i < curve.size(); ++i) {
      if (curve[i].d_mm > predicted_stop_mm && curve[i - 1].d_mm > predicted_stop_mm) continue;
      double dd = curve[i].d_mm - curve[i - 1].d_mm;
      if (std::abs(dd) > 1e-9)
        k_specimen = std::max(k_specimen, std::abs((curve[i].f_n - curve[i - 1].f_n) / dd));
    }
  };
  slopes(out.prediction.forward);
  slopes(out.prediction.back);
  double k_series = bench.seriesStiffnessNPerMm(k_specimen);
  // Enough recorded samples for the analysis: at least 100 over the push stroke.
  double stroke_samples = travel_mm / p["speed_mm_s"] * p["sample_rate_hz"];
  if (stroke_samples < 100) {
    throw MethodError("sample_rate_hz " + fmt(p["sample_rate_hz"]) + " Hz records only " +
                      fmt(stroke_samples) + " samples over the " + fmt(travel_mm) + " mm push at " +
                      fmt(p["speed_mm_s"]) +
                      " mm/s; at least 100 are needed (raise sample_rate_hz or lower speed_mm_s)");
  }

  RunLimits& limits = out.limits;
  limits.max_force_n = p["max_force_n"];
  limits.min_position_mm = bench.stage().travel().min_mm;
  limits.max_position_mm =
      std::max(p["start_mm"] + p["search_mm"] + travel_mm, bench.stage().travel().min_mm);
  limits.max_speed_mm_s = std::max(p["speed_mm_s"], p["approach_speed_mm_s"]);
  if (p["start_mm"] < travel.min_mm || p["start_mm"] > travel.max_mm) {
    throw MethodError("start_mm " + fmt(p["start_mm"]) + " mm is outside the stage travel");
  }
  if (predicted_peak > p["max_force_n"]) {
    throw MethodError("dry run: the predicted peak force " + fmt(predicted_peak) + " N exceeds max_force_n " +
                      fmt(p["max_force_n"]) + " N; raise max_force_n or check the specimen");
  }
  if (p["contact_force_n"] >= p["max_force_n"])
    throw MethodError("contact_force_n must be below max_force_n");
  out.k_series = k_series;
  double rate = bench.checkRateHz(p["sample_rate_hz"]);
  out.dry_run = {
      {"predicted_peak_force_n", predicted_peak},
      {"predicted_push_end_mm", predicted_stop_mm},
      {"max_force_n", p["max_force_n"]},
      {"bench_force_limit_n", bench.safety().machineMaxForceN()},
      {"max_stiffness_n_per_mm", k_series},
      {"check_rate_hz", rate},
      {"worst_overshoot_n", k_series * bench.safety().stopDistance(limits.max_speed_mm_s, rate).total()},
      {"travel_window_mm", {limits.min_position_mm, limits.max_position_mm}},
      {"stage_travel_mm", {travel.min_mm, travel.max_mm}}};
  return out;
}

std::vector<ResultRow> springTruthRows(const SpecimenInfo& specimen, const SpringStroke& stroke,
                                       const sim::ParamValues& p, Bench& bench) {
  if (!bench.world()) return {};
  // The hidden truth along the path the plan will take: hysteresis makes the return depend on where the
  // push turned, so the virtual specimen's own stop point is found with the same criterion.
  auto virt = virtualSpring(specimen, bench.worldSettings());
  double turn_mm = p.at("travel_mm");
  if (stroke.stop_early) {
    bool armed = false;
    for (const auto& [d, f] : virt->quasiStaticStroke(p.at("travel_mm"), 4000).first) {
      armed = armed || f < stroke.arm_below_n;
      if (armed && f >= p.at("stop_force_n")) {
        turn_mm = d;
        break;
      }
    }
  }
  return springRows(analysis::virtualSpringTruth(*virt, turn_mm, 4000).quantities, "sim_truth");
}

Prepared SpringMethod::prepare(const SpecimenInfo& specimen, const sim::ParamValues& given,
                               Bench& bench) const {
  sim::ParamValues p;
  try {
    p = sim::resolveParams(kSpringParams, given);
  } catch (const sim::ParamError& e) {
    throw MethodError(e.what());
  }
  SpringStroke stroke = planSpringStroke(specimen, p, bench);
  Prepared out;
  Plan& plan = out.plan;
  plan.sample_rate_hz = p["sample_rate_hz"];
  plan.frame_compliance_mm_per_n = bench.frameComplianceMmPerN();
  plan.limits = stroke.limits;
  plan.max_stiffness_n_per_mm = stroke.k_series;
  double start = p["start_mm"];
  double travel_mm = p["travel_mm"];
  Step push = stroke.stop_early
                  ? pushUntilStep(Phase::kPush, travel_mm, p["speed_mm_s"], p["stop_force_n"],
                                  stroke.arm_below_n, "push through the snap into the second stable state")
                  : moveStep(Phase::kPush, travel_mm, true, p["speed_mm_s"], "push");
  plan.steps = {
      moveStep(Phase::kSetup, start, false, p["approach_speed_mm_s"], "go to start", false),
      tareStep(),
      approachStep(start + p["search_mm"], p["approach_speed_mm_s"], p["contact_force_n"],
                   "approach to contact"),
      push,
      moveStep(Phase::kReturn, 0, true, p["speed_mm_s"], "return to the first stable state"),
      moveStep(Phase::kRetract, start, false, p["approach_speed_mm_s"], "retract"),
  };
  if (std::string why = checkPlan(plan, bench); !why.empty()) throw MethodError(why);
  out.params = p;
  // Its quantities and its curve are stored with the run; reports draw them.
  out.predicted = springRows(stroke.along.quantities, "predicted");
  out.predicted_curve = predictionJson(stroke.along);
  out.dry_run = stroke.dry_run;
  out.truth = springTruthRows(specimen, stroke, p, bench);
  return out;
}

void SpringMethod::mount(const SpecimenInfo& specimen, const Prepared&, Bench& bench,
                         const ResumePoint*) const {
  bench.world()->mount(virtualSpring(specimen, bench.worldSettings()), bench.worldSettings().contact_mm);
}

std::vector<ResultRow> SpringMethod::analyse(const SpecimenInfo&, const Prepared&,
                                             const RunSamples& s) const {
  std::vector<analysis::CurvePoint> forward, back;
  for (std::size_t i = 0; i < s.force_n.size(); ++i) {
    if (s.phase[i] == static_cast<int>(Phase::kPush)) forward.push_back({s.deflection_mm[i], s.force_n[i]});
    if (s.phase[i] == static_cast<int>(Phase::kReturn)) back.push_back({s.deflection_mm[i], s.force_n[i]});
  }
  if (forward.size() < 10 || back.size() < 10) {
    throw std::runtime_error("too few samples on the stroke (" + std::to_string(forward.size()) + " push, " +
                             std::to_string(back.size()) + " return)");
  }
  return springRows(analysis::springQuantities(forward, back), "measured");
}

RecordingAnalysis SpringMethod::analyseRecording(const SpecimenInfo& specimen,
                                                 const RunSamples& samples) const {
  auto predictor = specimenSpringPredictor(specimen);
  double deepest = 0;
  for (double d : samples.deflection_mm) deepest = std::max(deepest, d);
  if (!(deepest > 0)) throw MethodError("the recording never deflects the specimen past its contact");
  // The prediction along the recorded stroke: to its deepest point and back.
  const auto predicted = analysis::virtualSpringTruth(*predictor, deepest, 800);
  RecordingAnalysis out;
  out.params = {{"travel_mm", deepest}};
  out.predicted = springRows(predicted.quantities, "predicted");
  out.predicted_curve = predictionJson(predicted);
  try {
    out.measured = analyse(specimen, Prepared{}, samples);
  } catch (const std::runtime_error& e) {
    throw MethodError(e.what());
  }
  return out;
}

Repredicted SpringMethod::repredict(const SpecimenInfo& specimen, const nlohmann::json& params,
                                    bool imported) const {
  sim::ParamValues p;
  for (const auto& [k, v] : params.items())
    if (v.is_number()) p[k] = v.get<double>();
  Repredicted out;
  if (imported) {
    const double travel = p.count("travel_mm") ? p["travel_mm"] : 0;
    if (!(travel > 0)) throw MethodError("the imported run has no recorded stroke (travel_mm)");
    const auto predicted = analysis::virtualSpringTruth(*specimenSpringPredictor(specimen), travel, 800);
    out.predicted = springRows(predicted.quantities, "predicted");
    out.predicted_curve = predictionJson(predicted);
    return out;
  }
  for (const auto& s : kSpringParams)
    if (!p.count(s.name)) p[s.name] = s.fallback;
  const SpringAlong along = predictSpringAlong(specimen, p);
  out.predicted = springRows(along.along.quantities, "predicted");
  out.predicted_curve = predictionJson(along.along);
  return out;
}

}  // namespace metabench::daemon
