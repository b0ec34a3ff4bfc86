// A simulated camera on the simulated bench: a pinhole camera looking down at the bench plane, rendering
// printed ArUco markers (with their white margin) that ride on the sim stage carriage, so they move with the
// stage, plus optional fixed markers and patterns (e.g. a calibration board) on the frame. Reports the exact
// ground truth of every frame (pixel convention: OpenCV's, centre of the top-left pixel at (0, 0)).
//
// Plane coordinates (mm): x along the stage axis, y across it; a marker's plane position is its offset plus
// the carriage position (carried markers) or fixed. The markers of the mounted specimen
// (sim::World::specimenMarkers) are drawn as well, at plane x = their stage-axis x and plane y = their y plus
// specimen_y_mm, after (over) the configured ones, and its occluders (sim::World::specimenOccluders, mapped
// the same way) are filled in over all markers, so a member can cover part of a marker. Marker patterns come
// from sim/camera/marker_patterns.h. The camera sits `distance_mm` above the point (view_x_mm,
// view_y_mm), tilted by tilt_deg about the x axis, and looks at it; image x follows plane x, image y plane y.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "drivers/camera.h"
#include "drivers/registry.h"
#include "sim/camera/marker_renderer.h"

namespace metabench::drivers {

struct SimMarker {
  int id = 0;
  double x_mm = 0, y_mm = 0;  // centre on the plane (carried: relative to the carriage position)
  bool carried = true;
};

struct SimCameraConfig {
  int width = 1280, height = 720;
  double fps = 30;
  std::string dictionary = "4x4_50";
  double marker_size_mm = 12;  // black square side
  std::vector<SimMarker> markers;
  double focal_px = 1400;
  double distance_mm = 400;
  double tilt_deg = 0;
  double view_x_mm = 0, view_y_mm = 0;
  sim::RenderOptions render;    // blur, noise, background, illumination, seed
  double drop_probability = 0;  // fault injection: a grab fails with kTimeout this often
  // Fault injection: from this frame on every grab fails with kIo, as an unplugged camera's (0: never).
  long long fail_after_frames = 0;
  // Where the specimen lies across the stage axis: its markers' y in its own frame plus this. The default
  // keeps a fold row's markers clear of carried markers at y = 0 (marker_y_mm's default).
  double specimen_y_mm = 20;
  // Black square side of the specimen's markers. With its white margin (8/6 of the side for a 4x4 marker:
  // 8 mm) it fits on a 15 mm fold cell and beside a folded neighbour (10.75 mm apart with the default
  // geometry), not between two fully folded ones (6.5 mm); at the default view it is 21 px, which the
  // tracker still finds.
  double specimen_marker_size_mm = 6;
};

struct SimCameraTruth {
  long long index = 0;
  double t_s = 0;
  double carriage_mm = 0;
  // Pixel truth of every marker drawn: fixed patterns with an id, the config's markers, then the specimen's
  // (those whose id the dictionary has), in that order.
  // Each one's visible_fraction counts what the patterns drawn after it and the specimen's occluders cover:
  // below 1 a marker is (partly) covered, which is not the same as lost by the tracker.
  std::vector<sim::MarkerTruth> markers;
  std::vector<cv::Point2d> plane_mm;  // plane position of each marker in `markers`
  // markers[first_specimen_marker ..] are the specimen's, in World::specimenMarkers() order.
  std::size_t first_specimen_marker = 0;
  std::vector<std::vector<cv::Point2d>> occluders_px;  // the specimen's occluders as drawn, in pixels
};

class SimCamera final : public Camera {
 public:
  SimCamera(std::string role, SimCameraConfig config, sim::World& world);

  // Renders the scene as of the world's clock. On a real clock it first waits for the next frame time (one
  // frame per 1/fps); on a simulated clock it never advances time: the frame is exposed at the present, and
  // the caller, who owns simulated time, advances the clock between grabs (sim/clock.h). Errors: kNotReady,
  // kTimeout (injected drop), kIo (injected disconnection).
  Result<Frame> grab() override;
  cv::Size resolution() const override { return {config_.width, config_.height}; }
  double frameRateHz() const override { return config_.fps; }

  // The ground truth of the last frame grab() returned.
  SimCameraTruth lastTruth() const;
  // Plane point (mm, z = 0) to pixel, exactly as the renderer maps it.
  cv::Point2d project(cv::Point2d plane_mm) const;
  // A fixed planar pattern (cells as in sim::PlanarPattern; corners on the plane in mm, TL TR BR BL). id < 0
  // for anonymous patterns such as a calibration board. Any thread, before or between grabs.
  void addFixedPattern(cv::Mat cells, std::array<cv::Point2d, 4> corners_mm, int id = -1,
                       double quiet_zone = 0);
  const SimCameraConfig& config() const { return config_; }

 protected:
  void doOpen() override;
  void doClose() noexcept override {}

 private:
  struct Fixed {
    cv::Mat cells;
    std::array<cv::Point2d, 4> corners_mm;
    int id;
    double quiet_zone;
  };
  SimCameraConfig config_;
  sim::World& world_;
  std::vector<cv::Mat> patterns_;
  // The specimen's markers change with what is mounted: their patterns are looked up on first use.
  int dictionary_size_ = 0;
  std::map<int, cv::Mat> specimen_patterns_;
  cv::Matx33d rotation_;
  cv::Vec3d centre_;
  mutable std::mutex mutex_;
  SimCameraTruth truth_;
  std::vector<Fixed> fixed_;
  long long index_ = 0;
  double next_t_s_ = 0;
  std::uint64_t drop_state_ = 0;
};

std::unique_ptr<Device> createSimCamera(const std::string& role, config::Section& options,
                                        const DriverContext& ctx);

}  // namespace metabench::drivers
