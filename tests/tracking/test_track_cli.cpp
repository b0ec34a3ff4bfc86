// `metabench track` end to end: the CSV interface (header, frame numbers from 0, OpenCV pixel convention) on
// an MJPG AVI the test writes itself, millimetres, JSON, overlay, and every kind of bad input with its exit
// code.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "analysis/tracking/aruco_backend.h"
#include "analysis/tracking/calibration.h"
#include "drivers/camera/sim_camera.h"
#include "sim/camera/marker_sequence.h"
#include "sim/clock.h"
#include "sim/world.h"
#include "tests/tracking/marker_fixtures.h"

using namespace metabench;
namespace at = analysis::tracking;
namespace fs = std::filesystem;

namespace {

fs::path dir() {
  static fs::path d = [] {
    fs::path p = fs::temp_directory_path() / ("metabench_track_cli_" + std::to_string(::getpid()));
    fs::create_directories(p);
    return p;
  }();
  return d;
}

struct CliRun {
  int rc;
  std::string out, err;
};

CliRun run(const std::string& args) {
  std::string err_file = (dir() / "stderr.txt").string();
  std::string cmd = std::string(METABENCH_CLI) + " " + args + " 2>" + err_file;
  CliRun r;
  FILE* p = popen(cmd.c_str(), "r");
  char buf[4096];
  while (size_t n = fread(buf, 1, sizeof buf, p)) r.out.append(buf, n);
  int status = pclose(p);
  r.rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream e(err_file);
  r.err.assign(std::istreambuf_iterator<char>(e), {});
  return r;
}

void writeAvi(const fs::path& path, const std::vector<cv::Mat>& frames) {
  cv::VideoWriter w(path.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25,
                    frames.front().size(), true);
  ASSERT_TRUE(w.isOpened());
  for (const auto& f : frames) {
    cv::Mat bgr;
    cv::cvtColor(f, bgr, cv::COLOR_GRAY2BGR);
    w.write(bgr);
  }
}

struct Clip {
  fs::path path;
  std::vector<std::vector<sim::MarkerTruth>> truth;
};

const Clip& clip() {
  static Clip c = [] {
    Clip c;
    c.path = dir() / "clip.avi";
    auto dict = at::MarkerDictionary::byName("4x4_50");
    sim::MarkerSequenceSpec spec;
    spec.size = {640, 360};
    spec.ids = {0, 1, 2, 3};
    spec.sides_px = {44};
    spec.frames = 20;
    spec.motion_px = 20;
    spec.occlusion = false;
    std::vector<cv::Mat> frames;
    for (int i = 0; i < spec.frames; ++i) {
      auto f = sim::renderSequenceFrame(
          spec, [&](int id) { return dict.pattern(id); }, i);
      frames.push_back(f.image);
      c.truth.push_back(f.truth);
    }
    writeAvi(c.path, frames);
    return c;
  }();
  return c;
}

std::vector<std::map<std::string, std::string>> readCsv(const fs::path& p, std::vector<std::string>* header) {
  std::ifstream in(p);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> cols;
  std::stringstream hs(line);
  for (std::string c; std::getline(hs, c, ',');) cols.push_back(c);
  if (header) *header = cols;
  std::vector<std::map<std::string, std::string>> rows;
  while (std::getline(in, line)) {
    std::map<std::string, std::string> row;
    std::stringstream ls(line);
    std::string v;
    for (size_t i = 0; i < cols.size(); ++i) {
      if (!std::getline(ls, v, ',')) v.clear();
      row[cols[i]] = v;
    }
    rows.push_back(row);
  }
  return rows;
}

}  // namespace

TEST(TrackCli, WritesTheCsvInterfaceWithOpenCvPixelConvention) {
  const Clip& c = clip();
  fs::path out = dir() / "tracks.csv";
  CliRun r = run("track " + c.path.string() + " --dictionary 4x4_50 -o " + out.string());
  ASSERT_EQ(r.rc, 0) << r.err;
  std::vector<std::string> header;
  auto rows = readCsv(out, &header);
  ASSERT_GE(header.size(), 4u);
  EXPECT_EQ(header[0], "frame");
  EXPECT_NE(std::find(header.begin(), header.end(), "marker_id"), header.end());
  EXPECT_NE(std::find(header.begin(), header.end(), "x_px"), header.end());
  EXPECT_NE(std::find(header.begin(), header.end(), "y_px"), header.end());
  ASSERT_EQ(rows.size(), 20u * 4u);  // every marker in every frame
  double worst = 0;
  long min_frame = 1 << 30, max_frame = -1;
  for (const auto& row : rows) {
    long frame = std::stol(row.at("frame"));
    int id = std::stoi(row.at("marker_id"));
    min_frame = std::min(min_frame, frame), max_frame = std::max(max_frame, frame);
    for (const auto& t : c.truth[frame]) {
      if (t.id != id) continue;
      cv::Point2d p(std::stod(row.at("x_px")), std::stod(row.at("y_px")));
      worst = std::max(worst, cv::norm(p - t.centre_px));
    }
    EXPECT_TRUE(row.at("x_mm").empty());  // no scale given
  }
  EXPECT_EQ(min_frame, 0);
  EXPECT_EQ(max_frame, 19);
  EXPECT_LT(worst, 0.15);  // a half-pixel convention slip would be ~0.7 px here
}

TEST(TrackCli, MillimetresJsonAndOverlay) {
  const Clip& c = clip();
  fs::path out = dir() / "mm.csv", png = dir() / "overlay.png";
  CliRun r = run("--json track " + c.path.string() + " --marker-size-mm 11 --overlay " + png.string() +
                 " -o " + out.string());
  ASSERT_EQ(r.rc, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["frames"], 20);
  EXPECT_EQ(j["scale"], "marker-size");
  EXPECT_TRUE(j["complete"].get<bool>());
  double mm_per_px = j["mm_per_px"];
  EXPECT_NEAR(mm_per_px, 11.0 / 44, 0.02 * 11.0 / 44);  // sides vary a little with the perspective
  for (const auto& row : readCsv(out, nullptr))
    EXPECT_NEAR(std::stod(row.at("x_mm")), std::stod(row.at("x_px")) * mm_per_px, 1e-3);
  cv::Mat img = cv::imread(png.string());
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(img.size(), cv::Size(640, 360));

  fs::path avi = dir() / "overlay.avi";
  CliRun v =
      run("track " + c.path.string() + " --overlay " + avi.string() + " -o " + (dir() / "v.csv").string());
  ASSERT_EQ(v.rc, 0) << v.err;
  cv::VideoCapture cap(avi.string());
  ASSERT_TRUE(cap.isOpened());
  int frames = 0;
  for (cv::Mat f; cap.read(f);) ++frames;
  EXPECT_EQ(frames, 20);
}

TEST(TrackCli, BadInputIsNamedAndNothingIsPassedOffAsComplete) {
  const Clip& c = clip();
  fs::path out = dir() / "bad.csv";
  CliRun missing = run("track " + (dir() / "nope.avi").string() + " -o " + out.string());
  EXPECT_EQ(missing.rc, 2);
  EXPECT_NE(missing.err.find("nope.avi"), std::string::npos) << missing.err;

  CliRun dict = run("track " + c.path.string() + " --dictionary 3x3_9 -o " + out.string());
  EXPECT_EQ(dict.rc, 2);
  EXPECT_NE(dict.err.find("unknown marker dictionary '3x3_9'"), std::string::npos) << dict.err;

  std::ofstream(dir() / "corrupt.yml")
      << "%YAML:1.0\n---\nformat: metabench-camera-calibration-1\ncamera_matrix: 7\n";
  CliRun cal = run("track " + c.path.string() + " --calibration " + (dir() / "corrupt.yml").string() +
                   " -o " + out.string());
  EXPECT_EQ(cal.rc, 2);
  EXPECT_NE(cal.err.find("corrupt.yml"), std::string::npos) << cal.err;
  CliRun nocal = run("track " + c.path.string() + " --calibration " + (dir() / "absent.yml").string() +
                     " -o " + out.string());
  EXPECT_EQ(nocal.rc, 2);

  std::ofstream(dir() / "junk.avi") << "not a video at all";
  CliRun junk = run("track " + (dir() / "junk.avi").string() + " -o " + out.string());
  EXPECT_EQ(junk.rc, 2);
  EXPECT_NE(junk.err.find("junk.avi"), std::string::npos) << junk.err;
  // Only the command's own words reach the user: no OpenCV / GStreamer / FFmpeg diagnostics.
  for (const CliRun* r : {&missing, &junk}) {
    for (const char* noise : {"WARN", "GStreamer", "global ", "[ERROR", "ffmpeg", "gst_"}) {
      EXPECT_EQ(r->err.find(noise), std::string::npos) << noise << " in: " << r->err;
    }
  }

  // A video without markers: an error, and no CSV that looks like a result.
  writeAvi(dir() / "blank.avi", std::vector<cv::Mat>(5, cv::Mat(240, 320, CV_8UC1, cv::Scalar(128))));
  CliRun blank = run("track " + (dir() / "blank.avi").string() + " -o " + out.string());
  EXPECT_EQ(blank.rc, 1);  // failed, not "daemon unreachable" (3)
  EXPECT_NE(blank.err.find("no markers"), std::string::npos) << blank.err;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(run("track " + c.path.string() + " --dictionary 5x5_50 -o " + out.string()).rc, 1);
  EXPECT_FALSE(fs::exists(out));
}

TEST(TrackCli, DuplicateIdsAreWarnedAbout) {
  auto dict = at::MarkerDictionary::byName("4x4_50");
  cv::Mat img = sim::renderPatterns({480, 320},
                                    {trackingtest::arucoAt(dict, 2, {120, 150}, 48, 0),
                                     trackingtest::arucoAt(dict, 2, {360, 150}, 48, 0.2),
                                     trackingtest::arucoAt(dict, 5, {240, 250}, 40, 0)},
                                    {})
                    .image;
  writeAvi(dir() / "dup.avi", std::vector<cv::Mat>(3, img));
  fs::path out = dir() / "dup.csv";
  CliRun r = run("track " + (dir() / "dup.avi").string() + " -o " + out.string());
  EXPECT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("duplicate marker id 2"), std::string::npos) << r.err;
  // The unique marker is still tracked in each of the three frames; the duplicated id is left out.
  const auto rows = readCsv(out, nullptr);
  EXPECT_EQ(rows.size(), 3u);
  for (const auto& row : rows) EXPECT_EQ(row.at("marker_id"), "5");
}

// A recording cut off mid-file: the rows read so far go to "<output>.partial" with exit code 1, never to the
// requested name.
TEST(TrackCli, TruncatedVideoGivesPartialOutputOnly) {
  const Clip& c = clip();
  std::ifstream in(c.path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  fs::path cut = dir() / "cut.avi";
  std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  fs::path out = dir() / "cut.csv";
  CliRun r = run("track " + cut.string() + " -o " + out.string());
  EXPECT_EQ(r.rc, 1) << r.err;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_TRUE(fs::exists(out.string() + ".partial"));
  EXPECT_NE(r.err.find("partial"), std::string::npos) << r.err;
  auto rows = readCsv(out.string() + ".partial", nullptr);
  EXPECT_GT(rows.size(), 0u);
  EXPECT_LT(rows.size(), 20u * 4u);
}

// `track-calibrate` on rendered board views writes a calibration file; `track` refuses it for a video of
// another size; a bad board spec and images without a board are refused by name.
TEST(TrackCli, CalibrateWritesAFileAndTrackChecksItsImageSize) {
  at::CharucoBoardSpec spec;  // 7 x 5, 30 / 22 mm, 4x4_50
  cv::Mat board = at::drawCharucoBoard(spec, 40);
  std::string images;
  const double tilt[][2] = {{0, 0}, {40, 0}, {-40, 10}, {0, 40}, {10, -40}, {30, 30}};
  for (int k = 0; k < 6; ++k) {
    sim::PlanarPattern p;
    p.cells = board;
    p.quiet_zone_cells = 20;
    double x0 = 150, y0 = 100, w = 340, h = 243, a = tilt[k][0], b = tilt[k][1];
    p.corners_px = {cv::Point2d(x0 + a, y0 + b), cv::Point2d(x0 + w - a, y0 - b),
                    cv::Point2d(x0 + w + a, y0 + h + b), cv::Point2d(x0 - a, y0 + h - b)};
    auto f = sim::renderPatterns({640, 480}, {p}, {});
    fs::path png = dir() / ("board" + std::to_string(k) + ".png");
    cv::imwrite(png.string(), f.image);
    images += " " + png.string();
  }
  fs::path cal = dir() / "cam.yml";
  CliRun r =
      run("track-calibrate" + images + " --plane " + (dir() / "board0.png").string() + " -o " + cal.string());
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_TRUE(fs::exists(cal));
  EXPECT_NE(r.out.find("calibrated from 6 views"), std::string::npos) << r.out;
  CliRun other = run("track " + clip().path.string() + " --calibration " + cal.string() + " -o " +
                     (dir() / "o.csv").string());
  EXPECT_EQ(other.rc, 2);
  EXPECT_NE(other.err.find("is for 640x480 images, the video is 640x360"), std::string::npos) << other.err;

  CliRun bad = run("track-calibrate" + images + " --board 7by5 -o " + cal.string());
  EXPECT_EQ(bad.rc, 2);
  EXPECT_NE(bad.err.find("--board"), std::string::npos) << bad.err;
  CliRun none = run("track-calibrate " + (dir() / "board0.png").string() + " --dictionary 5x5_50 -o " +
                    (dir() / "x.yml").string());
  EXPECT_EQ(none.rc, 2);
  EXPECT_NE(none.err.find("found in 0 of 1"), std::string::npos) << none.err;
}

// The simulated bench's plane calibration: a virtual board photographed by the configured sim camera gives
// the homography a lab's board photo would, and only a bench of simulated devices is opened for it.
TEST(TrackCli, SimBenchPlaneCalibrationMapsPixelsToPlaneMillimetres) {
  std::ifstream base("config/bench.sim.toml");
  std::stringstream text;
  text << base.rdbuf();
  const fs::path config = dir() / "bench.camera.toml";
  std::ofstream(config) << text.str()
                        << "\n[devices.camera]\ndriver = \"sim-camera\"\nnoise_sigma = 2\ntilt_deg = 12\n"
                           "view_x_mm = -30\nview_y_mm = 30\n";
  const fs::path cal = dir() / "sim-plane.yml";
  CliRun r =
      run("--json track-calibrate --sim-bench " + config.string() +
          " --board 9x5 --square-mm 16 --marker-mm 12 --dictionary 5x5_50 --at -30,10 -o " + cal.string());
  ASSERT_EQ(r.rc, 0) << r.err;
  auto reply = nlohmann::json::parse(r.out);
  EXPECT_EQ(reply["plane"], true);
  EXPECT_EQ(reply["board_centre_mm"], nlohmann::json::array({-30.0, 10.0}));
  const at::CameraCalibration c = at::loadCalibration(cal.string());
  ASSERT_TRUE(c.plane_px_to_mm.has_value());
  // The same camera's exact projection: every plane point over the board comes back within 0.05 mm.
  sim::SimClock clock;
  sim::World world(clock, {});
  drivers::SimCameraConfig cfg;
  cfg.tilt_deg = 12;
  cfg.view_x_mm = -30;
  cfg.view_y_mm = 30;
  drivers::SimCamera camera("camera", cfg, world);
  double worst = 0;
  for (double x = -90; x <= 30; x += 10) {
    for (double y = -20; y <= 40; y += 10) {
      const cv::Point2d mm = at::applyHomography(*c.plane_px_to_mm, camera.project({x, y}));
      worst = std::max(worst, std::hypot(mm.x - x, mm.y - y));
    }
  }
  EXPECT_LT(worst, 0.05);

  // Refused: a board out of view, a bench without a sim camera, a bench with a real instrument, images.
  CliRun away = run("track-calibrate --sim-bench " + config.string() + " --at 5000,0 -o " + cal.string());
  EXPECT_EQ(away.rc, 2);
  EXPECT_NE(away.err.find("corners"), std::string::npos) << away.err;
  CliRun nocam = run("track-calibrate --sim-bench config/bench.sim.toml -o " + cal.string());
  EXPECT_EQ(nocam.rc, 2);
  EXPECT_NE(nocam.err.find("needs a [devices.camera] with driver \"sim-camera\""), std::string::npos)
      << nocam.err;
  std::string real = text.str() + "\n[devices.camera]\ndriver = \"sim-camera\"\n";
  const std::string from = "driver = \"sim-gauge\"";
  real.replace(real.find(from), from.size(), "driver = \"mark10\"\nport = \"/dev/ttyUSB9\"");
  const fs::path real_config = dir() / "bench.real.toml";
  std::ofstream(real_config) << real;
  CliRun hardware = run("track-calibrate --sim-bench " + real_config.string() + " -o " + cal.string());
  EXPECT_EQ(hardware.rc, 2);
  EXPECT_NE(hardware.err.find("device 'gauge' is a real instrument"), std::string::npos) << hardware.err;
  CliRun images = run("track-calibrate " + (dir() / "board0.png").string() + " --sim-bench " +
                      config.string() + " -o " + cal.string());
  EXPECT_EQ(images.rc, 2);
}
