// Camera drivers: the Camera contract over every implementation (video file, image sequence, sim camera), the
// registry entries and their options, end of stream and unreadable sources, and the sim camera on the sim
// bench: markers that ride on the stage carriage, tracked in millimetres against known stage steps.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <set>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "analysis/tracking/calibration.h"
#include "analysis/tracking/tracker.h"
#include "config/section.h"
#include "drivers/camera/sim_camera.h"
#include "drivers/camera/video_camera.h"
#include "drivers/linear_stage.h"
#include "drivers/registry.h"
#include "sim/camera/marker_sequence.h"
#include "sim/fold/virtual_fold_row.h"
#include "sim/world.h"
#include "tests/fixtures/charuco_plane.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
namespace at = analysis::tracking;
namespace fs = std::filesystem;

namespace {

const fs::path& tempDir() {
  static const metabench::testing::TestDir dir("cameras");
  return dir.path();
}

// A short MJPG AVI and a PNG sequence of a synthetic marker sequence, written once.
const std::vector<cv::Mat>& sourceFrames() {
  static std::vector<cv::Mat> frames = [] {
    auto dict = at::MarkerDictionary::byName("4x4_50");
    sim::MarkerSequenceSpec spec;
    spec.size = {640, 360};
    spec.ids = {0, 1, 2};
    spec.sides_px = {40};
    spec.frames = 12;
    spec.motion_px = 20;
    std::vector<cv::Mat> out;
    cv::VideoWriter w((tempDir() / "clip.avi").string(), cv::CAP_FFMPEG,
                      cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25, spec.size, true);
    for (int i = 0; i < spec.frames; ++i) {
      cv::Mat img = sim::renderSequenceFrame(
                        spec, [&](int id) { return dict.pattern(id); }, i)
                        .image;
      cv::Mat bgr;
      cv::cvtColor(img, bgr, cv::COLOR_GRAY2BGR);
      w.write(bgr);
      char name[32];
      std::snprintf(name, sizeof name, "frame_%04d.png", i);
      cv::imwrite((tempDir() / name).string(), img);
      out.push_back(img);
    }
    return out;
  }();
  return frames;
}

struct CameraCase {
  std::string name;
  std::function<std::unique_ptr<drivers::Camera>(sim::Clock&, sim::World&)> make;
};

class CameraContract : public ::testing::TestWithParam<CameraCase> {};

}  // namespace

TEST_P(CameraContract, LifecycleFramesAndTimestamps) {
  sourceFrames();
  sim::SimClock clock;
  sim::World world(clock, {});
  auto cam = GetParam().make(clock, world);
  EXPECT_EQ(cam->grab().error().code, drivers::Errc::kNotReady);
  cam->open();
  double last_t = -1;
  for (int i = 0; i < 5; ++i) {
    clock.advance(1.0 / cam->frameRateHz());  // the test owns simulated time: a frame interval per grab
    auto f = cam->grab();
    ASSERT_TRUE(f.ok()) << f.error().describe();
    EXPECT_EQ(f.value().index, i);
    EXPECT_GT(f.value().t.mono_s, last_t);
    last_t = f.value().t.mono_s;
    EXPECT_EQ(f.value().image.size(), cam->resolution());
    EXPECT_TRUE(f.value().image.type() == CV_8UC1 || f.value().image.type() == CV_8UC3);
  }
  EXPECT_GT(cam->frameRateHz(), 0);
  cam->close();
  EXPECT_EQ(cam->grab().error().code, drivers::Errc::kNotReady);
}

INSTANTIATE_TEST_SUITE_P(
    Cameras, CameraContract,
    ::testing::Values(CameraCase{"video_file",
                                 [](sim::Clock& c, sim::World&) -> std::unique_ptr<drivers::Camera> {
                                   return std::make_unique<drivers::VideoCamera>(
                                       "cam",
                                       drivers::VideoCameraConfig{.source = (tempDir() / "clip.avi").string(),
                                                                  .exposure = std::nullopt},
                                       c);
                                 }},
                      CameraCase{"image_sequence",
                                 [](sim::Clock& c, sim::World&) -> std::unique_ptr<drivers::Camera> {
                                   return std::make_unique<drivers::VideoCamera>(
                                       "cam",
                                       drivers::VideoCameraConfig{
                                           .source = (tempDir() / "frame_%04d.png").string(),
                                           .fps = 10,
                                           .exposure = std::nullopt,
                                           .grey = true},
                                       c);
                                 }},
                      CameraCase{"sim_camera",
                                 [](sim::Clock&, sim::World& w) -> std::unique_ptr<drivers::Camera> {
                                   drivers::SimCameraConfig cfg;
                                   cfg.width = 320, cfg.height = 240;
                                   cfg.markers = {{0, 0, 0, true}};
                                   return std::make_unique<drivers::SimCamera>("cam", cfg, w);
                                 }}),
    [](const auto& info) { return info.param.name; });

TEST(VideoCamera, EndOfStreamAndUnreadableSources) {
  const auto& frames = sourceFrames();
  sim::RealClock clock;
  drivers::VideoCamera cam(
      "cam", {.source = (tempDir() / "clip.avi").string(), .exposure = std::nullopt, .grey = true}, clock);
  cam.open();
  EXPECT_EQ(cam.frameCount(), static_cast<long long>(frames.size()));
  for (size_t i = 0; i < frames.size(); ++i) {
    auto f = cam.grab();
    ASSERT_TRUE(f.ok()) << i;
    EXPECT_NEAR(f.value().t.mono_s, i / 25.0, 1e-3);  // media time from the container
    EXPECT_LT(cv::norm(f.value().image, frames[i], cv::NORM_L1) / frames[i].total(),
              3.0);  // MJPG, same picture
  }
  auto end = cam.grab();
  ASSERT_FALSE(end.ok());
  EXPECT_EQ(end.error().code, drivers::Errc::kIo);
  EXPECT_EQ(end.error().detail, "end of stream");

  drivers::VideoCamera missing("cam", {.source = (tempDir() / "nope.avi").string(), .exposure = std::nullopt},
                               clock);
  EXPECT_THROW(missing.open(), drivers::DeviceSetupError);
  std::ofstream(tempDir() / "junk.avi") << "this is not a video";
  drivers::VideoCamera junk("cam", {.source = (tempDir() / "junk.avi").string(), .exposure = std::nullopt},
                            clock);
  EXPECT_THROW(junk.open(), drivers::DeviceSetupError);
  EXPECT_EQ(drivers::classifyVideoSource("0"), drivers::VideoSourceKind::kDevice);
  EXPECT_EQ(drivers::classifyVideoSource("/dev/video2"), drivers::VideoSourceKind::kDevice);
  EXPECT_EQ(drivers::classifyVideoSource("rtsp://cam/stream"), drivers::VideoSourceKind::kStream);
  EXPECT_EQ(drivers::classifyVideoSource("run/frame_%04d.png"), drivers::VideoSourceKind::kImageSequence);
  EXPECT_EQ(drivers::classifyVideoSource("run.avi"), drivers::VideoSourceKind::kFile);
}

TEST(CameraRegistry, EntriesReadTheirOptionsAndRejectUnknownOnes) {
  sim::SimClock clock;
  sim::World world(clock, {});
  drivers::DriverContext ctx{clock, &world};
  auto vopts = config::Section::parse("driver = 'video'\nsource = '/tmp/x.avi'\nwidth = 1280\nheight = 720\n",
                                      "b.toml");
  auto v = drivers::createDevice({"camera", "video", vopts}, ctx);
  EXPECT_EQ(v->driver(), "video");
  auto sopts = config::Section::parse(
      "driver = 'sim-camera'\nmarker_ids = [3, 4]\nmarker_x_mm = [-5, 5]\nmarker_y_mm = [0, 0]\nnoise_sigma "
      "= 1.0\n",
      "b.toml");
  auto s = drivers::createDevice({"camera", "sim-camera", sopts}, ctx);
  EXPECT_EQ(s->driver(), "sim-camera");
  sopts->markUsed("driver");
  EXPECT_NO_THROW(sopts->finish());
  auto specimen = config::Section::parse(
      "driver = 'sim-camera'\nspecimen_y_mm = -30\nspecimen_marker_size_mm = 8\n", "b.toml");
  auto sc = drivers::createDevice({"camera", "sim-camera", specimen}, ctx);
  EXPECT_EQ(dynamic_cast<drivers::SimCamera&>(*sc).config().specimen_y_mm, -30);
  EXPECT_EQ(dynamic_cast<drivers::SimCamera&>(*sc).config().specimen_marker_size_mm, 8);
  auto tiny = config::Section::parse("driver = 'sim-camera'\nspecimen_marker_size_mm = 0.1\n", "b.toml");
  EXPECT_THROW(drivers::createDevice({"camera", "sim-camera", tiny}, ctx), config::ConfigError);
  auto bad =
      config::Section::parse("driver = 'sim-camera'\nmarker_ids = [3, 4]\nmarker_x_mm = [1]\n", "b.toml");
  EXPECT_THROW(drivers::createDevice({"camera", "sim-camera", bad}, ctx), config::ConfigError);
  auto badid = config::Section::parse(
      "driver = 'sim-camera'\nmarker_ids = [60]\nmarker_x_mm = [1]\nmarker_y_mm = [0]\n", "b.toml");
  EXPECT_THROW(drivers::createDevice({"camera", "sim-camera", badid}, ctx), config::ConfigError);
  auto nosrc = config::Section::parse("driver = 'video'\n", "b.toml");
  EXPECT_THROW(drivers::createDevice({"camera", "video", nosrc}, ctx), config::ConfigError);
  drivers::DriverContext noworld{clock, nullptr};
  auto s2 = config::Section::parse("driver = 'sim-camera'\n", "b.toml");
  EXPECT_THROW(drivers::createDevice({"camera", "sim-camera", s2}, noworld), config::ConfigError);
}

// The physical test of the spec: markers on the carriage, the stage moved in known 1 mm steps, positions in
// mm through a plane homography from an image of a ChArUco board lying on the plane.
TEST(SimCamera, MarkersOnTheStageAreTrackedInMillimetres) {
  sim::SimClock clock;
  sim::World world(clock, {.frame_compliance_mm_per_n = 0, .seed = 3});
  drivers::DriverContext ctx{clock, &world};
  auto sopts =
      config::Section::parse("driver='sim-stage'\nmin_mm = 0\nmax_mm = 20\nmax_speed_mm_s = 20\n", "b.toml");
  auto stage_dev = drivers::createDevice({"stage", "sim-stage", sopts}, ctx);
  auto& stage = dynamic_cast<drivers::LinearStage&>(*stage_dev);
  stage.open();

  drivers::SimCameraConfig cfg;
  cfg.marker_size_mm = 12;
  cfg.markers = {{0, -30, -12, true}, {1, -10, 12, true}, {2, 10, -12, true}, {3, 30, 12, true}};
  cfg.tilt_deg = 8;
  cfg.view_x_mm = 5;
  cfg.render.noise_sigma = 2.5;
  drivers::SimCamera camera("camera", cfg, world);
  camera.open();

  // Calibration image: the same camera, a board on the plane (and no markers).
  drivers::SimCameraConfig bcfg = cfg;
  bcfg.markers.clear();
  drivers::SimCamera board_cam("board", bcfg, world);
  at::CharucoBoardSpec board{
      .squares_x = 7, .squares_y = 5, .square_mm = 20, .marker_mm = 15, .dictionary = "5x5_50"};
  metabench::testing::placeCharucoBoard(board_cam, board, 5);
  board_cam.open();
  auto bf = board_cam.grab();
  ASSERT_TRUE(bf.ok());
  at::CameraCalibration cal;
  cal.image_size = camera.resolution();
  cal.camera_matrix = cv::Matx33d(cfg.focal_px, 0, 639.5, 0, cfg.focal_px, 359.5, 0, 0, 1);
  cv::Matx33d plane = at::planeFromCharuco(bf.value().image, board, cal);

  at::TrackerSettings ts;
  ts.expected_ids = {0, 1, 2, 3};
  at::MarkerTracker tracker(ts);
  std::map<int, std::vector<cv::Point2d>> static_mm;
  auto settleAndMeasure = [&](int frames) {
    std::map<int, cv::Point2d> mean;
    std::map<int, int> n;
    for (int i = 0; i < frames; ++i) {
      clock.advance(1.0 / cfg.fps);  // the camera never moves simulated time: the test does, a frame a grab
      auto f = camera.grab();
      EXPECT_TRUE(f.ok());
      auto obs = tracker.process(f.value().image, f.value().index, f.value().t.mono_s);
      if (i < frames / 2) continue;  // the stage settles during the first half
      for (auto& o : obs.markers) {
        cv::Point2d mm = at::applyHomography(plane, o.centre_px);
        mean[o.id] += mm, ++n[o.id];
        if (frames > 20) static_mm[o.id].push_back(mm);
      }
    }
    for (auto& [id, m] : mean) m *= 1.0 / n[id];
    return mean;
  };
  auto base = settleAndMeasure(40);  // also the static-jitter record
  ASSERT_EQ(base.size(), 4u);
  double ss = 0, worst = 0;
  int count = 0;
  for (int step = 1; step <= 8; ++step) {
    ASSERT_TRUE(stage.moveTo(step * 1.0, 10).ok());
    auto now = settleAndMeasure(16);
    ASSERT_EQ(now.size(), 4u) << "step " << step;
    for (auto& [id, p] : now) {
      cv::Point2d d = p - base[id];
      double e = cv::norm(d - cv::Point2d(step * 1.0, 0));  // in-plane error of the displacement
      ss += e * e, worst = std::max(worst, e), ++count;
    }
  }
  double rms = std::sqrt(ss / count);
  double jitter = 0;
  for (auto& [id, v] : static_mm) {
    cv::Point2d m(0, 0);
    for (auto& p : v) m += p * (1.0 / v.size());
    double s = 0;
    for (auto& p : v) s += (p - m).dot(p - m) / v.size();
    jitter = std::max(jitter, std::sqrt(s));
  }
  std::printf(
      "sim bench: displacement RMS %.4f mm, max %.4f mm over %d marker-steps; static jitter %.4f mm\n", rms,
      worst, count, jitter);
  EXPECT_LT(rms, 0.10);
  EXPECT_LT(worst, 0.25);
  EXPECT_LT(jitter, 0.02);
}

// A fold row mounted in the world, seen by a camera with the default view and the registry's default
// carried markers: each cell's marker is drawn where the world puts it (plane x on the stage axis, y its
// height across plus specimen_y_mm), inside the image and clear of the carried markers, found by the
// tracker; once a cell has folded its marker stands higher than the unfolded cells'.
TEST(SimCamera, AMountedFoldRowShowsAMarkerOnEachCellTop) {
  sim::SimClock clock;
  sim::World world(clock, {.frame_compliance_mm_per_n = 0, .seed = 3});
  auto row = std::make_shared<sim::VirtualFoldRow>(
      sim::kDefaultFoldMaterial, sim::ParamValues{},
      sim::ParamLists{{sim::kHingeThicknessKey, {0.6, 0.8, 0.4, 1.0}}}, sim::FoldRowDeviation{}, 10);
  const double contact_mm = 5;
  world.setPosition(0);
  world.mount(row, contact_mm);
  drivers::SimCameraConfig cfg;
  cfg.markers = {{0, -20, 0, true}, {1, 20, 0, true}};
  drivers::SimCamera camera("camera", cfg, world);
  camera.open();

  const double width_mm = row->printedModel().params().at("cell_width_mm");
  const double height_mm = row->printedModel().params().at("cell_height_mm");
  // The specimen markers of one frame by id, checked against the world's and the projection.
  auto look = [&] {
    auto f = camera.grab();
    EXPECT_TRUE(f.ok());
    const auto truth = camera.lastTruth();
    EXPECT_EQ(truth.markers.size(), truth.plane_mm.size());
    std::map<int, cv::Point2d> plane;
    const auto placed = world.specimenMarkers();
    for (std::size_t k = 0; k < truth.markers.size(); ++k) {
      const auto& m = truth.markers[k];
      EXPECT_TRUE(m.inside_image) << m.id;
      EXPECT_NEAR(m.visible_fraction, 1.0, 1e-9) << m.id;
      if (m.id < 10) continue;
      const auto& p = truth.plane_mm[k];
      const auto& w = placed.at(static_cast<std::size_t>(m.id - 10));
      EXPECT_DOUBLE_EQ(p.x, w.x_mm);
      EXPECT_DOUBLE_EQ(p.y, w.y_mm + cfg.specimen_y_mm);
      EXPECT_LT(cv::norm(m.centre_px - camera.project(p)), 1e-9);
      plane[m.id] = p;
    }
    at::TrackerSettings ts;
    ts.full_search_interval = 1;
    at::MarkerTracker tracker(ts);
    std::set<int> found;
    for (const auto& o : tracker.process(f.value().image, 0, 0).markers) {
      if (plane.count(o.id) == 0) continue;
      EXPECT_LT(cv::norm(o.centre_px - camera.project(plane[o.id])), 0.5) << o.id;
      found.insert(o.id);
    }
    EXPECT_EQ(found.size(), 4u);
    return plane;
  };

  const auto rest = look();
  ASSERT_EQ(rest.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(rest.at(10 + i).x, contact_mm + (i + 0.5) * width_mm, 1e-9);
    EXPECT_NEAR(rest.at(10 + i).y, height_mm + cfg.specimen_y_mm, 1e-9);
  }

  const auto truth = row->truth();
  const int first = static_cast<int>(truth.at("fold_1_cell"));
  world.setPosition(contact_mm + truth.at("fold_1_position_mm") + 1.0);
  world.forceAt(clock.now_s());
  ASSERT_EQ(row->truth().at("folded_count"), 1);
  const auto folded = look();
  ASSERT_EQ(folded.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    if (i == first) continue;
    EXPECT_GT(folded.at(10 + first).y, folded.at(10 + i).y + 0.5) << i;
    EXPECT_NEAR(folded.at(10 + i).y, rest.at(10 + i).y, 1e-9) << i;
    EXPECT_GT(folded.at(10 + i).x, rest.at(10 + i).x) << "the stage pushed cell " << i << " in";
  }
}

namespace {

// A specimen with one printed marker and a member that, when `covered`, lies over the marker's half at
// x > its centre (the member reaching 20 mm beyond the marker every other way).
class CoveredMarkerSpecimen final : public sim::SpecimenModel {
 public:
  static constexpr int kId = 7;
  static constexpr double kX = 10, kY = 0;
  double force(double, double) override { return 0; }
  double peekForce(double, double) const override { return 0; }
  void reset() override {}
  std::map<std::string, double> truth() const override { return {}; }
  std::vector<sim::SpecimenMarker> markers() const override { return {{kId, kX, kY}}; }
  std::vector<sim::SpecimenOccluder> occluders() const override {
    if (!covered) return {};
    return {{{{kX, kY - 20}, {kX + 20, kY - 20}, {kX + 20, kY + 20}, {kX, kY + 20}}, 40}};
  }
  bool covered = false;
};

// Grey-level statistics of a pixel box [x0, x1] x [y0, y1].
struct BoxStats {
  double mean = 0, min = 0, max = 0;
};
BoxStats boxStats(const cv::Mat& image, int x0, int y0, int x1, int y1) {
  cv::Mat roi = image(cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1));
  BoxStats s;
  cv::minMaxLoc(roi, &s.min, &s.max);
  s.mean = cv::mean(roi)[0];
  return s;
}

}  // namespace

// A member of the specimen covering half of its marker: the world shifts the occluder like the markers, the
// camera draws it over the marker (the covered half is the member's grey, the other half unchanged), the
// truth says half the marker is visible, and the tracker, which found the marker uncovered, either misses it
// or reports it where it is, never pulled off by the member; uncovered again, it is found again.
TEST(SimCamera, AnOccluderCoversHalfOfASpecimenMarker) {
  sim::SimClock clock;
  sim::World world(clock, {.frame_compliance_mm_per_n = 0, .seed = 5});
  auto specimen = std::make_shared<CoveredMarkerSpecimen>();
  const double contact_mm = 5;
  world.setPosition(0);
  world.mount(specimen, contact_mm);
  drivers::SimCameraConfig cfg;
  cfg.markers = {};
  cfg.specimen_marker_size_mm = 12;  // 42 px at the default view
  drivers::SimCamera camera("camera", cfg, world);
  camera.open();

  at::TrackerSettings ts;
  ts.full_search_interval = 4;
  at::MarkerTracker tracker(ts);
  long long frame = 0;
  // Grabs a frame and tracks it: the tracker's report of the marker, if any.
  auto grab = [&](cv::Mat* image, drivers::SimCameraTruth* truth) -> std::optional<cv::Point2d> {
    auto f = camera.grab();
    EXPECT_TRUE(f.ok());
    *image = f.value().image;
    *truth = camera.lastTruth();
    for (const auto& o : tracker.process(*image, frame++, truth->t_s).markers)
      if (o.id == CoveredMarkerSpecimen::kId) return o.centre_px;
    return std::nullopt;
  };

  cv::Mat open_image;
  drivers::SimCameraTruth open_truth;
  for (int i = 0; i < 5; ++i) {
    auto seen = grab(&open_image, &open_truth);
    ASSERT_EQ(open_truth.markers.size(), 1u);
    EXPECT_EQ(open_truth.first_specimen_marker, 0u);
    EXPECT_TRUE(open_truth.occluders_px.empty());
    EXPECT_DOUBLE_EQ(open_truth.markers[0].visible_fraction, 1.0);
    ASSERT_TRUE(seen.has_value()) << "uncovered frame " << i;
    EXPECT_LT(cv::norm(*seen - open_truth.markers[0].centre_px), 0.5);
  }

  specimen->covered = true;
  const auto shifted = world.specimenOccluders();
  ASSERT_EQ(shifted.size(), 1u);
  EXPECT_DOUBLE_EQ(shifted[0].polygon_mm[0].first, contact_mm + CoveredMarkerSpecimen::kX);
  EXPECT_DOUBLE_EQ(shifted[0].polygon_mm[0].second, CoveredMarkerSpecimen::kY - 20);

  int reported = 0;
  for (int i = 0; i < 10; ++i) {
    cv::Mat image;
    drivers::SimCameraTruth truth;
    auto seen = grab(&image, &truth);
    ASSERT_EQ(truth.markers.size(), 1u);
    const sim::MarkerTruth& m = truth.markers[0];
    EXPECT_NEAR(m.visible_fraction, 0.5, 0.03);
    ASSERT_EQ(truth.occluders_px.size(), 1u);
    ASSERT_EQ(truth.occluders_px[0].size(), 4u);
    const cv::Point2d corner_mm(contact_mm + CoveredMarkerSpecimen::kX,
                                CoveredMarkerSpecimen::kY - 20 + cfg.specimen_y_mm);
    EXPECT_LT(cv::norm(truth.occluders_px[0][0] - camera.project(corner_mm)), 1e-9);
    if (seen) {
      ++reported;
      EXPECT_LT(cv::norm(*seen - m.centre_px), 0.5) << "covered frame " << i;
    }
    if (i > 0) continue;
    // The marker's box with its one-cell quiet zone, 3 px in from every edge and from the centre line.
    const double cell_px = (m.corners_px[1].x - m.corners_px[0].x) / 6;
    const int y0 = cvCeil(m.corners_px[0].y - cell_px) + 3, y1 = cvFloor(m.corners_px[2].y + cell_px) - 3;
    const int left0 = cvCeil(m.corners_px[0].x - cell_px) + 3, left1 = cvFloor(m.centre_px.x) - 3;
    const int right0 = cvCeil(m.centre_px.x) + 3, right1 = cvFloor(m.corners_px[1].x + cell_px) - 3;
    const BoxStats covered = boxStats(image, right0, y0, right1, y1);
    const BoxStats before = boxStats(open_image, right0, y0, right1, y1);
    EXPECT_NEAR(covered.mean, 40, 3);  // the member's grey, noise 2.5
    EXPECT_GT(covered.min, 28);        // no ink (20) ...
    EXPECT_LT(covered.max, 52);        // ... and no paper (235) left
    EXPECT_GT(before.max, 150);        // where the uncovered marker showed paper
    cv::Mat diff;
    cv::absdiff(image(cv::Rect(left0, y0, left1 - left0 + 1, y1 - y0 + 1)),
                open_image(cv::Rect(left0, y0, left1 - left0 + 1, y1 - y0 + 1)), diff);
    EXPECT_LT(cv::mean(diff)[0], 5) << "the uncovered half is the marker as before (noise only)";
  }
  std::printf("half-covered marker: reported in %d of 10 frames\n", reported);

  specimen->covered = false;
  int found_again = 0;
  for (int i = 0; i < 8; ++i) {
    cv::Mat image;
    drivers::SimCameraTruth truth;
    auto seen = grab(&image, &truth);
    EXPECT_DOUBLE_EQ(truth.markers.at(0).visible_fraction, 1.0);
    if (seen) {
      ++found_again;
      EXPECT_LT(cv::norm(*seen - truth.markers[0].centre_px), 0.5);
    }
  }
  EXPECT_GE(found_again, 4) << "uncovered again, the marker is found within a full-search interval";
}

TEST(SimCamera, InjectedDropsAreTimeouts) {
  sim::SimClock clock;
  sim::World world(clock, {});
  drivers::SimCameraConfig cfg;
  cfg.width = 160, cfg.height = 120;
  cfg.drop_probability = 0.5;
  drivers::SimCamera cam("cam", cfg, world);
  cam.open();
  int drops = 0;
  for (int i = 0; i < 40; ++i) {
    auto f = cam.grab();
    if (!f.ok()) {
      EXPECT_EQ(f.error().code, drivers::Errc::kTimeout);
      ++drops;
    }
  }
  EXPECT_GT(drops, 5);
  EXPECT_LT(drops, 35);
}

// Simulated time has one owner, the caller (sim/clock.h): grabs never move a simulated clock, however close
// together, and each frame is exposed at the present, the carried marker where the carriage is then. (Issue
// 12: the camera's own frame pacing moved the clock under the run's sampler.)
TEST(SimCamera, NeverAdvancesASimulatedClock) {
  sim::SimClock clock;
  sim::World world(clock, {.frame_compliance_mm_per_n = 0, .seed = 3});
  drivers::SimCameraConfig cfg;
  cfg.width = 320, cfg.height = 240;
  cfg.fps = 15;
  cfg.markers = {{0, -20, 0, true}};
  drivers::SimCamera cam("cam", cfg, world);
  clock.advance(2.0);
  cam.open();
  world.commandMove(30, 10, 1000, clock.now_s());
  for (int i = 0; i < 4; ++i) {
    const double before_s = clock.now_s();
    auto f = cam.grab();
    ASSERT_TRUE(f.ok()) << f.error().describe();
    EXPECT_EQ(clock.now_s(), before_s) << "grab " << i;
    EXPECT_EQ(f.value().t.mono_s, before_s);
    EXPECT_EQ(f.value().index, i);
    const auto truth = cam.lastTruth();
    EXPECT_EQ(truth.t_s, before_s);
    ASSERT_EQ(truth.plane_mm.size(), 1u);
    EXPECT_NEAR(truth.plane_mm[0].x, world.kinematicsAt(before_s).position_mm - 20, 1e-12);
    clock.advance(i % 2 ? 0.2 : 0.001);  // shorter and longer than the frame interval
  }
}

// On a real clock the sim camera is paced like a camera: frame i no earlier than i frame intervals after
// open.
TEST(SimCamera, PacesGrabsOnARealClock) {
  sim::RealClock clock;
  sim::World world(clock, {});
  drivers::SimCameraConfig cfg;
  cfg.width = 160, cfg.height = 120;
  cfg.fps = 40;
  drivers::SimCamera cam("cam", cfg, world);
  const double opened_s = clock.now_s();
  cam.open();
  for (int i = 0; i < 4; ++i) {
    auto f = cam.grab();
    ASSERT_TRUE(f.ok()) << f.error().describe();
    EXPECT_GE(f.value().t.mono_s, opened_s + i / cfg.fps) << "grab " << i;
  }
}

// A stream source runs the reader thread that keeps only the newest frame: indices increase (gaps are dropped
// frames), and the end of the stream is an I/O error, not a hang.
TEST(VideoCamera, StreamSourceKeepsNewestFrameAndReportsTheEnd) {
  sourceFrames();
  sim::RealClock clock;
  std::string url = "file://" + (tempDir() / "clip.avi").string();
  ASSERT_EQ(drivers::classifyVideoSource(url), drivers::VideoSourceKind::kStream);
  drivers::VideoCamera cam("cam", {.source = url, .exposure = std::nullopt, .timeout_s = 2.0}, clock);
  cam.open();
  long long last = -1;
  int got = 0;
  for (int i = 0; i < 40; ++i) {
    auto f = cam.grab();
    if (!f.ok()) {
      EXPECT_EQ(f.error().code, drivers::Errc::kIo) << f.error().describe();
      break;
    }
    EXPECT_GT(f.value().index, last);
    last = f.value().index;
    ++got;
  }
  EXPECT_GE(got, 1);
  EXPECT_LE(last, 11);
  cam.close();
}
