// The `motion` test method: a printed mechanism whose handle the stage drives through a pin in a slot, from
// rest through the stroke and back, tracked by the camera; each tracked marker's path is compared with the
// simulator's predicted vertex path after one similarity alignment (README "The `motion` method").
#pragma once

#include <mutex>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "daemon/methods/method.h"

namespace metabench::daemon {

class MotionMethod final : public Method {
 public:
  std::string name() const override { return "motion"; }
  std::string summary() const override {
    return "mechanism driven through its stroke and back, markers tracked: path error after alignment, "
           "handle force";
  }
  const std::vector<sim::ParamSpec>& params() const override;
  Prepared prepare(const SpecimenInfo& specimen, const sim::ParamValues& given, Bench& bench) const override;
  void mount(const SpecimenInfo& specimen, const Prepared& prepared, Bench& bench,
             const ResumePoint* resume) const override;
  std::vector<ResultRow> analyse(const SpecimenInfo& specimen, const Prepared& prepared,
                                 const RunSamples& samples) const override;
  std::unique_ptr<RunObserver> observer(const SpecimenInfo& specimen,
                                        const Prepared& prepared) const override;
};

// The predicted paths the observer compares with: per tracked vertex (marker) its position in the bench
// frame (mm, x along the stage axis from the handle's rest) at each handle travel s.
struct MotionPrediction {
  std::vector<int> marker_ids;                      // per tracked vertex
  std::vector<std::string> vertex_keys;             // "i_j"
  std::vector<double> s_mm;                         // increasing
  std::vector<std::vector<Eigen::Vector2d>> paths;  // [marker][sample]
};

// Watches the run: the handle travel of every push/return sample, every marker observation; reports lost and
// covered markers as events as they happen, and at the end the path comparison.
class MotionObserver final : public RunObserver {
 public:
  explicit MotionObserver(MotionPrediction prediction);
  void onSample(const SampleRecord& s) override;
  CycleEnd onCycleEnd(std::int32_t, double) override { return {}; }
  nlohmann::json state() const override { return nlohmann::json::object(); }
  void restore(const nlohmann::json&) override {}
  std::vector<ResultRow> results() const override;
  void takeEvents(std::vector<EventRecord>& out) override;
  void onTracks(const TrackRecord* rows, std::size_t n) override;

 private:
  struct Observation {
    double t_s;
    std::int64_t frame;
    int marker;  // index into the prediction's markers
    Eigen::Vector2d mm;
  };
  // Handle travel at time t from the recorded samples (NaN outside them).
  double travelAt(double t_s) const;

  MotionPrediction p_;
  std::vector<double> t_s_, travel_mm_;
  double force_max_n_ = 0;
  mutable std::mutex mutex_;  // what the capture thread writes
  std::vector<Observation> seen_, truth_;
  std::vector<char> lost_;  // per marker: lost in the last frame
  std::vector<EventRecord> pending_;
};

}  // namespace metabench::daemon
