// The frame method.
#include "daemon/methods/frame_method.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "daemon/format.h"
#include "daemon/methods/virtual_specimen.h"
#include "sim/stop/rigid_stop.h"

namespace metabench::daemon {

namespace {

const std::vector<sim::ParamSpec> kFrameParams = {
    {"max_force_n", 20, 0.1, 1e6, "the push stops at this force (keep it low: the stop is rigid)"},
    {"speed_mm_s", 0.01, 0.0001, 10, "push and return speed"},
    {"approach_speed_mm_s", 0.05, 0.0001, 100, "speed while seeking contact and retracting"},
    {"contact_force_n", 0.0, 0.0, 1000,
     "force that counts as contact; 0 = the bench's [safety] contact_force_n"},
    {"start_mm", -1e9, -1e9, 1e9,
     "stage position the approach starts from; default: the stage's lower limit"},
    {"search_mm", 20.0, 0.01, 1000, "longest approach before giving up on contact"},
    {"sample_rate_hz", 0.0, 0.0, 100000, "recording rate; 0 = the bench's sample_rate_hz"},
};

// The largest frame compliance the push allows for before it gives up reaching max_force_n (mm/N).
constexpr double kMaxComplianceMmPerN = 0.05;

double stopStiffness(const SpecimenInfo& specimen) {
  try {
    const sim::CellSpec spec = sim::RigidStopType().resolve(specimen.cell());
    return spec.params.at("stiffness_n_per_mm");
  } catch (const sim::ParamError& e) {
    throw MethodError(std::string("specimen parameters: ") + e.what());
  }
}

}  // namespace

const std::vector<sim::ParamSpec>& FrameMethod::params() const {
  return kFrameParams;
}

double travelPerNewton(const std::vector<double>& travel_mm, const std::vector<double>& force_n,
                       double from_n, double to_n, double* r2) {
  double n = 0, sf = 0, sx = 0, sff = 0, sfx = 0, sxx = 0;
  for (std::size_t i = 0; i < force_n.size(); ++i) {
    const double f = force_n[i], x = travel_mm[i];
    if (f < from_n || f > to_n) continue;
    n += 1;
    sf += f;
    sx += x;
    sff += f * f;
    sfx += f * x;
    sxx += x * x;
  }
  if (n < 10) return std::numeric_limits<double>::quiet_NaN();
  const double vf = sff - sf * sf / n, cfx = sfx - sf * sx / n, vx = sxx - sx * sx / n;
  if (!(vf > 0)) return std::numeric_limits<double>::quiet_NaN();
  if (r2) *r2 = vx > 0 ? cfx * cfx / (vf * vx) : 1.0;
  return cfx / vf;
}

Prepared FrameMethod::prepare(const SpecimenInfo& specimen, const sim::ParamValues& given,
                              Bench& bench) const {
  if (specimen.cell_type != sim::RigidStopType().name())
    throw MethodError("the frame method needs a rigid_stop specimen; " + specimen.label + " is a " +
                      specimen.cell_type);
  sim::ParamValues p;
  try {
    p = sim::resolveParams(kFrameParams, given);
  } catch (const sim::ParamError& e) {
    throw MethodError(e.what());
  }
  const auto& cfg = bench.config();
  const drivers::TravelLimits travel = bench.safety().machineTravel();
  if (p["start_mm"] == -1e9) p["start_mm"] = travel.min_mm;
  if (p["contact_force_n"] == 0) p["contact_force_n"] = cfg.safety.contact_force_n;
  if (p["sample_rate_hz"] == 0) p["sample_rate_hz"] = cfg.sample_rate_hz;
  const double k_stop = stopStiffness(specimen);
  const double machine_max = bench.safety().machineMaxForceN();
  if (p["max_force_n"] > 0.8 * machine_max)
    throw MethodError("max_force_n " + fmt(p["max_force_n"]) +
                      " N is above 80 % of the bench's force limit " + fmt(machine_max) +
                      " N; a rigid stop gives no room to stop in");
  if (p["contact_force_n"] >= 0.5 * p["max_force_n"])
    throw MethodError("contact_force_n must be below half of max_force_n");
  // Travel past contact: enough for the largest frame compliance the push allows for.
  const double push_mm = p["max_force_n"] * (kMaxComplianceMmPerN + 1.0 / k_stop);
  const double compliance = bench.frameComplianceMmPerN();
  // The stiffest the series can be: the block with the frame's compliance as it stands (at least a tenth of
  // the configured one, so an underestimated frame does not hide a stiff series from the overshoot rule).
  const double k_series =
      1.0 / (1.0 / k_stop + std::max(0.1 * cfg.frame_compliance_mm_per_n,
                                     std::min(compliance, cfg.frame_compliance_mm_per_n)));
  Prepared out;
  Plan& plan = out.plan;
  plan.sample_rate_hz = p["sample_rate_hz"];
  plan.frame_compliance_mm_per_n = compliance;
  plan.max_stiffness_n_per_mm = k_series;
  RunLimits& limits = plan.limits;
  // Above the push's own stop: the limit trips only if the push overshoots it.
  limits.max_force_n = std::min(1.25 * p["max_force_n"], machine_max);
  limits.min_position_mm = bench.stage().travel().min_mm;
  limits.max_position_mm = std::max(p["start_mm"] + p["search_mm"] + push_mm, bench.stage().travel().min_mm);
  limits.max_speed_mm_s = std::max(p["speed_mm_s"], p["approach_speed_mm_s"]);
  if (p["start_mm"] < travel.min_mm || p["start_mm"] > travel.max_mm)
    throw MethodError("start_mm " + fmt(p["start_mm"]) + " mm is outside the stage travel");
  const double start = p["start_mm"];
  plan.steps = {
      moveStep(Phase::kSetup, start, false, p["approach_speed_mm_s"], "go to start", false),
      tareStep(),
      approachStep(start + p["search_mm"], p["approach_speed_mm_s"], p["contact_force_n"],
                   "approach to contact"),
      pushUntilStep(Phase::kPush, push_mm, p["speed_mm_s"], p["max_force_n"], 1e12,
                    "push the stop to max_force_n"),
      moveStep(Phase::kReturn, 0, true, p["speed_mm_s"], "return to contact"),
      moveStep(Phase::kRetract, start, false, p["approach_speed_mm_s"], "retract"),
  };
  if (std::string why = checkPlan(plan, bench); !why.empty()) throw MethodError(why);
  out.params = p;
  // Predicted: the compliance in use now (what every run's deflection subtracts).
  out.predicted = {{"frame_compliance_mm_per_n", "predicted", compliance, "mm/N"}};
  out.dry_run = {{"max_stiffness_n_per_mm", k_series},
                 {"push_mm", push_mm},
                 {"max_force_n", limits.max_force_n},
                 {"frame_compliance_in_use_mm_per_n", compliance},
                 {"frame_calibration_id", bench.frameCalibrationId()}};
  if (bench.world())
    out.truth = {
        {"frame_compliance_mm_per_n", "sim_truth", bench.worldSettings().frame_compliance_mm_per_n, "mm/N"}};
  return out;
}

void FrameMethod::mount(const SpecimenInfo& specimen, const Prepared&, Bench& bench,
                        const ResumePoint*) const {
  bench.world()->mount(virtualPrint(specimen, bench.worldSettings()), bench.worldSettings().contact_mm);
}

std::vector<ResultRow> FrameMethod::analyse(const SpecimenInfo& specimen, const Prepared& prepared,
                                            const RunSamples& s) const {
  // Stage travel from contact = deflection + the compliance subtracted at the time.
  const double used = prepared.plan.frame_compliance_mm_per_n;
  const double k_stop = stopStiffness(specimen);
  const double top = prepared.params.value("max_force_n", 20.0);
  std::vector<double> push_x, push_f, back_x, back_f;
  for (std::size_t i = 0; i < s.force_n.size(); ++i) {
    const double travel = s.deflection_mm[i] + used * s.force_n[i];
    if (s.phase[i] == static_cast<int>(Phase::kPush)) {
      push_x.push_back(travel);
      push_f.push_back(s.force_n[i]);
    } else if (s.phase[i] == static_cast<int>(Phase::kReturn)) {
      back_x.push_back(travel);
      back_f.push_back(s.force_n[i]);
    }
  }
  // The straight part: 20-90 % of the push force (the toe of the contact and the turn left out).
  double r2 = 0, r2_back = 0;
  const double slope = travelPerNewton(push_x, push_f, 0.2 * top, 0.9 * top, &r2);
  const double slope_back = travelPerNewton(back_x, back_f, 0.2 * top, 0.9 * top, &r2_back);
  if (!std::isfinite(slope))
    throw std::runtime_error("too few push samples between 20 and 90 % of max_force_n (" +
                             std::to_string(push_f.size()) + " push samples)");
  auto value = [](double x) -> std::optional<double> {
    if (!std::isfinite(x)) return std::nullopt;
    return x;
  };
  return {{"frame_compliance_mm_per_n", "measured", value(slope - 1.0 / k_stop), "mm/N"},
          {"frame_compliance_return_mm_per_n", "measured", value(slope_back - 1.0 / k_stop), "mm/N"},
          {"linearity_r2", "measured", value(r2), ""}};
}

}  // namespace metabench::daemon
