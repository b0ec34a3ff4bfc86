// Live marker tracking during runs.
#include "daemon/capture.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <vector>

#include "analysis/tracking/calibration.h"
#include "analysis/tracking/tracker.h"
#include "drivers/camera/sim_camera.h"

namespace metabench::daemon {

namespace {

constexpr int kMaxFailures = 10;

analysis::tracking::TrackerSettings trackerSettings(const TrackingSettings& t) {
  analysis::tracking::TrackerSettings s;
  s.dictionary = t.dictionary;
  s.expected_ids.insert(t.ids.begin(), t.ids.end());
  return s;
}

}  // namespace

struct Capture::Impl {
  Bench& bench;
  RecordBus& bus;
  RunObserver* observer = nullptr;
  std::int64_t run_id;
  double t0;
  analysis::tracking::MarkerTracker tracker;
  std::optional<analysis::tracking::CameraCalibration> calibration;
  double period_s = 0;
  double next_due_s = 0;
  int failures = 0;
  bool dead = false;
  // Without a plane calibration, millimetres from the marker size: one scale for the run, the marker size
  // over the median side of its first kScaleObservations observations (until then, of those so far), so
  // that a marker at rest stays at rest instead of following each observation's own noisy side.
  static constexpr std::size_t kScaleObservations = 200;
  std::vector<double> sides_px;
  double mm_per_px = 0;

  double markerScale(double side_px) {
    if (sides_px.size() < kScaleObservations) {
      sides_px.push_back(side_px);
      std::vector<double> sorted = sides_px;
      auto mid = sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2);
      std::nth_element(sorted.begin(), mid, sorted.end());
      mm_per_px = bench.tracking().marker_size_mm / *mid;
    }
    return mm_per_px;
  }

  Impl(Bench& b, RecordBus& r, std::int64_t id, double start, double rate_hz)
      : bench(b), bus(r), run_id(id), t0(start), tracker(trackerSettings(b.tracking())) {
    const TrackingSettings& t = b.tracking();
    if (!t.calibration.empty()) {
      calibration = analysis::tracking::loadCalibration(t.calibration);
      if (!calibration->plane_px_to_mm) {
        throw std::runtime_error("calibration '" + t.calibration +
                                 "' has no specimen-plane homography (px -> mm)");
      }
    }
    double rate = t.frame_rate_hz > 0 ? t.frame_rate_hz : b.camera()->frameRateHz();
    if (rate_hz > 0) rate = rate > 0 ? std::min(rate, rate_hz) : rate_hz;
    period_s = rate > 0 ? 1.0 / rate : 1.0 / 30.0;
    next_due_s = b.clock().now_s();
  }

  void event(const std::string& kind, const std::string& detail) {
    bus.publish(EventRecord{run_id, bench.clock().now_s() - t0, kind, detail});
  }
};

Capture::Capture(Bench& bench, RecordBus& bus, std::int64_t run_id, double t0_s, RunObserver* observer,
                 double frame_rate_hz, std::int64_t first_frame)
    : impl_(std::make_unique<Impl>(bench, bus, run_id, t0_s, frame_rate_hz)),
      first_frame_(first_frame),
      frames_(first_frame) {
  impl_->observer = observer;
}

Capture::~Capture() {
  stop();
}

void Capture::start() {
  thread_ = std::thread([this] {
    while (!stop_.load() && !impl_->dead) {
      impl_->bench.clock().sleepUntil(impl_->next_due_s);
      if (stop_.load()) break;
      if (!active_.load()) {
        impl_->next_due_s += impl_->period_s;  // looks again a frame later
        continue;
      }
      grabOne();
    }
  });
}

void Capture::pump() {
  if (!active_.load(std::memory_order_relaxed) || impl_->dead ||
      impl_->bench.clock().now_s() < impl_->next_due_s)
    return;
  grabOne();
}

void Capture::stop() noexcept {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

std::string Capture::lostReason() const {
  std::lock_guard lock(lost_mutex_);
  return lost_reason_;
}

void Capture::grabOne() {
  Impl& c = *impl_;
  double now = c.bench.clock().now_s();
  c.next_due_s = std::max(c.next_due_s + c.period_s, now);
  auto grabbed = c.bench.camera()->grab();
  if (!grabbed) {
    c.event("camera", "camera '" + c.bench.camera()->name() + "': " + grabbed.error().describe());
    if (++c.failures >= kMaxFailures) {
      c.dead = true;
      c.event("camera", "tracking stopped after " + std::to_string(kMaxFailures) + " failed grabs in a row");
      {
        std::lock_guard lock(lost_mutex_);
        lost_reason_ =
            std::to_string(kMaxFailures) + " failed grabs in a row, the last " + grabbed.error().describe();
      }
      lost_ = true;
    }
    return;
  }
  c.failures = 0;
  // The run's clock at the frame: the camera's own stamp where it is on the bench clock the force samples
  // use too (a V4L2 buffer time, the sim camera's exposure), else the grab. A stamp more than a second from
  // the grab is not trusted.
  const double grabbed_s = c.bench.clock().now_s();
  double frame_s = grabbed_s;
  if (c.bench.camera()->stampsOnBenchClock()) {
    const double stamp = grabbed.value().t.mono_s;
    if (std::isfinite(stamp) && std::abs(stamp - grabbed_s) < 1.0) frame_s = stamp;
  }
  double t_s = frame_s - c.t0;
  std::int64_t frame = frames_.fetch_add(1);
  analysis::tracking::FrameObservations obs;
  try {
    obs = c.tracker.process(grabbed.value().image, frame, t_s);
  } catch (const std::exception& e) {
    c.event("tracking", std::string("frame ") + std::to_string(frame) + ": " + e.what());
    return;
  }
  for (const auto& w : obs.warnings) c.event("tracking", "frame " + std::to_string(frame) + ": " + w);
  std::vector<TrackRecord> rows;
  rows.reserve(obs.markers.size());
  for (const auto& m : obs.markers) {
    TrackRecord r;
    r.run_id = c.run_id;
    r.frame = frame;
    r.t_s = t_s;
    r.marker_id = m.id;
    r.x_px = m.centre_px.x;
    r.y_px = m.centre_px.y;
    if (c.calibration) {
      auto undistorted = analysis::tracking::undistortPixels({m.centre_px}, *c.calibration);
      cv::Point2d mm = analysis::tracking::applyHomography(*c.calibration->plane_px_to_mm, undistorted[0]);
      r.has_mm = true;
      r.x_mm = mm.x;
      r.y_mm = mm.y;
    } else if (c.bench.tracking().marker_size_mm > 0 && m.side_px > 0) {
      const double scale = c.markerScale(m.side_px);
      r.has_mm = true;
      r.x_mm = m.centre_px.x * scale;
      r.y_mm = m.centre_px.y * scale;
    }
    rows.push_back(r);
  }
  observations_ += static_cast<std::int64_t>(rows.size());  // measured ones (truth rows come after)
  // On the simulated bench, the true centres of what the camera drew in this frame, for comparison.
  if (auto* sim = dynamic_cast<drivers::SimCamera*>(c.bench.camera())) {
    const auto truth = sim->lastTruth();
    for (std::size_t k = 0; k < truth.markers.size() && k < truth.plane_mm.size(); ++k) {
      TrackRecord r;
      r.run_id = c.run_id;
      r.frame = frame;
      r.t_s = t_s;
      r.marker_id = truth.markers[k].id;
      r.x_px = truth.markers[k].centre_px.x;
      r.y_px = truth.markers[k].centre_px.y;
      r.has_mm = true;
      r.x_mm = truth.plane_mm[k].x;
      r.y_mm = truth.plane_mm[k].y;
      r.truth = true;
      r.visible = truth.markers[k].visible_fraction;
      rows.push_back(r);
    }
  }
  if (!rows.empty()) {
    if (c.observer) c.observer->onTracks(rows.data(), rows.size());
    c.bus.publish(rows.data(), rows.size());
  }
}

}  // namespace metabench::daemon
