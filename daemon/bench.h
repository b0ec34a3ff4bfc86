// The bench: the clock, the simulated world (on a simulated bench), the devices built from the config, and
// the safety supervisor that guards them. Built once at daemon start; a failure to build is a setup error.
#pragma once

#include <algorithm>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "config/bench_config.h"
#include "daemon/safety.h"
#include "drivers/registry.h"
#include "sim/clock.h"
#include "sim/params.h"
#include "sim/world.h"

namespace metabench::daemon {

// The virtual lab's hidden "as printed" deviations and placement, from [world].
struct WorldSettings {
  std::uint64_t seed = 42;
  double frame_compliance_mm_per_n = 0.002;
  double contact_mm = 5.0;  // where the mounted specimen is touched along the stage axis
  // The keys of every cell type's virtual prints (sim::CellType::worldParams(): the springs' modulus,
  // thickness, hysteresis, scatter and fatigue; the fold rows' modulus, hinge scatter, relaxation and marker
  // ids), each set or at its default. Documented in README.md ("Configuration").
  sim::ParamValues cells;
  double cell(const std::string& key) const { return cells.at(key); }
};

// Live marker tracking during runs, from [tracking]; needs a camera device.
struct TrackingSettings {
  bool enabled = false;
  std::string dictionary = "4x4_50";
  double frame_rate_hz = 0;   // 0: the camera's rate
  std::string calibration;    // camera calibration file with a plane homography: px -> mm
  double marker_size_mm = 0;  // else: scale from the markers' side length (camera square onto the plane)
  std::vector<int> ids;       // only these marker ids (empty: all)
};

// Cross-checks of the bench config against its devices, before any is opened: 2 × the travel margin must
// leave stage travel, the sample rate must not exceed the gauge's maximum rate, the bench force limit must
// not exceed the gauge capacity. Throws config::ConfigError naming the key's file and line.
void checkBenchAgainstDevices(const config::BenchConfig& config, const drivers::ForceGauge& gauge,
                              const std::string& gauge_role, const drivers::LinearStage& stage,
                              const std::string& stage_role);

class Bench {
 public:
  // Builds and opens the devices. Throws config::ConfigError (bad config) or drivers::DeviceSetupError.
  // `time_override` replaces [bench] time when set.
  Bench(config::BenchConfig config, std::string config_text,
        std::optional<config::TimeBase> time_override = {});
  ~Bench();

  const config::BenchConfig& config() const { return config_; }
  const std::string& configText() const { return config_text_; }
  sim::Clock& clock() { return *clock_; }
  bool simulatedTime() const { return clock_->simulated(); }
  // The simulated world, or nullptr on a bench with real devices only.
  sim::World* world() { return world_.get(); }
  const WorldSettings& worldSettings() const { return world_settings_; }
  const TrackingSettings& tracking() const { return tracking_; }

  drivers::ForceGauge& gauge() { return *gauge_; }
  drivers::LinearStage& stage() { return *stage_; }
  drivers::Camera* camera() { return camera_; }
  SafetySupervisor& safety() { return *safety_; }
  // The rate the sampler reads and the safety supervisor checks the gauge during runs: the bench's
  // sample_rate_hz, or a method's faster recording rate. A method recording slower is decimated; safety is
  // never slower than the bench rate.
  double checkRateHz(double record_rate_hz) const { return std::max(config_.sample_rate_hz, record_rate_hz); }
  const std::map<std::string, std::unique_ptr<drivers::Device>>& devices() const { return devices_; }

  // The load-frame compliance every run subtracts: the active frame calibration's (`metabench
  // calibrate-frame`), else the config's frame_compliance_mm_per_n. Thread-safe.
  double frameComplianceMmPerN() const;
  // A specimen of stiffness `k_specimen_n_per_mm` in series with that frame: what the stage pushes against,
  // for the overshoot rule. The specimen's own where either is not positive.
  double seriesStiffnessNPerMm(double k_specimen_n_per_mm) const;
  // The frame calibration in use (0: the config's value).
  std::int64_t frameCalibrationId() const;
  // Sets it (id 0 and any value: back to the config's).
  void setFrameCalibration(std::int64_t id, double compliance_mm_per_n);

 private:
  mutable std::mutex frame_mutex_;
  std::int64_t frame_calibration_id_ = 0;
  double frame_compliance_mm_per_n_ = 0;
  config::BenchConfig config_;
  std::string config_text_;
  std::unique_ptr<sim::Clock> clock_;
  WorldSettings world_settings_;
  TrackingSettings tracking_;
  std::unique_ptr<sim::World> world_;
  std::map<std::string, std::unique_ptr<drivers::Device>> devices_;
  drivers::ForceGauge* gauge_ = nullptr;
  drivers::LinearStage* stage_ = nullptr;
  drivers::Camera* camera_ = nullptr;
  std::unique_ptr<SafetySupervisor> safety_;
};

}  // namespace metabench::daemon
