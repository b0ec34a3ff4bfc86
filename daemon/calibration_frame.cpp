// The load frame's calibration: its compliance, fitted from `frame` runs against a rigid stop.
#include <cmath>
#include <memory>

#include "daemon/calibration_kinds.h"
#include "daemon/request_body.h"
#include "sim/stop/rigid_stop.h"

namespace metabench::daemon {

namespace {

// One frame run: the straight part of its push and return, as stage travel from contact over force.
struct FrameRunData {
  std::vector<double> travel_mm, force_n;
  double stop_compliance_mm_per_n = 0;  // 1 / the block's stiffness
};

// A frame run's push and return as stage travel from contact over force, with what the fit needs to know.
struct FrameSamples {
  std::vector<double> travel_mm, force_n;  // every push and return sample, in order
  double used_mm_per_n = 0;                // the compliance the run's deflection subtracted
  double top_n = 0;                        // its max_force_n
  double stop_compliance_mm_per_n = 0;     // 1 / the block's stiffness
};

// The straight part the fit uses: 20-90 % of the push force (the contact's toe and the turn left out).
constexpr double kWindowFrom = 0.2, kWindowTo = 0.9;
bool inFitWindow(double force_n, double top_n) {
  return force_n >= kWindowFrom * top_n && force_n <= kWindowTo * top_n;
}

FrameSamples readFrameRun(Storage& storage, const CalibrationRun& r) {
  FrameSamples d;
  const sim::CellSpec spec = sim::RigidStopType().resolve(r.specimen.cell());
  d.stop_compliance_mm_per_n = 1.0 / spec.params.at("stiffness_n_per_mm");
  d.top_n = r.params.value("max_force_n", 0.0);
  storage.read([&](sqlite3* db) {
    Statement p(db, "SELECT plan FROM runs WHERE id=?");
    p.bind(1, r.id);
    if (p.step()) {
      const auto plan = nlohmann::json::parse(p.text(0), nullptr, false);
      if (plan.is_object()) d.used_mm_per_n = plan.value("frame_compliance_mm_per_n", 0.0);
    }
    Statement q(
        db,
        "SELECT deflection_mm, force_n FROM samples WHERE run_id=? AND discarded=0 AND phase IN (2, 3) "
        "ORDER BY seq");
    q.bind(1, r.id);
    while (q.step()) {
      d.travel_mm.push_back(q.real(0) + d.used_mm_per_n * q.real(1));
      d.force_n.push_back(q.real(1));
    }
    return 0;
  });
  return d;
}

class FrameCalibration final : public CalibrationKind {
 public:
  std::vector<std::string> methods() const override { return {"frame"}; }
  std::string fits() const override { return "stage travel over force against a rigid stop"; }
  std::vector<std::string> quantities() const override { return {}; }
  std::string residualUnit() const override { return "mm"; }
  bool runsArePrints() const override { return false; }

  std::any load(Storage& storage, const CalibrationRun& r) const override {
    const FrameSamples all = readFrameRun(storage, r);
    FrameRunData d;
    d.stop_compliance_mm_per_n = all.stop_compliance_mm_per_n;
    for (std::size_t i = 0; i < all.force_n.size(); ++i) {
      if (!inFitWindow(all.force_n[i], all.top_n)) continue;
      d.travel_mm.push_back(all.travel_mm[i]);
      d.force_n.push_back(all.force_n[i]);
    }
    if (!(all.top_n > 0) || d.force_n.size() < 20)
      throw ApiError(422, "bad-runs",
                     "run " + std::to_string(r.id) + " has only " + std::to_string(d.force_n.size()) +
                         " samples between 20 and 90 % of its max_force_n");
    return d;
  }

  nlohmann::json reportRun(Storage& storage, const CalibrationRun& r,
                           const SpecimenInfo& calibrated) const override {
    // The frame's own deflection: the travel less the stop's F/k and the run's contact offset, profiled over
    // the fit window as the fit does it for this calibration's compliance.
    const FrameSamples all = readFrameRun(storage, r);
    auto it = calibrated.calibration.find("frame_compliance_mm_per_n");
    const double c = it == calibrated.calibration.end() ? 0 : it->second;
    const double slope = c + all.stop_compliance_mm_per_n;
    double offset = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < all.force_n.size(); ++i) {
      if (!inFitWindow(all.force_n[i], all.top_n)) continue;
      offset += all.travel_mm[i] - slope * all.force_n[i];
      ++n;
    }
    offset = n > 0 ? offset / static_cast<double>(n) : 0;
    nlohmann::json points = nlohmann::json::array();
    for (std::size_t i = 0; i < all.force_n.size(); ++i)
      points.push_back(
          {all.travel_mm[i] - offset - all.stop_compliance_mm_per_n * all.force_n[i], all.force_n[i]});
    return {{"points", thinPoints(points, 1500)},
            {"fit_from_n", kWindowFrom * all.top_n},
            {"fit_to_n", kWindowTo * all.top_n},
            {"previous_mm_per_n", all.used_mm_per_n}};
  }

  std::size_t residualCount(const std::any& data) const override {
    return std::any_cast<const FrameRunData&>(data).force_n.size();
  }

  analysis::FitProblem problem(const std::vector<std::any>& data,
                               const std::vector<std::string>& names) const override {
    if (names.size() != 1 || names[0] != "frame_compliance_mm_per_n")
      throw sim::ParamError("the load frame's calibration fits frame_compliance_mm_per_n only");
    auto runs = std::make_shared<std::vector<FrameRunData>>();
    std::size_t total = 0;
    for (const auto& d : data) {
      runs->push_back(std::any_cast<const FrameRunData&>(d));
      total += runs->back().force_n.size();
    }
    analysis::FitProblem p;
    std::size_t end = 0;
    for (const auto& run : *runs) p.block_ends.push_back(end += run.force_n.size());
    p.params = {{"frame_compliance_mm_per_n", 0, 0, 1, false}};
    p.residuals = [runs, total](const std::vector<double>& x, Eigen::VectorXd& r) {
      r.resize(static_cast<Eigen::Index>(total));
      Eigen::Index at = 0;
      for (const auto& run : *runs) {
        // travel = offset + (c + 1/k) F; each run's offset (where contact was taken) profiled out.
        const double slope = x[0] + run.stop_compliance_mm_per_n;
        double mean = 0;
        for (std::size_t i = 0; i < run.force_n.size(); ++i)
          mean += run.travel_mm[i] - slope * run.force_n[i];
        mean /= static_cast<double>(run.force_n.size());
        for (std::size_t i = 0; i < run.force_n.size(); ++i)
          r[at++] = mean + slope * run.force_n[i] - run.travel_mm[i];
      }
    };
    return p;
  }
};

}  // namespace

const CalibrationKind* frameCalibrationKind() {
  static const FrameCalibration kind;
  return &kind;
}

}  // namespace metabench::daemon
