// The bistable spring's calibration: fitted from spring runs' push and return curves.
#include "analysis/calibration/spring_fit.h"
#include "daemon/calibration_kinds.h"
#include "daemon/request_body.h"

namespace metabench::daemon {

namespace {

class SpringCalibration final : public CalibrationKind {
 public:
  std::vector<std::string> methods() const override { return {"spring"}; }
  std::string fits() const override { return "push and return curves"; }
  std::vector<std::string> quantities() const override {
    return {"charge_force_n",   "trigger_force_n",   "stroke_mm",
            "charge_energy_mj", "trigger_energy_mj", "output_energy_mj"};
  }
  std::string residualUnit() const override { return "N"; }

  std::any load(Storage& storage, const CalibrationRun& r) const override {
    analysis::SpringRunData d;
    d.run_id = r.id;
    d.spec = r.specimen.cell();
    d.spec.calibration.clear();
    storage.read([&](sqlite3* db) {
      Statement q(
          db,
          "SELECT deflection_mm, force_n FROM samples WHERE run_id=? AND discarded=0 AND phase IN (2, 3) "
          "ORDER BY seq");
      q.bind(1, r.id);
      while (q.step()) {
        d.path_mm.push_back(q.real(0));
        d.force_n.push_back(q.real(1));
      }
      return 0;
    });
    if (d.path_mm.size() < 20)
      throw ApiError(422, "bad-runs",
                     "run " + std::to_string(r.id) + " has only " + std::to_string(d.path_mm.size()) +
                         " samples on its push and return strokes");
    return d;
  }

  std::size_t residualCount(const std::any& data) const override {
    return std::any_cast<const analysis::SpringRunData&>(data).path_mm.size();
  }

  analysis::FitProblem problem(const std::vector<std::any>& data,
                               const std::vector<std::string>& names) const override {
    std::vector<analysis::SpringRunData> runs;
    for (const auto& d : data) runs.push_back(std::any_cast<const analysis::SpringRunData&>(d));
    return analysis::springFitProblem(runs, names, {});
  }

  nlohmann::json reportRun(Storage& storage, const CalibrationRun& r,
                           const SpecimenInfo& calibrated) const override {
    // The measured strokes, as the fit reads them, and the predictions along the run's own stroke.
    nlohmann::json push = nlohmann::json::array(), back = nlohmann::json::array();
    storage.read([&](sqlite3* db) {
      Statement q(db,
                  "SELECT deflection_mm, force_n, phase FROM samples WHERE run_id=? AND discarded=0 AND "
                  "phase IN (2, 3) ORDER BY seq");
      q.bind(1, r.id);
      while (q.step()) (q.integer(2) == 2 ? push : back).push_back({q.real(0), q.real(1)});
      return 0;
    });
    auto curves = [](const nlohmann::json& curve) {
      auto part = [&](const char* key) {
        return curve.is_object() && curve.contains(key) ? thinPoints(curve[key], kReportPoints)
                                                        : nlohmann::json::array();
      };
      return nlohmann::json{{"push", part("push")}, {"return", part("return")}};
    };
    return {{"measured",
             {{"push", thinPoints(push, kReportPoints)}, {"return", thinPoints(back, kReportPoints)}}},
            {"nominal", curves(r.method->repredict(r.specimen, r.params, r.imported).predicted_curve)},
            {"calibrated", curves(r.method->repredict(calibrated, r.params, r.imported).predicted_curve)}};
  }

 private:
  // Points per stroke in the report data: more than a panel's width in pixels.
  static constexpr std::size_t kReportPoints = 600;
};

}  // namespace

const CalibrationKind* springCalibrationKind() {
  static const SpringCalibration kind;
  return &kind;
}

}  // namespace metabench::daemon
