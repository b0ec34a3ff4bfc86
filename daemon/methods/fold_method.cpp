// The fold test method.
#include "daemon/methods/fold_method.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <sstream>

#include "daemon/format.h"
#include "daemon/methods/virtual_specimen.h"
#include "sim/fold/fold_cell.h"

namespace metabench::daemon {

namespace {

const std::vector<sim::ParamSpec> kFoldParams = {
    {"speed_mm_s", 0.5, 0.001, 100, "compression speed (displacement control)"},
    {"approach_speed_mm_s", 2.0, 0.001, 1000, "speed while seeking contact and retracting"},
    {"compression_mm", 0.0, 0.0, 1000,
     "longest compression from contact; 0 = the model's maximum compression of the row"},
    {"stop_force_n", 0.0, 0.0, 1e6,
     "once every cell has folded, the compression ends when the force is past this; 0 = half the highest "
     "predicted fold force"},
    {"max_force_n", 0.0, 0.0, 1e12,
     "run force limit: |force| above it stops the stage; 0 = twice the predicted peak, at most the bench "
     "limit"},
    {"contact_force_n", 0.0, 0.0, 1000,
     "force that counts as contact; 0 = the bench's [safety] contact_force_n"},
    {"start_mm", -1e9, -1e9, 1e9,
     "stage position the approach starts from; default: the stage's lower limit"},
    {"search_mm", 10.0, 0.01, 1000,
     "longest approach before giving up on contact (the travel window is start + search + compression)"},
    {"sample_rate_hz", 0.0, 0.0, 100000, "recording rate; 0 = the bench's sample_rate_hz"},
    {"min_drop_n", 0.0, 0.0, 1e6,
     "smallest force drop that counts as a fold; 0 = automatic from the gauge noise "
     "(analysis/fold/README.md)"},
    {"marker_id_base", 10, 0, 1000, "with live tracking: the marker on cell k has id marker_id_base + k"},
};

std::optional<double> finite(double x) {
  if (!std::isfinite(x)) return std::nullopt;
  return x;
}

// Least-squares slope of force over compression on the rise to the first fold, between 20 % and 80 % of
// its force (the same band the detector fits on the measured curve).
double predictedStiffness(const sim::CellPrediction& p) {
  if (p.events.empty()) return std::numeric_limits<double>::quiet_NaN();
  const double f1 = p.events.front().force_n;
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const auto& pt : p.push) {
    if (pt.d_mm >= p.events.front().d_mm) break;  // the fold itself: its peak and the drop after it
    if (pt.f_n < 0.2 * f1 || pt.f_n > 0.8 * f1) continue;
    n += 1, sx += pt.d_mm, sy += pt.f_n, sxx += pt.d_mm * pt.d_mm, sxy += pt.d_mm * pt.f_n;
  }
  const double den = n * sxx - sx * sx;
  if (n < 2 || std::abs(den) < 1e-15) {
    // Too few curve points in the band: the secant to the first fold (the model is linear before it).
    return p.events.front().d_mm > 0 ? f1 / p.events.front().d_mm : std::numeric_limits<double>::quiet_NaN();
  }
  return (n * sxy - sx * sy) / den;
}

// The virtual print's hidden fold sequence, from its truth() keys.
std::vector<ResultRow> truthRows(const std::map<std::string, double>& truth,
                                 const std::vector<int>& predicted_order, std::size_t pad_to) {
  std::vector<AttributedFold> folds;
  auto count = truth.find("fold_count");
  if (count == truth.end()) return {};
  for (int k = 1; k <= static_cast<int>(count->second); ++k) {
    const std::string key = "fold_" + std::to_string(k) + "_";
    AttributedFold f;
    f.fold.force_n = truth.at(key + "force_n");
    f.fold.position_mm = truth.at(key + "position_mm");
    f.cell = static_cast<int>(truth.at(key + "cell"));
    folds.push_back(f);
  }
  auto k = truth.find("stiffness_n_per_mm");
  return foldRows(folds, k == truth.end() ? std::numeric_limits<double>::quiet_NaN() : k->second,
                  predicted_order, "sim_truth", pad_to);
}

nlohmann::json predictionJson(const sim::CellPrediction& p) {
  nlohmann::json curve = nlohmann::json::array();
  for (const auto& pt : p.push) curve.push_back({pt.d_mm, pt.f_n});
  nlohmann::json events = nlohmann::json::array();
  for (const auto& e : p.events)
    events.push_back({{"cell", e.element}, {"force_n", e.force_n}, {"position_mm", e.d_mm}});
  return {{"push", curve}, {"return", nlohmann::json::array()}, {"events", events}};
}

// The prediction for a run with resolved parameters `p` (compression_mm and stop_force_n filled in here when
// 0): the nominal curve up to where the compression is predicted to end (past the last fold at the stop
// force, or at compression_mm), its folds and their order.
struct Forecast {
  sim::CellPrediction along;
  double end_mm = 0;
  std::vector<int> order;
  std::vector<ResultRow> rows;
  nlohmann::json curve;
};

Forecast forecast(const sim::CellPrediction& nominal, sim::ParamValues& p) {
  if (p["compression_mm"] == 0) p["compression_mm"] = nominal.travel_mm;
  double highest_fold = 0;
  for (const auto& e : nominal.events) highest_fold = std::max(highest_fold, e.force_n);
  if (p["stop_force_n"] == 0) p["stop_force_n"] = 0.5 * highest_fold;
  Forecast f;
  const double compression = p["compression_mm"];
  f.along.travel_mm = compression;
  f.end_mm = compression;
  const double last_fold_mm = nominal.events.empty() ? 0 : nominal.events.back().d_mm;
  for (const auto& pt : nominal.push) {
    if (pt.d_mm > compression + 1e-9) break;
    f.along.push.push_back(pt);
    if (!nominal.events.empty() && pt.d_mm > last_fold_mm && pt.f_n >= p["stop_force_n"]) {
      f.end_mm = pt.d_mm;
      break;
    }
  }
  std::vector<AttributedFold> predicted;
  for (const auto& e : nominal.events) {
    if (e.d_mm > f.end_mm + 1e-9) continue;
    f.along.events.push_back(e);
    f.order.push_back(e.element);
    AttributedFold a;
    a.fold.force_n = e.force_n;
    a.fold.position_mm = e.d_mm;
    a.cell = e.element;
    predicted.push_back(a);
  }
  f.rows = foldRows(predicted, predictedStiffness(nominal), f.order, "predicted", f.order.size());
  f.curve = predictionJson(f.along);
  f.curve["order"] = f.order;
  return f;
}

// Refuses a specimen of another cell type.
void requireFoldRow(const SpecimenInfo& specimen) {
  if (specimen.cell_type != sim::FoldRowType().name()) {
    throw MethodError("the fold method needs a fold_row specimen; " + specimen.label + " is a " +
                      specimen.cell_type);
  }
}

// The forecast of the specimen's nominal model with `p`; bad specimen parameters are a MethodError.
Forecast nominalForecast(const SpecimenInfo& specimen, sim::ParamValues& p) {
  try {
    return forecast(sim::FoldRowType().predict(specimen.cell(), 0), p);
  } catch (const sim::ParamError& e) {
    throw MethodError(std::string("specimen parameters: ") + e.what());
  }
}

}  // namespace

const std::vector<sim::ParamSpec>& FoldMethod::params() const {
  return kFoldParams;
}

std::vector<ResultRow> foldRows(const std::vector<AttributedFold>& folds, double stiffness_n_per_mm,
                                const std::vector<int>& predicted_order, const std::string& source,
                                std::size_t pad_to) {
  std::vector<ResultRow> out;
  out.push_back({"fold_count", source, static_cast<double>(folds.size()), ""});
  const std::size_t n = std::max(folds.size(), pad_to);
  for (std::size_t k = 0; k < n; ++k) {
    const std::string key = "fold_" + std::to_string(k + 1) + "_";
    const bool have = k < folds.size();
    out.push_back({key + "force_n", source, have ? finite(folds[k].fold.force_n) : std::nullopt, "N"});
    out.push_back(
        {key + "position_mm", source, have ? finite(folds[k].fold.position_mm) : std::nullopt, "mm"});
    out.push_back({key + "cell", source,
                   have && folds[k].cell >= 0 ? std::optional<double>(folds[k].cell) : std::nullopt, ""});
  }
  out.push_back({"stiffness_n_per_mm", source, finite(stiffness_n_per_mm), "N/mm"});
  bool matches = folds.size() == predicted_order.size();
  for (std::size_t k = 0; matches && k < folds.size(); ++k) matches = folds[k].cell == predicted_order[k];
  out.push_back({"order_matches", source, matches ? 1.0 : 0.0, ""});
  return out;
}

std::vector<AttributedFold> attributeFolds(const std::vector<analysis::DetectedFold>& folds,
                                           const std::vector<TrackRecord>& tracks, const FoldCriteria& c,
                                           double window_s) {
  std::vector<AttributedFold> out;
  std::vector<char> taken(c.cells, 0);
  for (std::size_t k = 0; k < folds.size(); ++k) {
    AttributedFold a;
    a.fold = folds[k];
    const double t0 = folds[k].t_s;
    const double t1 = std::min(k + 1 < folds.size() ? folds[k + 1].t_s : t0 + window_s, t0 + window_s);
    // Per cell: its marker's last position across the stage axis at or before the fold, and at the end of
    // the window.
    std::vector<double> before(c.cells, std::numeric_limits<double>::quiet_NaN()), after = before;
    for (const auto& r : tracks) {
      const int cell = r.marker_id - c.marker_id_base;
      if (cell < 0 || cell >= static_cast<int>(c.cells)) continue;
      const double y = r.has_mm ? r.y_mm : r.y_px;
      if (r.t_s <= t0) before[cell] = y;
      if (r.t_s > t0 && r.t_s <= t1) after[cell] = y;
    }
    double best = 0;
    int best_cell = -1;
    for (std::size_t cell = 0; cell < c.cells; ++cell) {
      if (taken[cell] || !std::isfinite(before[cell]) || !std::isfinite(after[cell])) continue;
      const double moved = std::abs(after[cell] - before[cell]);
      if (moved > best) best = moved, best_cell = static_cast<int>(cell);
    }
    if (best_cell >= 0) {
      a.cell = best_cell;
      a.by_camera = true;
    } else {
      // No camera evidence: the predicted cell of this fold, unless that one is taken.
      int predicted = k < c.predicted_order.size() ? c.predicted_order[k] : -1;
      if (predicted >= 0 && predicted < static_cast<int>(c.cells) && !taken[predicted]) a.cell = predicted;
    }
    if (a.cell >= 0) taken[a.cell] = 1;
    out.push_back(a);
  }
  return out;
}

FoldObserver::FoldObserver(FoldCriteria criteria) : c_(std::move(criteria)), detector_(c_.detector) {}

void FoldObserver::onSample(const SampleRecord& s) {
  if (s.phase != Phase::kPush) return;
  last_force_n_ = s.force_n;
  valley_n_ = std::min(valley_n_, s.force_n);
  auto fold = detector_.add(s.t_s, s.deflection_mm, s.force_n);
  if (!fold) return;
  valley_n_ = std::min(fold->force_after_n, s.force_n);
  const std::size_t k = detector_.folds().size();
  const int predicted = k <= c_.predicted_order.size() ? c_.predicted_order[k - 1] : -1;
  std::string detail = "fold " + std::to_string(k) + " at " + fmt(fold->force_n) + " N, " +
                       fmt(fold->position_mm) + " mm (drop to " + fmt(fold->force_after_n) + " N)";
  if (predicted >= 0) detail += "; predicted cell " + std::to_string(predicted);
  pending_.push_back(EventRecord{0, fold->t_s, "fold", detail});
}

void FoldObserver::takeEvents(std::vector<EventRecord>& out) {
  for (auto& e : pending_) out.push_back(std::move(e));
  pending_.clear();
}

bool FoldObserver::endStep() const {
  if (c_.cells == 0 || detector_.folds().size() < c_.cells) return false;
  // Past the stop force, and clearly risen from the last fold's valley (not still falling through the drop).
  const double rise = std::max(8 * detector_.noiseN(), 0.05);
  return last_force_n_ >= c_.stop_force_n && last_force_n_ >= valley_n_ + rise;
}

void FoldObserver::onTracks(const TrackRecord* rows, std::size_t n) {
  std::lock_guard<std::mutex> lock(tracks_mutex_);
  for (std::size_t i = 0; i < n; ++i) {
    if (rows[i].truth) continue;  // the simulated bench's true centres: not what the camera saw
    const int cell = rows[i].marker_id - c_.marker_id_base;
    if (cell >= 0 && cell < static_cast<int>(c_.cells)) tracks_.push_back(rows[i]);
  }
}

std::vector<AttributedFold> FoldObserver::folds() const {
  std::lock_guard<std::mutex> lock(tracks_mutex_);
  return attributeFolds(detector_.folds(), tracks_, c_);
}

std::vector<ResultRow> FoldObserver::results() const {
  return foldRows(folds(), detector_.prefoldStiffnessNPerMm(), c_.predicted_order, "measured",
                  c_.predicted_order.size());
}

Prepared FoldMethod::prepare(const SpecimenInfo& specimen, const sim::ParamValues& given,
                             Bench& bench) const {
  requireFoldRow(specimen);
  sim::ParamValues p;
  sim::CellPrediction nominal;
  try {
    p = sim::resolveParams(kFoldParams, given);
    nominal = sim::FoldRowType().predict(specimen.cell(), 0);
  } catch (const sim::ParamError& e) {
    throw MethodError(std::string("specimen parameters: ") + e.what());
  }
  const auto& cfg = bench.config();
  const drivers::TravelLimits travel = bench.safety().machineTravel();
  if (p["start_mm"] == -1e9) p["start_mm"] = travel.min_mm;
  if (p["contact_force_n"] == 0) p["contact_force_n"] = cfg.safety.contact_force_n;
  if (p["sample_rate_hz"] == 0) p["sample_rate_hz"] = cfg.sample_rate_hz;
  const Forecast f = forecast(nominal, p);
  const double compression = p["compression_mm"];
  const sim::CellPrediction& along = f.along;
  const double predicted_end = f.end_mm;
  if (along.events.size() < nominal.events.size()) {
    throw MethodError(
        "compression_mm " + fmt(compression) + " mm ends before the row's last predicted fold (cell " +
        std::to_string(nominal.events.back().element) + " at " + fmt(nominal.events.back().d_mm) +
        " mm); give at least that, or 0 for the model's maximum compression");
  }
  double peak = 0, k_specimen = 0;
  for (std::size_t i = 0; i < along.push.size(); ++i) {
    peak = std::max(peak, std::abs(along.push[i].f_n));
    if (i > 0) {
      const double dd = along.push[i].d_mm - along.push[i - 1].d_mm;
      if (dd > 1e-9)
        k_specimen = std::max(k_specimen, std::abs((along.push[i].f_n - along.push[i - 1].f_n) / dd));
    }
  }
  peak = std::max(peak, p["stop_force_n"]);
  if (p["max_force_n"] == 0) p["max_force_n"] = std::min(2.0 * peak, bench.safety().machineMaxForceN());
  if (peak > p["max_force_n"]) {
    throw MethodError("dry run: the predicted peak force " + fmt(peak) + " N exceeds max_force_n " +
                      fmt(p["max_force_n"]) + " N; raise max_force_n or check the specimen");
  }
  if (p["contact_force_n"] >= p["max_force_n"])
    throw MethodError("contact_force_n must be below max_force_n");
  if (p["start_mm"] < travel.min_mm || p["start_mm"] > travel.max_mm)
    throw MethodError("start_mm " + fmt(p["start_mm"]) + " mm is outside the stage travel");
  // Enough samples for the detector: at least 20 per mm of compression (a fold's drop spans a few samples).
  const double per_mm = p["sample_rate_hz"] / p["speed_mm_s"];
  if (per_mm < 20) {
    throw MethodError("sample_rate_hz " + fmt(p["sample_rate_hz"]) + " Hz at " + fmt(p["speed_mm_s"]) +
                      " mm/s records " + fmt(per_mm) +
                      " samples per mm; fold detection needs at least 20 (raise sample_rate_hz or lower "
                      "speed_mm_s)");
  }
  const double k_series = bench.seriesStiffnessNPerMm(k_specimen);

  Prepared out;
  Plan& plan = out.plan;
  plan.sample_rate_hz = p["sample_rate_hz"];
  plan.frame_compliance_mm_per_n = bench.frameComplianceMmPerN();
  plan.limits.max_force_n = p["max_force_n"];
  plan.limits.min_position_mm = bench.stage().travel().min_mm;
  plan.limits.max_position_mm =
      std::max(p["start_mm"] + p["search_mm"] + compression, plan.limits.min_position_mm);
  plan.limits.max_speed_mm_s = std::max(p["speed_mm_s"], p["approach_speed_mm_s"]);
  plan.max_stiffness_n_per_mm = k_series;
  const double start = p["start_mm"];
  Step compress = moveStep(Phase::kPush, compression, true, p["speed_mm_s"],
                           "compress the row until every cell has folded");
  compress.observer_ends = true;
  plan.steps = {
      moveStep(Phase::kSetup, start, false, p["approach_speed_mm_s"], "go to start", false),
      tareStep(),
      approachStep(start + p["search_mm"], p["approach_speed_mm_s"], p["contact_force_n"],
                   "approach to contact"),
      compress,
      moveStep(Phase::kReturn, 0, true, p["speed_mm_s"], "release"),
      moveStep(Phase::kRetract, start, false, p["approach_speed_mm_s"], "retract"),
  };
  if (std::string why = checkPlan(plan, bench); !why.empty()) {
    throw MethodError(why + " (the row's compression is " + fmt(compression) + " mm)");
  }
  const std::vector<int>& order = f.order;
  out.params = p;
  out.predicted = f.rows;
  out.predicted_curve = f.curve;
  const double rate = bench.checkRateHz(p["sample_rate_hz"]);
  out.dry_run = {
      {"predicted_peak_force_n", peak},
      {"predicted_push_end_mm", predicted_end},
      {"max_force_n", p["max_force_n"]},
      {"bench_force_limit_n", bench.safety().machineMaxForceN()},
      {"max_stiffness_n_per_mm", k_series},
      {"check_rate_hz", rate},
      {"worst_overshoot_n", k_series * bench.safety().stopDistance(plan.limits.max_speed_mm_s, rate).total()},
      {"travel_window_mm", {plan.limits.min_position_mm, plan.limits.max_position_mm}},
      {"stage_travel_mm", {travel.min_mm, travel.max_mm}}};
  if (bench.world()) {
    out.truth = truthRows(virtualPrint(specimen, bench.worldSettings())->truth(), order, order.size());
  }
  return out;
}

void FoldMethod::mount(const SpecimenInfo& specimen, const Prepared&, Bench& bench,
                       const ResumePoint*) const {
  bench.world()->mount(virtualPrint(specimen, bench.worldSettings()), bench.worldSettings().contact_mm);
}

std::vector<ResultRow> FoldMethod::analyse(const SpecimenInfo&, const Prepared&, const RunSamples&) const {
  // The observer's results replace this.
  return {};
}

RecordingAnalysis FoldMethod::analyseRecording(const SpecimenInfo& specimen,
                                               const RunSamples& samples) const {
  requireFoldRow(specimen);
  RecordingAnalysis out;
  sim::ParamValues p = sim::resolveParams(kFoldParams, {});
  const Forecast f = nominalForecast(specimen, p);
  out.params = {{"min_drop_n", p["min_drop_n"]}, {"stop_force_n", p["stop_force_n"]}};
  out.predicted = f.rows;
  out.predicted_curve = f.curve;
  FoldCriteria c;
  c.cells =
      specimen.lists.count(sim::kHingeThicknessKey) ? specimen.lists.at(sim::kHingeThicknessKey).size() : 0;
  c.stop_force_n = p["stop_force_n"];
  c.predicted_order = f.order;
  FoldObserver observer(c);
  for (std::size_t i = 0; i < samples.force_n.size(); ++i) {
    SampleRecord s;
    s.t_s = samples.t_s[i];
    s.position_mm = samples.position_mm[i];
    s.deflection_mm = samples.deflection_mm[i];
    s.force_n = samples.force_n[i];
    s.phase = static_cast<Phase>(samples.phase[i]);
    observer.onSample(s);
  }
  observer.takeEvents(out.events);
  out.measured = observer.results();
  return out;
}

RecordingAnalysis foldResultsAnalysis(const SpecimenInfo& specimen,
                                      const std::vector<AttributedFold>& folds) {
  requireFoldRow(specimen);
  const std::size_t cells =
      specimen.lists.count(sim::kHingeThicknessKey) ? specimen.lists.at(sim::kHingeThicknessKey).size() : 0;
  for (const auto& f : folds)
    if (f.cell >= static_cast<int>(cells))
      throw MethodError("fold of cell " + std::to_string(f.cell) + ": " + specimen.label + " has " +
                        std::to_string(cells) + " cells");
  RecordingAnalysis out;
  sim::ParamValues p = sim::resolveParams(kFoldParams, {});
  const Forecast f = nominalForecast(specimen, p);
  out.params = {{"min_drop_n", p["min_drop_n"]}, {"stop_force_n", p["stop_force_n"]}};
  out.predicted = f.rows;
  out.predicted_curve = f.curve;
  out.measured =
      foldRows(folds, std::numeric_limits<double>::quiet_NaN(), f.order, "measured", f.order.size());
  return out;
}

Repredicted FoldMethod::repredict(const SpecimenInfo& specimen, const nlohmann::json& params,
                                  bool imported) const {
  requireFoldRow(specimen);
  // A live run's path: its frozen compression and stop force. A recording or a dataset was predicted with
  // the defaults (the model's whole compression, half its highest fold force): so again, for this prediction.
  sim::ParamValues p = sim::resolveParams(kFoldParams, {});
  if (!imported && params.is_object()) {
    for (const char* key : {"compression_mm", "stop_force_n"})
      if (params.contains(key) && params[key].is_number()) p[key] = params[key].get<double>();
  }
  const Forecast f = nominalForecast(specimen, p);
  Repredicted out;
  out.predicted = f.rows;
  out.predicted_curve = f.curve;
  return out;
}

std::unique_ptr<RunObserver> FoldMethod::observer(const SpecimenInfo& specimen,
                                                  const Prepared& prepared) const {
  FoldCriteria c;
  c.cells =
      specimen.lists.count(sim::kHingeThicknessKey) ? specimen.lists.at(sim::kHingeThicknessKey).size() : 0;
  c.stop_force_n = prepared.params.at("stop_force_n").get<double>();
  c.marker_id_base = static_cast<int>(prepared.params.at("marker_id_base").get<double>());
  c.detector.min_drop_n = prepared.params.at("min_drop_n").get<double>();
  if (prepared.predicted_curve.contains("order"))
    c.predicted_order = prepared.predicted_curve["order"].get<std::vector<int>>();
  return std::make_unique<FoldObserver>(std::move(c));
}

}  // namespace metabench::daemon
