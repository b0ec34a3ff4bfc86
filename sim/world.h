// The simulated lab: one stage axis, the load frame, and the virtual specimen the sim gauge reads.
//
// Geometry: the stage carriage moves along x (mm). The specimen is mounted between the gauge (fixed to the
// carriage) and the frame; it is touched at x = contact_mm. For x > contact_mm the specimen is deflected by
// d = x - contact_mm - F * compliance, where F is the force it pushes back with and compliance the load
// frame's (mm/N): the gauge reads F, the stage reads x. Behind contact (x <= contact_mm) the gauge reads
// nothing. Sim stage and sim gauge share one World, so force follows position.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <vector>

#include "sim/clock.h"
#include "sim/specimen_model.h"

namespace metabench::sim {

struct WorldConfig {
  double frame_compliance_mm_per_n = 0.002;
  std::uint64_t seed = 1;
};

// Trapezoidal motion of the simulated carriage.
struct Kinematics {
  double position_mm = 0;
  double velocity_mm_s = 0;
  bool moving = false;
};

// Thread-safe: every method locks.
class World {
 public:
  World(Clock& clock, WorldConfig config);

  Clock& clock() { return clock_; }
  const WorldConfig& config() const { return config_; }
  std::mt19937_64& rng() { return rng_; }  // lock with mutex() when used outside

  // Stage axis. The motion starts at `start_s` from the state at that time, with the given limits.
  void commandMove(double target_mm, double speed_mm_s, double accel_mm_s2, double start_s);
  // Decelerates at `decel_mm_s2` from the state at `start_s` (a stop).
  void commandStop(double decel_mm_s2, double start_s);
  void setPosition(double position_mm);  // homing: teleports the axis (not moving)
  Kinematics kinematicsAt(double t_s) const;

  // Specimen.
  void mount(std::shared_ptr<SpecimenModel> specimen, double contact_mm);
  void unmount();
  bool mounted() const;
  // The mounted specimen's hidden parameters (SpecimenModel::truth()); empty when nothing is mounted.
  std::map<std::string, double> specimenTruth() const;
  double contactMm() const;
  // The mounted specimen's markers (SpecimenModel::markers()) at its state of the last forceAt(), with x on
  // the stage axis (contact_mm added); empty when nothing is mounted.
  std::vector<SpecimenMarker> specimenMarkers() const;
  // The mounted specimen's occluders (SpecimenModel::occluders()) at the same state, shifted like
  // specimenMarkers() (contact_mm added to every x); empty when nothing is mounted.
  std::vector<SpecimenOccluder> specimenOccluders() const;
  // The force on the gauge at time t_s (0 when not touching). Advances the specimen's memory: call in time
  // order. Tells the specimen the time first (SpecimenModel::setTime), also when it is not touched.
  double forceAt(double t_s);
  // The specimen deflection that goes with the last forceAt().
  double lastDeflectionMm() const;

  std::mutex& mutex() const { return mutex_; }

 private:
  struct Profile {
    double start_s = 0, x0 = 0, v0 = 0;
    double target = 0, vmax = 0, accel = 1;
    bool stopping = false;
  };
  Kinematics evaluate(const Profile& p, double t_s) const;

  Clock& clock_;
  WorldConfig config_;
  mutable std::mutex mutex_;
  std::mt19937_64 rng_;
  Profile profile_;
  std::shared_ptr<SpecimenModel> specimen_;
  double contact_mm_ = 0;
  double last_deflection_mm_ = 0;
};

}  // namespace metabench::sim
