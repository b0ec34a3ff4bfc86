// The motion test method.
#include "daemon/methods/motion_method.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <sstream>

#include "daemon/format.h"
#include "daemon/methods/virtual_specimen.h"
#include "drivers/camera/sim_camera.h"
#include "sim/mechanism/align.h"
#include "sim/mechanism/mechanism_cell.h"
#include "sim/mechanism/slot.h"
#include "sim/mechanism/slot_calibration.h"

namespace metabench::daemon {

namespace {

constexpr double kAutoRest = -1e9;

const std::vector<sim::ParamSpec> kMotionParams = {
    {"speed_mm_s", 2.0, 0.001, 100, "handle speed along the stage axis (displacement control)"},
    {"approach_speed_mm_s", 2.0, 0.001, 1000, "speed while going to the handle's rest and back"},
    {"rest_mm", kAutoRest, -1e9, 1e9,
     "stage position where the pin holds the handle at rest; default on the simulated bench: [world] "
     "contact_mm (required on a real bench)"},
    {"clearance_mm", 1.0, 0, 100, "the run starts this far behind the rest position (tare without load)"},
    {"stroke_mm", 0.0, 0.0, 10000, "handle travel from rest; 0 = the specimen's stroke (from its file)"},
    {"max_force_n", 0.0, 0.0, 1e12,
     "run force limit; 0 = twice the predicted peak (at least 1 N), at most the bench limit"},
    {"sample_rate_hz", 0.0, 0.0, 100000, "recording rate; 0 = the bench's sample_rate_hz"},
};

std::string vertexName(const sim::mechanism::GridVertex& v) {
  return std::to_string(v.i) + "_" + std::to_string(v.j);
}

}  // namespace

const std::vector<sim::ParamSpec>& MotionMethod::params() const {
  return kMotionParams;
}

const std::vector<sim::ParamSpec>& mechanismStrokeParams() {
  return kMotionParams;
}

MotionPrediction motionPredictionFrom(const nlohmann::json& paths) {
  MotionPrediction p;
  bool first = true;
  for (const auto& [key, entry] : paths.items()) {
    p.vertex_keys.push_back(key);
    p.marker_ids.push_back(entry.at("marker_id").get<int>());
    std::vector<Eigen::Vector2d> path;
    for (const auto& q : entry.at("path")) {
      if (first) p.s_mm.push_back(q.at(0).get<double>());
      path.emplace_back(q.at(1).get<double>(), q.at(2).get<double>());
    }
    first = false;
    p.paths.push_back(std::move(path));
  }
  return p;
}

void TravelTrace::add(double t_s, double travel_mm) {
  t_s_.push_back(t_s);
  travel_mm_.push_back(travel_mm);
}

void TravelTrace::clear() {
  t_s_.clear();
  travel_mm_.clear();
}

double TravelTrace::at(double t) const {
  if (t_s_.size() < 2 || t < t_s_.front() || t > t_s_.back()) return std::numeric_limits<double>::quiet_NaN();
  auto it = std::upper_bound(t_s_.begin(), t_s_.end(), t);
  std::size_t k = std::clamp<std::size_t>(static_cast<std::size_t>(it - t_s_.begin()), 1, t_s_.size() - 1);
  const double t0 = t_s_[k - 1], t1 = t_s_[k];
  const double w = t1 > t0 ? (t - t0) / (t1 - t0) : 0;
  return travel_mm_[k - 1] + w * (travel_mm_[k] - travel_mm_[k - 1]);
}

std::size_t PairedPaths::pairs() const {
  std::size_t n = 0;
  for (const auto& m : measured) n += m.size();
  return n;
}

PairedPaths pairWithPrediction(const MotionPrediction& p, const std::vector<MarkerObservation>& seen,
                               const TravelTrace& travel) {
  const std::size_t markers = p.marker_ids.size();
  PairedPaths out;
  out.predicted.resize(markers);
  out.measured.resize(markers);
  out.travel_mm.resize(markers);
  if (p.s_mm.size() < 2) return out;
  for (const auto& o : seen) {
    if (o.marker < 0 || static_cast<std::size_t>(o.marker) >= markers) continue;
    const double s = travel.at(o.t_s);
    if (!std::isfinite(s) || s < p.s_mm.front() || s > p.s_mm.back()) continue;
    auto it = std::upper_bound(p.s_mm.begin(), p.s_mm.end(), s);
    std::size_t k =
        std::clamp<std::size_t>(static_cast<std::size_t>(it - p.s_mm.begin()), 1, p.s_mm.size() - 1);
    const double w = (s - p.s_mm[k - 1]) / (p.s_mm[k] - p.s_mm[k - 1]);
    const auto& path = p.paths[o.marker];
    out.predicted[o.marker].push_back(path[k - 1] + w * (path[k] - path[k - 1]));
    out.measured[o.marker].push_back(o.mm);
    out.travel_mm[o.marker].push_back(s);
  }
  return out;
}

MotionObserver::MotionObserver(MotionPrediction prediction)
    : p_(std::move(prediction)), lost_(p_.marker_ids.size(), 0) {}

void MotionObserver::onSample(const SampleRecord& s) {
  if (s.phase != Phase::kPush && s.phase != Phase::kReturn) return;
  travel_.add(s.t_s, s.deflection_mm);
  force_max_n_ = std::max(force_max_n_, std::abs(s.force_n));
}

void MotionObserver::onTracks(const TrackRecord* rows, std::size_t n) {
  std::lock_guard<std::mutex> lock(mutex_);
  // One call is one frame: which of the specimen's markers it saw, and how covered the missing ones were.
  std::vector<char> seen(p_.marker_ids.size(), 0);
  std::vector<double> visible(p_.marker_ids.size(), -1);
  std::int64_t frame = n ? rows[0].frame : 0;
  double t = n ? rows[0].t_s : 0;
  for (std::size_t i = 0; i < n; ++i) {
    const auto& r = rows[i];
    auto it = std::find(p_.marker_ids.begin(), p_.marker_ids.end(), r.marker_id);
    if (it == p_.marker_ids.end()) continue;
    const int m = static_cast<int>(it - p_.marker_ids.begin());
    if (r.truth) {
      truth_.push_back({r.t_s, r.frame, m, {r.x_mm, r.y_mm}});
      visible[m] = r.visible;
    } else if (r.has_mm) {
      seen_.push_back({r.t_s, r.frame, m, {r.x_mm, r.y_mm}});
      seen[m] = 1;
    }
  }
  for (std::size_t m = 0; m < p_.marker_ids.size(); ++m) {
    if (!seen[m] && !lost_[m]) {
      std::string why =
          visible[m] >= 0 && visible[m] < 0.999 ? " (covered: " + fmt(100 * visible[m]) + " % visible)" : "";
      pending_.push_back(EventRecord{0, t, "marker-lost",
                                     "marker " + std::to_string(p_.marker_ids[m]) + " (vertex " +
                                         p_.vertex_keys[m] + ") not seen from frame " +
                                         std::to_string(frame) + why});
    } else if (seen[m] && lost_[m]) {
      pending_.push_back(EventRecord{0, t, "marker-found",
                                     "marker " + std::to_string(p_.marker_ids[m]) + " (vertex " +
                                         p_.vertex_keys[m] + ") seen again at frame " +
                                         std::to_string(frame)});
    }
    lost_[m] = !seen[m];
  }
}

void MotionObserver::takeEvents(std::vector<EventRecord>& out) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (auto& e : pending_) out.push_back(std::move(e));
  pending_.clear();
}

std::vector<ResultRow> MotionObserver::results() const {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::size_t markers = p_.marker_ids.size();
  // Both paths on the measured handle position: each observation against the predicted vertex at the
  // travel the stage had at that frame.
  const PairedPaths paired = pairWithPrediction(p_, seen_, travel_);
  const auto& predicted = paired.predicted;
  const auto& measured = paired.measured;
  std::vector<ResultRow> out;
  const std::size_t pairs = paired.pairs();
  auto none = std::optional<double>();
  if (pairs >= 3) {
    const auto c = sim::mechanism::comparePaths(predicted, measured);
    out.push_back({"path_rms_mm", "measured", c.path_rms_mm, "mm"});
    out.push_back({"path_max_mm", "measured", c.path_max_mm, "mm"});
    out.push_back({"path_scale", "measured", c.alignment.scale, ""});
    for (std::size_t m = 0; m < markers; ++m) {
      out.push_back({"marker_" + p_.vertex_keys[m] + "_rms_mm", "measured",
                     measured[m].empty() ? none : std::optional<double>(c.marker_rms_mm[m]), "mm"});
    }
  } else {
    out.push_back({"path_rms_mm", "measured", none, "mm"});
    out.push_back({"path_max_mm", "measured", none, "mm"});
    out.push_back({"path_scale", "measured", none, ""});
    for (std::size_t m = 0; m < markers; ++m)
      out.push_back({"marker_" + p_.vertex_keys[m] + "_rms_mm", "measured", none, "mm"});
  }
  out.push_back(
      {"handle_force_max_n", "measured", travel_.empty() ? none : std::optional<double>(force_max_n_), "N"});
  // How well the camera saw the markers: tracked against the true centres of the same frames (simulated
  // bench only).
  if (!truth_.empty()) {
    std::map<std::pair<std::int64_t, int>, Eigen::Vector2d> truth;
    for (const auto& o : truth_) truth[{o.frame, o.marker}] = o.mm;
    double sum = 0;
    std::size_t n = 0;
    for (const auto& o : seen_) {
      auto it = truth.find({o.frame, o.marker});
      if (it == truth.end()) continue;
      sum += (o.mm - it->second).squaredNorm();
      ++n;
    }
    out.push_back(
        {"tracking_rms_mm", "measured", n ? std::optional<double>(std::sqrt(sum / n)) : none, "mm"});
  }
  std::vector<char> any(markers, 0);
  for (const auto& o : seen_) any[o.marker] = 1;
  out.push_back(
      {"markers_tracked", "measured", static_cast<double>(std::count(any.begin(), any.end(), 1)), ""});
  return out;
}

Prepared MotionMethod::prepare(const SpecimenInfo& specimen, const sim::ParamValues& given,
                               Bench& bench) const {
  sim::ParamValues p;
  try {
    p = sim::resolveParams(kMotionParams, given);
  } catch (const sim::ParamError& e) {
    throw MethodError(e.what());
  }
  MechanismStroke drive = planMechanismStroke(specimen, p, bench, name());
  Prepared out = std::move(drive.prepared);
  Plan& plan = out.plan;
  const auto& q = out.params;
  Step engage = moveStep(Phase::kApproach, drive.rest_mm, false, q.at("approach_speed_mm_s"),
                         "handle at rest on the pin");
  engage.sets_contact = true;
  plan.steps = {
      moveStep(Phase::kSetup, drive.start_mm, false, q.at("approach_speed_mm_s"),
               "go behind the rest position", false),
      tareStep(),
      engage,
      moveStep(Phase::kPush, drive.stroke_mm, true, q.at("speed_mm_s"),
               "drive the handle through the stroke"),
      moveStep(Phase::kReturn, 0, true, q.at("speed_mm_s"), "drive it back to rest"),
      moveStep(Phase::kRetract, drive.start_mm, false, q.at("approach_speed_mm_s"),
               "leave the rest position"),
  };
  if (std::string why = checkPlan(plan, bench); !why.empty()) throw MethodError(why);
  return out;
}

MechanismStrokePrediction predictMechanismStroke(const SpecimenInfo& specimen, double stroke_mm) {
  MechanismStrokePrediction out;
  const sim::CellSpec cell = specimen.cell();
  sim::mechanism::SlotOptions slot;
  std::optional<sim::mechanism::CalibratedSlot> calibrated;
  try {
    out.mechanism = sim::mechanismOf(cell);
    slot = sim::slotOptionsOf(cell);
    if (stroke_mm > 0) slot.stroke_cells = stroke_mm / slot.cell_size_mm;
    out.slot = sim::mechanism::predictSlotCached(out.mechanism, slot);
    out.marker_ids = sim::markerIdsOf(cell, out.mechanism);
    if (!cell.calibration.empty()) calibrated = sim::calibratedSlotOf(cell, out.slot.stroke_mm);
  } catch (const sim::ParamError& e) {
    throw MethodError(std::string("specimen: ") + e.what());
  } catch (const sim::mechanism::MechanismError& e) {
    throw MethodError(std::string("specimen: ") + e.what());
  }
  if (out.slot.solver_failures > 0) {
    throw MethodError("the simulator did not converge on " + std::to_string(out.slot.solver_failures) +
                      " samples of the stroke; check the mechanism file and stroke_mm");
  }
  const auto& prediction = out.slot;
  // The curves and paths over the stage deflection d at the nominal drive's samples: nominal, the handle at
  // d (its paths compare with themselves exactly); calibrated, the CalibratedSlot's (the handle lagging,
  // friction against each direction).
  nlohmann::json paths = nlohmann::json::object(), push = nlohmann::json::array(),
                 back = nlohmann::json::array();
  std::vector<std::vector<Eigen::Vector2d>> at(prediction.forward.size());
  double peak = 0, k_max = 0, last_d = 0, last_f = 0;
  for (std::size_t i = 0; i < prediction.forward.size(); ++i) {
    const double d = prediction.forward[i].s_mm;
    const double f = calibrated ? calibrated->gaugeForce(d, +1) : prediction.forward[i].force_n;
    at[i] = calibrated ? calibrated->trackedAt(d) : prediction.forward[i].tracked_mm;
    push.push_back({d, f});
    peak = std::max(peak, std::abs(f));
    if (i > 0 && d - last_d > 1e-9) k_max = std::max(k_max, std::abs(f - last_f) / (d - last_d));
    last_d = d;
    last_f = f;
  }
  if (calibrated) {
    for (std::size_t i = prediction.forward.size(); i-- > 0;) {
      const double d = prediction.forward[i].s_mm, f = calibrated->gaugeForce(d, -1);
      back.push_back({d, f});
      peak = std::max(peak, std::abs(f));
    }
  }
  for (std::size_t k = 0; k < prediction.track.size(); ++k) {
    nlohmann::json path = nlohmann::json::array();
    for (std::size_t i = 0; i < prediction.forward.size(); ++i)
      path.push_back({prediction.forward[i].s_mm, at[i][k].x(), at[i][k].y()});
    paths[vertexName(prediction.track[k])] = {{"marker_id", out.marker_ids[k]}, {"path", path}};
  }
  nlohmann::json outline = nlohmann::json::array();
  for (const auto& c : prediction.outlines) {
    nlohmann::json corners = nlohmann::json::array();
    for (const auto& q : c.corners_mm) corners.push_back({q.x(), q.y()});
    outline.push_back({{"cell", std::to_string(c.i) + "_" + std::to_string(c.j)},
                       {"type", std::string(1, static_cast<char>(c.type))},
                       {"corners", corners}});
  }
  // The file's cover plates at rest (type "C"), drawn over the cells by the report.
  const auto& mech = out.mechanism;
  for (std::size_t k = 0; k < mech.covers.size(); ++k) {
    nlohmann::json corners = nlohmann::json::array();
    for (const auto& q : mech.covers[k].polygon) {
      const Eigen::Vector2d b = prediction.axis.toBench(q, prediction.cell_size_mm);
      corners.push_back({b.x(), b.y()});
    }
    outline.push_back(
        {{"cell", std::to_string(mech.covers[k].cell.i) + "_" + std::to_string(mech.covers[k].cell.j)},
         {"type", "C"},
         {"corners", corners}});
  }
  out.curve = {{"push", push}, {"return", back}, {"paths", paths}, {"outline", outline}};
  // Predicted: the handle force, and the scale of a print as drawn (the path errors are measured against the
  // prediction, so it has none of its own).
  out.rows = {{"path_scale", "predicted", 1.0, ""}, {"handle_force_max_n", "predicted", peak, "N"}};
  out.peak_force_n = peak;
  out.max_stiffness_n_per_mm = k_max;
  return out;
}

MechanismStroke planMechanismStroke(const SpecimenInfo& specimen, sim::ParamValues p, Bench& bench,
                                    const std::string& method) {
  const sim::MechanismType type;
  if (specimen.cell_type != type.name()) {
    throw MethodError("the " + method + " method needs a mechanism specimen; " + specimen.label + " is a " +
                      specimen.cell_type);
  }
  if (!bench.camera() || !bench.tracking().enabled) {
    throw MethodError("the " + method +
                      " method tracks the mechanism's markers: the bench needs a camera device and a "
                      "[tracking] table");
  }
  const auto& cfg = bench.config();
  if (p["rest_mm"] == kAutoRest) {
    if (!bench.world())
      throw MethodError("give rest_mm: the stage position where the pin holds the handle at rest");
    p["rest_mm"] = bench.worldSettings().contact_mm;
  }
  if (p["sample_rate_hz"] == 0) p["sample_rate_hz"] = cfg.sample_rate_hz;
  MechanismStrokePrediction predicted = predictMechanismStroke(specimen, p["stroke_mm"]);
  const sim::mechanism::SlotPrediction& prediction = predicted.slot;
  const double stroke = prediction.stroke_mm;
  p["stroke_mm"] = stroke;
  const double peak = predicted.peak_force_n, k_max = predicted.max_stiffness_n_per_mm;
  if (p["max_force_n"] == 0)
    p["max_force_n"] = std::min(std::max(2.0 * peak, 1.0), bench.safety().machineMaxForceN());
  if (peak > p["max_force_n"]) {
    throw MethodError("dry run: the predicted handle force " + fmt(peak) + " N exceeds max_force_n " +
                      fmt(p["max_force_n"]) + " N");
  }
  const double rest = p["rest_mm"], start = rest - p["clearance_mm"];
  const drivers::TravelLimits travel = bench.safety().machineTravel();
  if (start < travel.min_mm || rest + stroke > travel.max_mm) {
    throw MethodError("the stroke " + fmt(start) + " .. " + fmt(rest + stroke) + " mm (rest " + fmt(rest) +
                      " mm, clearance, stroke " + fmt(stroke) + " mm) leaves the stage travel [" +
                      fmt(travel.min_mm) + ", " + fmt(travel.max_mm) + "] mm");
  }
  // Markers in the view (the simulated bench knows its camera's projection; a real camera's view is the
  // technician's to check).
  const std::vector<int>& ids = predicted.marker_ids;
  // The tracker must report them, and nothing else on the bench may carry the same id.
  const auto& only = bench.tracking().ids;
  for (std::size_t k = 0; k < ids.size(); ++k) {
    if (!only.empty() && std::find(only.begin(), only.end(), ids[k]) == only.end()) {
      throw MethodError("marker " + std::to_string(ids[k]) + " (vertex " + vertexName(prediction.track[k]) +
                        ") is not among the [tracking] ids the tracker reports");
    }
  }
  if (auto* cam = dynamic_cast<drivers::SimCamera*>(bench.camera())) {
    for (const auto& fixed : cam->config().markers) {
      if (std::find(ids.begin(), ids.end(), fixed.id) != ids.end()) {
        throw MethodError("marker " + std::to_string(fixed.id) +
                          " of the specimen is also a marker of the camera's scene (devices.camera "
                          "marker_ids); give the specimen other ids (markers=... or marker_id_base)");
      }
    }
    const double y0 = cam->config().specimen_y_mm;
    const auto size = cam->resolution();
    for (const auto* stroke_samples : {&prediction.forward}) {
      for (const auto& sample : *stroke_samples) {
        for (std::size_t k = 0; k < sample.tracked_mm.size(); ++k) {
          const cv::Point2d px =
              cam->project({rest + sample.tracked_mm[k].x(), y0 + sample.tracked_mm[k].y()});
          if (px.x < 0 || px.y < 0 || px.x >= size.width || px.y >= size.height) {
            throw MethodError("marker " + std::to_string(ids[k]) + " (vertex " +
                              vertexName(prediction.track[k]) +
                              ") leaves the camera's view at handle travel " + fmt(sample.s_mm) + " mm");
          }
        }
      }
    }
  }
  const double k_series = bench.seriesStiffnessNPerMm(k_max);
  MechanismStroke result;
  Prepared& out = result.prepared;
  Plan& plan = out.plan;
  plan.sample_rate_hz = p["sample_rate_hz"];
  plan.frame_compliance_mm_per_n = bench.frameComplianceMmPerN();
  plan.track.required = true;  // the paths are the measurement
  plan.limits.max_force_n = p["max_force_n"];
  plan.limits.min_position_mm = bench.stage().travel().min_mm;
  plan.limits.max_position_mm = rest + stroke + 0.5;
  plan.limits.max_speed_mm_s = std::max(p["speed_mm_s"], p["approach_speed_mm_s"]);
  plan.max_stiffness_n_per_mm = k_series;
  out.params = p;
  out.predicted_curve = std::move(predicted.curve);
  out.predicted = std::move(predicted.rows);
  out.dry_run = {{"predicted_peak_force_n", peak},
                 {"max_force_n", p["max_force_n"]},
                 {"stroke_mm", stroke},
                 {"max_stiffness_n_per_mm", k_series},
                 {"travel_window_mm", {plan.limits.min_position_mm, plan.limits.max_position_mm}},
                 {"stage_travel_mm", {travel.min_mm, travel.max_mm}}};
  if (bench.world()) {
    const auto truth = virtualPrint(specimen, bench.worldSettings())->truth();
    for (const char* key : {"path_rms_mm", "path_max_mm", "path_scale", "handle_force_max_n"}) {
      if (auto it = truth.find(key); it != truth.end())
        out.truth.push_back({key, "sim_truth", it->second,
                             std::string(key) == "path_scale" ? ""
                             : key[0] == 'h'                  ? "N"
                                                              : "mm"});
    }
    for (const auto& v : prediction.track) {
      const std::string key = "marker_" + vertexName(v) + "_rms_mm";
      if (auto it = truth.find(key); it != truth.end())
        out.truth.push_back({key, "sim_truth", it->second, "mm"});
    }
  }
  result.rest_mm = rest;
  result.start_mm = start;
  result.stroke_mm = stroke;
  return result;
}

void MotionMethod::mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench,
                         const ResumePoint*) const {
  bench.world()->mount(virtualPrint(specimen, bench.worldSettings()),
                       prepared.params.at("rest_mm").get<double>());
}

std::vector<ResultRow> MotionMethod::analyse(const SpecimenInfo&, const Prepared&, const RunSamples&) const {
  return {};  // the observer's results replace this
}

Repredicted MotionMethod::repredict(const SpecimenInfo& specimen, const nlohmann::json& params,
                                    bool imported) const {
  if (imported) throw MethodError("the motion method has no imported runs to predict again");
  double stroke = 0;
  if (params.is_object() && params.contains("stroke_mm") && params["stroke_mm"].is_number())
    stroke = params["stroke_mm"].get<double>();
  MechanismStrokePrediction p = predictMechanismStroke(specimen, stroke);
  return {std::move(p.rows), std::move(p.curve)};
}

std::unique_ptr<RunObserver> MotionMethod::observer(const SpecimenInfo&, const Prepared& prepared) const {
  return std::make_unique<MotionObserver>(motionPredictionFrom(prepared.predicted_curve.at("paths")));
}

}  // namespace metabench::daemon
