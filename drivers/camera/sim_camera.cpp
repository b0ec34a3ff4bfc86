// Simulated camera on the sim bench (see sim_camera.h).
#include "drivers/camera/sim_camera.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sim/camera/marker_patterns.h"

namespace metabench::drivers {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

SimCamera::SimCamera(std::string role, SimCameraConfig config, sim::World& world)
    : Camera(std::move(role), "sim-camera"), config_(std::move(config)), world_(world) {
  config_.dictionary = sim::canonicalDictionaryName(config_.dictionary);  // throws on an unknown name
  for (const auto& m : config_.markers)
    patterns_.push_back(sim::markerPattern(config_.dictionary, m.id));  // throws on a bad id
  dictionary_size_ = sim::dictionarySize(config_.dictionary);
  double a = config_.tilt_deg * kPi / 180;
  // World-to-camera rotation: a tilt about the plane's x axis.
  rotation_ = cv::Matx33d(1, 0, 0, 0, std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a));
  // Camera centre: distance_mm from the view point, back along the optical axis (camera z in world
  // coordinates).
  cv::Vec3d axis = rotation_.t() * cv::Vec3d(0, 0, 1);
  centre_ = cv::Vec3d(config_.view_x_mm, config_.view_y_mm, 0) - config_.distance_mm * axis;
}

void SimCamera::doOpen() {
  index_ = 0;
  next_t_s_ = world_.clock().now_s();
  drop_state_ = config_.render.seed * 0x9E3779B97F4A7C15ull + 1;
}

cv::Point2d SimCamera::project(cv::Point2d p) const {
  cv::Vec3d c = rotation_ * (cv::Vec3d(p.x, p.y, 0) - centre_);
  // Principal point at the image centre in OpenCV's convention: ((W - 1) / 2, (H - 1) / 2).
  return {config_.focal_px * c[0] / c[2] + 0.5 * (config_.width - 1),
          config_.focal_px * c[1] / c[2] + 0.5 * (config_.height - 1)};
}

void SimCamera::addFixedPattern(cv::Mat cells, std::array<cv::Point2d, 4> corners_mm, int id,
                                double quiet_zone) {
  std::lock_guard lock(mutex_);
  fixed_.push_back(Fixed{std::move(cells), corners_mm, id, quiet_zone});
}

SimCameraTruth SimCamera::lastTruth() const {
  std::lock_guard lock(mutex_);
  return truth_;
}

Result<Frame> SimCamera::grab() {
  if (auto s = requireReady(); !s) return s.error();
  sim::Clock& clock = world_.clock();
  // Simulated time belongs to whoever drives the bench (sim/clock.h): the camera never moves it. On a real
  // clock grab() waits for the next frame time as a camera does; on a simulated one the frame is exposed
  // now, and the caller paces its grabs (the run's sampler grabs at the capture rate).
  if (!clock.simulated() && clock.now_s() < next_t_s_) clock.sleepUntil(next_t_s_);
  const double t = clock.now_s();
  next_t_s_ = std::max(next_t_s_ + 1.0 / config_.fps, t);
  const long long index = index_++;
  if (config_.fail_after_frames > 0 && index >= config_.fail_after_frames)
    return DeviceError{Errc::kIo, "camera disconnected (injected after " +
                                      std::to_string(config_.fail_after_frames) + " frames)"};
  if (config_.drop_probability > 0) {
    drop_state_ ^= drop_state_ << 13, drop_state_ ^= drop_state_ >> 7, drop_state_ ^= drop_state_ << 17;
    if (static_cast<double>(drop_state_ % 1000000) / 1e6 < config_.drop_probability)
      return DeviceError{Errc::kTimeout, "frame " + std::to_string(index) + " dropped (injected)"};
  }
  const double carriage = world_.kinematicsAt(t).position_mm;

  std::vector<sim::PlanarPattern> scene;
  std::vector<cv::Point2d> plane;
  {
    std::lock_guard lock(mutex_);
    for (const auto& f : fixed_) {
      sim::PlanarPattern p;
      p.id = f.id;
      p.cells = f.cells;
      p.quiet_zone_cells = f.quiet_zone;
      for (int i = 0; i < 4; ++i) p.corners_px[i] = project(f.corners_mm[i]);
      scene.push_back(p);
      if (f.id >= 0) plane.push_back((f.corners_mm[0] + f.corners_mm[2]) * 0.5);
    }
  }
  auto place = [&](int id, const cv::Mat& cells, cv::Point2d c, double side_mm) {
    const double h = 0.5 * side_mm;
    sim::PlanarPattern p;
    p.id = id;
    p.cells = cells;
    p.quiet_zone_cells = 1.0;
    const cv::Point2d off[4] = {{-h, -h}, {h, -h}, {h, h}, {-h, h}};
    for (int i = 0; i < 4; ++i) p.corners_px[i] = project(c + off[i]);
    scene.push_back(p);
    plane.push_back(c);
  };
  for (size_t k = 0; k < config_.markers.size(); ++k) {
    const SimMarker& m = config_.markers[k];
    place(m.id, patterns_[k], {m.x_mm + (m.carried ? carriage : 0.0), m.y_mm}, config_.marker_size_mm);
  }
  // The specimen as of the world's last force reading. An id the dictionary lacks cannot be printed: such a
  // marker is left out (and so absent from the truth).
  const std::size_t first_specimen = plane.size();
  for (const auto& m : world_.specimenMarkers()) {
    if (m.id < 0 || m.id >= dictionary_size_) continue;
    auto it = specimen_patterns_.find(m.id);
    if (it == specimen_patterns_.end())
      it = specimen_patterns_.emplace(m.id, sim::markerPattern(config_.dictionary, m.id)).first;
    place(m.id, it->second, {m.x_mm, m.y_mm + config_.specimen_y_mm}, config_.specimen_marker_size_mm);
  }
  // The plane-to-image map is a homography, so a polygon's edges stay straight: projecting its vertices is
  // exact. A polygon with fewer than 3 vertices covers nothing and is left out.
  std::vector<sim::FilledPolygon> occluders;
  for (const auto& o : world_.specimenOccluders()) {
    if (o.polygon_mm.size() < 3) continue;
    sim::FilledPolygon poly;
    poly.grey = o.grey;
    for (const auto& [x, y] : o.polygon_mm)
      poly.vertices_px.push_back(project({x, y + config_.specimen_y_mm}));
    occluders.push_back(std::move(poly));
  }
  sim::RenderOptions ro = config_.render;
  ro.seed = config_.render.seed * 1000003ull + static_cast<std::uint64_t>(index);
  sim::RenderedFrame r = sim::renderPatterns({config_.width, config_.height}, scene, ro, occluders);

  SimCameraTruth truth;
  truth.index = index;
  truth.t_s = t;
  truth.carriage_mm = carriage;
  truth.markers = r.truth;
  truth.plane_mm = plane;
  truth.first_specimen_marker = first_specimen;
  for (auto& poly : occluders) truth.occluders_px.push_back(std::move(poly.vertices_px));
  {
    std::lock_guard lock(mutex_);
    truth_ = std::move(truth);
  }
  Frame f;
  f.image = r.image;
  f.t = {t, clock.wall_ms()};
  f.index = index;
  return f;
}

std::unique_ptr<Device> createSimCamera(const std::string& role, config::Section& options,
                                        const DriverContext& ctx) {
  if (!ctx.world)
    throw options.error("driver", "sim-camera needs the simulated world ([world] in the bench config)");
  SimCameraConfig c;
  c.width = static_cast<int>(options.integer("width", c.width, 64, 8192));
  c.height = static_cast<int>(options.integer("height", c.height, 64, 8192));
  c.fps = options.number("fps", c.fps, 0.1, 1000);
  c.dictionary = options.string("dictionary", c.dictionary);
  c.marker_size_mm = options.number("marker_size_mm", c.marker_size_mm, 0.5, 500);
  std::vector<double> ids = options.numbers("marker_ids", {0, 1});
  std::vector<double> xs = options.numbers("marker_x_mm", {-20, 20});
  std::vector<double> ys = options.numbers("marker_y_mm", {0, 0});
  std::vector<double> fixed = options.numbers("fixed_ids", {});
  if (xs.size() != ids.size() || ys.size() != ids.size())
    throw options.error("marker_ids", "marker_ids, marker_x_mm and marker_y_mm must have the same length");
  for (size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] < 0 || ids[i] != std::floor(ids[i]))
      throw options.error("marker_ids", "ids must be whole numbers >= 0");
    bool carried = std::find(fixed.begin(), fixed.end(), ids[i]) == fixed.end();
    c.markers.push_back(SimMarker{static_cast<int>(ids[i]), xs[i], ys[i], carried});
  }
  c.focal_px = options.number("focal_px", c.focal_px, 10, 1e6);
  c.distance_mm = options.number("distance_mm", c.distance_mm, 10, 1e5);
  c.tilt_deg = options.number("tilt_deg", c.tilt_deg, -60, 60);
  c.view_x_mm = options.number("view_x_mm", c.view_x_mm, -1e4, 1e4);
  c.view_y_mm = options.number("view_y_mm", c.view_y_mm, -1e4, 1e4);
  c.render.blur_sigma_px = options.number("blur_sigma_px", c.render.blur_sigma_px, 0, 20);
  c.render.noise_sigma = options.number("noise_sigma", c.render.noise_sigma, 0, 100);
  c.render.background = options.number("background", c.render.background, 0, 255);
  c.render.gain_x = options.number("illumination_gradient_x", 0, -1, 1);
  c.render.gain_y = options.number("illumination_gradient_y", 0, -1, 1);
  c.render.seed = static_cast<std::uint64_t>(options.integer("seed", 1, 0, 1ll << 62));
  c.drop_probability = options.number("drop_probability", 0, 0, 1);
  c.fail_after_frames = options.integer("fail_after_frames", 0, 0, INT64_MAX);
  c.specimen_y_mm = options.number("specimen_y_mm", c.specimen_y_mm, -1e4, 1e4);
  c.specimen_marker_size_mm = options.number("specimen_marker_size_mm", c.specimen_marker_size_mm, 0.5, 500);
  try {
    return std::make_unique<SimCamera>(role, c, *ctx.world);
  } catch (const std::invalid_argument& e) {
    throw options.error("marker_ids", e.what());
  }
}

}  // namespace metabench::drivers
