// The fold row's calibration: fitted from fold runs' measured folds (forces, and compressions where
// measured).
#include <cmath>

#include "analysis/calibration/fold_fit.h"
#include "daemon/calibration_kinds.h"
#include "daemon/request_body.h"

namespace metabench::daemon {

namespace {

// The longest row the fold model takes (sim/fold/fold_model.cpp): the validation compares fold K for every K
// a row can have.
constexpr int kMaxFolds = 1000;

class FoldCalibration final : public CalibrationKind {
 public:
  std::vector<std::string> methods() const override { return {"fold"}; }
  std::string fits() const override { return "fold forces, and compressions where measured"; }
  std::vector<std::string> quantities() const override {
    static const std::vector<std::string> names = [] {
      std::vector<std::string> out;
      for (int k = 1; k <= kMaxFolds; ++k) {
        out.push_back("fold_" + std::to_string(k) + "_force_n");
        out.push_back("fold_" + std::to_string(k) + "_position_mm");
      }
      out.push_back("stiffness_n_per_mm");
      return out;
    }();
    return names;
  }
  std::string residualUnit() const override { return "%"; }

  std::any load(Storage&, const CalibrationRun& r) const override {
    analysis::FoldRunData d;
    d.run_id = r.id;
    d.spec = r.specimen.cell();
    d.spec.calibration.clear();
    auto get = [&](const std::string& name) -> const double* {
      auto it = r.measured.find(name);
      return it == r.measured.end() || !std::isfinite(it->second) ? nullptr : &it->second;
    };
    const double* count = get("fold_count");
    const int n = count ? static_cast<int>(*count) : 0;
    for (int k = 1; k <= n; ++k) {
      const std::string key = "fold_" + std::to_string(k) + "_";
      const double* force = get(key + "force_n");
      if (!force) continue;  // a fold the detector saw without a peak force: nothing to compare
      analysis::MeasuredFold f;
      f.force_n = *force;
      if (const double* cell = get(key + "cell")) f.cell = static_cast<int>(*cell);
      if (const double* at = get(key + "position_mm")) f.position_mm = *at;
      d.folds.push_back(f);
    }
    if (d.folds.empty())
      throw ApiError(422, "bad-runs", "run " + std::to_string(r.id) + " has no measured fold forces");
    try {
      analysis::foldResiduals(d, {});
    } catch (const std::invalid_argument& e) {  // sim::ParamError included
      throw ApiError(422, "bad-runs", "run " + std::to_string(r.id) + ": " + e.what());
    }
    return d;
  }

  std::size_t residualCount(const std::any& data) const override {
    return analysis::foldResidualCount(std::any_cast<const analysis::FoldRunData&>(data));
  }

  analysis::FitProblem problem(const std::vector<std::any>& data,
                               const std::vector<std::string>& names) const override {
    std::vector<analysis::FoldRunData> runs;
    for (const auto& d : data) runs.push_back(std::any_cast<const analysis::FoldRunData&>(d));
    return analysis::foldFitProblem(runs, names, {});
  }

  nlohmann::json reportRun(Storage&, const CalibrationRun& r, const SpecimenInfo& calibrated) const override {
    // The measured folds (from the stored results, as load() reads them) and the predicted folds of each
    // cell.
    nlohmann::json folds = nlohmann::json::array();
    auto get = [&](const std::string& name) -> nlohmann::json {
      auto it = r.measured.find(name);
      return it == r.measured.end() || !std::isfinite(it->second) ? nlohmann::json()
                                                                  : nlohmann::json(it->second);
    };
    const nlohmann::json count = get("fold_count");
    for (int k = 1; count.is_number() && k <= count.get<int>(); ++k) {
      const std::string key = "fold_" + std::to_string(k) + "_";
      folds.push_back({{"fold", k},
                       {"cell", get(key + "cell")},
                       {"force_n", get(key + "force_n")},
                       {"position_mm", get(key + "position_mm")}});
    }
    auto events = [](const nlohmann::json& curve) {
      return curve.is_object() && curve.contains("events") ? curve["events"] : nlohmann::json::array();
    };
    return {{"measured", {{"folds", folds}}},
            {"nominal",
             {{"events", events(r.method->repredict(r.specimen, r.params, r.imported).predicted_curve)}}},
            {"calibrated",
             {{"events", events(r.method->repredict(calibrated, r.params, r.imported).predicted_curve)}}}};
  }
};

}  // namespace

const CalibrationKind* foldCalibrationKind() {
  static const FoldCalibration kind;
  return &kind;
}

}  // namespace metabench::daemon
