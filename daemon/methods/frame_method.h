// The `frame` method: the stage pushes a rigid stop up to a low force and back; the slope of stage travel
// over force is the load frame's compliance (plus the block's own, subtracted). `metabench calibrate-frame`
// runs it and stores the fit as the bench's frame calibration (README "Calibrating the load frame").
#pragma once

#include "daemon/methods/method.h"

namespace metabench::daemon {

class FrameMethod final : public Method {
 public:
  std::string name() const override { return "frame"; }
  std::string summary() const override {
    return "load-frame compliance: push a rigid stop to a low force and back, travel over force";
  }
  const std::vector<sim::ParamSpec>& params() const override;
  Prepared prepare(const SpecimenInfo& specimen, const sim::ParamValues& given, Bench& bench) const override;
  void mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench,
             const ResumePoint* resume) const override;
  std::vector<ResultRow> analyse(const SpecimenInfo& specimen, const Prepared& prepared,
                                 const RunSamples& samples) const override;
};

// Least-squares slope of stage travel from contact (mm) over force (N) on the samples with force between
// `from_n` and `to_n`; NaN with fewer than 10 such samples. `r2` (optional) gets the fit's R².
double travelPerNewton(const std::vector<double>& travel_mm, const std::vector<double>& force_n,
                       double from_n, double to_n, double* r2 = nullptr);

}  // namespace metabench::daemon
