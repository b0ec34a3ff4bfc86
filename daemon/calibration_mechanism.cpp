// The mechanism's calibration: fitted from motion runs' tracked marker paths and handle force.
#include <algorithm>
#include <map>

#include "analysis/calibration/mechanism_fit.h"
#include "daemon/calibration_kinds.h"
#include "daemon/methods/motion_method.h"
#include "daemon/request_body.h"
#include "sim/mechanism/mechanism_cell.h"

namespace metabench::daemon {

namespace {

// At most this many force samples of a run enter the fit (evenly thinned): a few thousand pin the force
// curve down as well as every sample of a slow run would, and the fit stays quick.
constexpr std::size_t kMaxForceSamples = 2000;

class MechanismCalibration final : public CalibrationKind {
 public:
  std::vector<std::string> methods() const override { return {"motion"}; }
  std::string fits() const override { return "tracked marker paths and handle force"; }
  std::vector<std::string> quantities() const override { return {"handle_force_max_n"}; }
  // Each quantity in units of its own scatter about the best equally weighted fit (mechanismWeights).
  std::string residualUnit() const override { return "scatter"; }

  std::any load(Storage& storage, const CalibrationRun& r) const override {
    analysis::MechanismRunData d;
    d.run_id = r.id;
    const std::string name = "run " + std::to_string(r.id);
    d.spec = r.specimen.cell();  // stored resolved
    d.spec.calibration.clear();
    if (!r.params.is_object() || !r.params.contains("stroke_mm") || !r.params["stroke_mm"].is_number())
      throw ApiError(422, "bad-runs", name + " has no stroke_mm among its parameters");
    d.stroke_mm = r.params["stroke_mm"].get<double>();
    std::vector<int> ids;
    try {
      ids = sim::markerIdsOf(d.spec, sim::mechanismOf(d.spec));
    } catch (const sim::ParamError& e) {
      throw ApiError(422, "bad-runs", name + ": " + e.what());
    }
    // The handle travel over the run clock from the push and return samples (as the motion observer pairs
    // its observations), and the force samples themselves.
    TravelTrace travel;
    std::vector<analysis::MechanismForceSample> forces;
    struct Seen {
      double t_s;
      int marker;
      Eigen::Vector2d mm;
    };
    std::vector<Seen> seen;
    storage.read([&](sqlite3* db) {
      Statement q(db,
                  "SELECT t_s, deflection_mm, force_n, phase FROM samples WHERE run_id=? AND discarded=0 AND "
                  "phase IN (2, 3) ORDER BY seq");
      q.bind(1, r.id);
      while (q.step()) {
        travel.add(q.real(0), q.real(1));
        forces.push_back({q.real(1), q.real(2), q.integer(3) == 2 ? 1 : -1});
      }
      Statement t(db,
                  "SELECT t_s, marker_id, x_mm, y_mm FROM tracks WHERE run_id=? AND x_mm IS NOT NULL AND "
                  "y_mm IS NOT NULL ORDER BY frame, marker_id");
      t.bind(1, r.id);
      while (t.step()) {
        auto it = std::find(ids.begin(), ids.end(), static_cast<int>(t.integer(1)));
        if (it == ids.end()) continue;
        seen.push_back({t.real(0), static_cast<int>(it - ids.begin()), {t.real(2), t.real(3)}});
      }
      return 0;
    });
    const std::size_t stride = forces.size() / kMaxForceSamples + 1;
    for (std::size_t k = 0; k < forces.size(); k += stride) d.forces.push_back(forces[k]);
    for (const auto& o : seen) {
      const double s = travel.at(o.t_s);
      if (!std::isfinite(s) || s < 0 || s > d.stroke_mm) continue;
      d.observations.push_back({o.marker, s, o.mm});
    }
    try {
      analysis::prepareMechanismRun(d);
    } catch (const std::invalid_argument& e) {  // sim::ParamError included
      throw ApiError(
          422, "bad-runs",
          std::string(e.what()).rfind("run ", 0) == 0 ? std::string(e.what()) : name + ": " + e.what());
    }
    return d;
  }

  std::size_t residualCount(const std::any& data) const override {
    return analysis::mechanismResidualCount(std::any_cast<const analysis::MechanismRunData&>(data));
  }

  bool hasDataErrors() const override { return true; }
  std::vector<DataError> dataErrors(const std::any& data,
                                    const sim::ParamValues& calibration) const override {
    const auto e =
        analysis::mechanismErrors(std::any_cast<const analysis::MechanismRunData&>(data), calibration);
    return {{"path_rms_mm", "mm", e.path_rms_mm},
            {"path_rigid_rms_mm", "mm", e.path_rigid_rms_mm},
            {"force_rms_n", "N", e.force_rms_n}};
  }

  analysis::FitProblem problem(const std::vector<std::any>& data,
                               const std::vector<std::string>& names) const override {
    std::vector<analysis::MechanismRunData> runs;
    for (const auto& d : data) runs.push_back(std::any_cast<const analysis::MechanismRunData&>(d));
    return analysis::mechanismFitProblem(runs, names, {}, analysis::mechanismWeights(runs, names, {}));
  }

  nlohmann::json reportRun(Storage& storage, const CalibrationRun& r,
                           const SpecimenInfo& calibrated) const override {
    // The run as the fit reads it, beside the nominal drive (no calibration) and this calibration's.
    const auto d = std::any_cast<analysis::MechanismRunData>(load(storage, r));
    const analysis::MechanismComparison nominal = analysis::mechanismComparison(d, {});
    const analysis::MechanismComparison after = analysis::mechanismComparison(d, calibrated.calibration);
    auto strokes = [&](const std::vector<double>* predicted) {
      nlohmann::json push = nlohmann::json::array(), back = nlohmann::json::array();
      for (std::size_t k = 0; k < d.forces.size(); ++k) {
        const auto& s = d.forces[k];
        (s.direction > 0 ? push : back).push_back({s.d_mm, predicted ? (*predicted)[k] : s.force_n});
      }
      return nlohmann::json{{"push", thinPoints(push, kReportPoints)},
                            {"return", thinPoints(back, kReportPoints)}};
    };
    // One row per tracked position: its stage deflection, marker id, tracked x, y and both predictions.
    const std::vector<int> ids = sim::markerIdsOf(d.spec, sim::mechanismOf(d.spec));
    nlohmann::json rows = nlohmann::json::array();
    for (std::size_t k = 0; k < d.observations.size(); ++k) {
      const auto& o = d.observations[k];
      rows.push_back({o.d_mm, ids[static_cast<std::size_t>(o.marker)], o.mm.x(), o.mm.y(),
                      nominal.predicted_mm[k].x(), nominal.predicted_mm[k].y(), after.predicted_mm[k].x(),
                      after.predicted_mm[k].y()});
    }
    auto errors = [&](const sim::ParamValues& calibration) {
      const auto e = analysis::mechanismErrors(d, calibration);
      return nlohmann::json{{"path_rms_mm", e.path_rms_mm},
                            {"path_rigid_rms_mm", e.path_rigid_rms_mm},
                            {"force_rms_n", e.force_rms_n}};
    };
    return {{"stroke_mm", d.stroke_mm},
            {"measured", strokes(nullptr)},
            {"nominal", strokes(&nominal.force_n)},
            {"calibrated", strokes(&after.force_n)},
            {"paths",
             {{"columns",
               {"d_mm", "marker_id", "x_mm", "y_mm", "nominal_x_mm", "nominal_y_mm", "calibrated_x_mm",
                "calibrated_y_mm"}},
              {"rows", thinPoints(rows, kReportPathRows)}}},
            {"errors", {{"nominal", errors({})}, {"calibrated", errors(calibrated.calibration)}}}};
  }

 private:
  // Points per stroke and tracked positions per run in the report data: more than a panel's width in pixels.
  static constexpr std::size_t kReportPoints = 600;
  static constexpr std::size_t kReportPathRows = 1500;
};

}  // namespace

const CalibrationKind* mechanismCalibrationKind() {
  static const MechanismCalibration kind;
  return &kind;
}

}  // namespace metabench::daemon
