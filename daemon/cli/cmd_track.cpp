// `metabench track`: marker tracks from a recorded video; `metabench track-calibrate`: a ChArUco calibration.
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "analysis/tracking/calibration.h"
#include "analysis/tracking/track_output.h"
#include "analysis/tracking/tracker.h"
#include "config/bench_config.h"
#include "daemon/bench.h"
#include "daemon/cli/commands.h"
#include "daemon/sim_plane.h"
#include "drivers/camera/sim_camera.h"
#include "drivers/camera/video_camera.h"
#include "sim/clock.h"

namespace metabench::cli {

namespace {

namespace at = analysis::tracking;

// Exit codes as every command (README "Command line"): 2 bad input (file, dictionary, calibration), 1 failed
// (no markers found, or the recording ended early: partial output).
constexpr int kExitBadInput = 2;
constexpr int kExitNothingFound = 1;
constexpr int kExitIncomplete = 1;

// OpenCV's and GStreamer's own diagnostics ("[ WARN:0@...] global cap_gstreamer.cpp ...") are not for the
// user: every problem is reported by this command in its own words. A user's GST_DEBUG still wins.
void quietVideoBackends() {
  cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
  ::setenv("OPENCV_LOG_LEVEL", "SILENT", 0);
  ::setenv("OPENCV_FFMPEG_LOGLEVEL", "-8", 0);  // AV_LOG_QUIET
  ::setenv("GST_DEBUG", "0", 0);
}

struct TrackArgs {
  std::string video;
  std::string dictionary = "4x4_50";
  std::string calibration;
  double marker_size_mm = 0;
  std::string output;
  std::string overlay;
  std::vector<int> ids;
  int full_search_interval = 15;
};

bool isVideoPath(const std::string& p) {
  std::string ext = std::filesystem::path(p).extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".avi" || ext == ".mp4" || ext == ".mkv" || ext == ".mov";
}

int runTrack(const TrackArgs& a, Context& ctx) {
  quietVideoBackends();
  auto fail = [&](int code, const std::string& msg) {
    std::cerr << "metabench track: " << msg << "\n";
    if (ctx.json) std::cout << nlohmann::json{{"ok", false}, {"error", msg}}.dump() << "\n";
    return code;
  };
  at::TrackerSettings ts;
  ts.dictionary = a.dictionary;
  ts.expected_ids = std::set<int>(a.ids.begin(), a.ids.end());
  ts.full_search_interval = a.full_search_interval;
  std::optional<at::MarkerTracker> tracker;
  try {
    tracker.emplace(ts);
  } catch (const std::invalid_argument& e) {
    return fail(kExitBadInput, e.what());
  }
  std::optional<at::CameraCalibration> cal;
  if (!a.calibration.empty()) {
    try {
      cal = at::loadCalibration(a.calibration);
    } catch (const std::exception& e) {
      return fail(kExitBadInput, e.what());
    }
  }
  sim::RealClock clock;
  drivers::VideoCameraConfig vc;
  vc.source = a.video;
  vc.grey = true;
  drivers::VideoCamera camera("track", vc, clock);
  try {
    camera.open();
  } catch (const std::exception& e) {
    return fail(kExitBadInput, e.what());
  }

  std::vector<at::TrackRow> rows;
  std::vector<std::string> warnings;
  long long frames = 0;
  bool complete = true;
  std::string stop_reason;
  cv::Mat last_frame;
  cv::VideoWriter overlay_video;
  const bool overlay_is_video = !a.overlay.empty() && isVideoPath(a.overlay);
  auto started = std::chrono::steady_clock::now();
  for (;;) {
    auto got = camera.grab();
    if (!got) {
      if (got.error().detail != "end of stream") complete = false, stop_reason = got.error().describe();
      break;
    }
    drivers::Frame& f = got.value();
    if (frames == 0 && cal && cal->image_size != f.image.size()) {
      return fail(kExitBadInput, "calibration '" + a.calibration + "' is for " +
                                     std::to_string(cal->image_size.width) + "x" +
                                     std::to_string(cal->image_size.height) + " images, the video is " +
                                     std::to_string(f.image.cols) + "x" + std::to_string(f.image.rows));
    }
    at::FrameObservations obs;
    try {
      obs = tracker->process(f.image, frames, f.t.mono_s);
    } catch (const std::exception& e) {
      complete = false;
      stop_reason = e.what();
      break;
    }
    for (auto& w : obs.warnings) warnings.push_back(w);
    for (auto& m : obs.markers) rows.push_back(at::TrackRow{frames, f.t.mono_s, m, std::nullopt});
    if (overlay_is_video) {
      if (!overlay_video.isOpened()) {
        int fourcc = std::filesystem::path(a.overlay).extension() == ".mp4"
                         ? cv::VideoWriter::fourcc('m', 'p', '4', 'v')
                         : cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
        double fps = camera.frameRateHz() > 0 ? camera.frameRateHz() : 30;
        if (!overlay_video.open(a.overlay, cv::CAP_FFMPEG, fourcc, fps, f.image.size(), true))
          return fail(kExitBadInput, "cannot write overlay video '" + a.overlay + "'");
      }
      overlay_video.write(at::drawOverlay(f.image, rows, frames));
    }
    last_frame = f.image;
    ++frames;
  }
  camera.close();
  double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();

  if (frames == 0) {
    return fail(complete ? kExitNothingFound : kExitBadInput,
                "no frames could be read from '" + a.video + "'" +
                    (complete ? " (empty video)" : ": " + stop_reason));
  }
  for (size_t i = 0; i < warnings.size() && i < 10; ++i)
    std::cerr << "metabench track: warning: " << warnings[i] << "\n";
  if (warnings.size() > 10) std::cerr << "metabench track: " << warnings.size() - 10 << " more warnings\n";
  if (rows.empty()) {
    return fail(kExitNothingFound, "no markers of dictionary " + tracker->dictionary().name() + " found in " +
                                       std::to_string(frames) + " frames of '" + a.video +
                                       "' (wrong --dictionary, or markers too small or out of focus?)");
  }
  std::optional<double> size_mm;
  if (a.marker_size_mm > 0) size_mm = a.marker_size_mm;
  at::PlaneScale scale = at::convertToMm(rows, cal, size_mm);

  // Written to a temporary name and renamed: a reader never sees a half-written file under the final name; an
  // incomplete run is kept under "<output>.partial" so it cannot be mistaken for the whole recording.
  std::string final_path = complete ? a.output : a.output + ".partial";
  std::string tmp = final_path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) return fail(kExitBadInput, "cannot write '" + tmp + "'");
    at::writeTracksCsv(rows, out);
    out.flush();
    if (!out) return fail(kExitBadInput, "write error on '" + tmp + "'");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, final_path, ec);
  if (ec) return fail(kExitBadInput, "cannot rename '" + tmp + "' to '" + final_path + "': " + ec.message());

  if (!a.overlay.empty() && !overlay_is_video) {
    if (!cv::imwrite(a.overlay, at::drawOverlay(last_frame, rows, frames - 1)))
      std::cerr << "metabench track: warning: cannot write overlay '" << a.overlay << "'\n";
  }

  std::map<int, long> per_id;
  for (const auto& r : rows) ++per_id[r.obs.id];
  if (ctx.json) {
    nlohmann::json j{{"ok", complete},       {"output", final_path},  {"frames", frames},
                     {"rows", rows.size()},  {"scale", scale.method}, {"mm_per_px", scale.mm_per_px},
                     {"complete", complete}, {"warnings", warnings},  {"seconds", seconds}};
    for (auto& [id, n] : per_id) j["markers"][std::to_string(id)] = n;
    if (!complete) j["error"] = stop_reason;
    std::cout << j.dump() << "\n";
  } else {
    std::cout << "tracked " << per_id.size() << " markers over " << frames << " frames (" << rows.size()
              << " observations) in " << seconds << " s -> " << final_path << "\n";
    for (auto& [id, n] : per_id)
      std::cout << "  marker " << id << ": " << n << " frames (" << 100.0 * n / frames << " %)\n";
    std::cout << "  millimetres: " << scale.method;
    if (scale.method == "marker-size") std::cout << " (" << scale.mm_per_px << " mm/px)";
    std::cout << "\n";
  }
  if (!complete) {
    std::cerr << "metabench track: error: stopped after frame " << frames - 1 << ": " << stop_reason
              << "; partial tracks written to " << final_path << "\n";
    return kExitIncomplete;
  }
  return 0;
}

struct CalibrateArgs {
  std::vector<std::string> images;
  std::string plane_image;
  std::string board = "7x5";
  double square_mm = 30, marker_mm = 22;
  std::string dictionary = "4x4_50";
  std::string output;
  std::string sim_bench;          // a simulated bench's config: photograph a virtual board on its plane
  std::vector<double> centre_mm;  // where the board lies (plane mm); default: the middle of the view
};

// The simulated bench's plane: a virtual board laid on it, photographed by its sim camera
// (daemon/sim_plane.h).
int runSimCalibrate(const CalibrateArgs& a, const at::CharucoBoardSpec& spec, Context& ctx) {
  auto fail = [&](const std::string& msg) {
    std::cerr << "metabench track-calibrate: " << msg << "\n";
    return kExitBadInput;
  };
  if (!a.images.empty() || !a.plane_image.empty())
    return fail("--sim-bench photographs its own board: give no images and no --plane");
  config::BenchConfig cfg;
  try {
    cfg = config::loadBenchConfig(a.sim_bench);
  } catch (const std::exception& e) {
    return fail(e.what());
  }
  auto camera_spec = cfg.devices.find("camera");
  if (camera_spec == cfg.devices.end() || camera_spec->second.driver != "sim-camera")
    return fail(a.sim_bench + ": --sim-bench needs a [devices.camera] with driver \"sim-camera\"");
  // Only simulated devices are opened: a real gauge or stage is never touched by a calibration.
  for (const auto& [role, device] : cfg.devices) {
    if (device.driver.rfind("sim-", 0) != 0)
      return fail(a.sim_bench + ": device '" + role + "' is a real instrument (" + device.driver +
                  "); --sim-bench works on a simulated bench only");
  }
  try {
    std::ifstream in(a.sim_bench);
    std::stringstream text;
    text << in.rdbuf();
    daemon::Bench bench(cfg, text.str());
    auto* camera = dynamic_cast<drivers::SimCamera*>(bench.camera());
    if (!camera || !bench.world()) return fail(a.sim_bench + ": the bench has no simulated camera and world");
    cv::Point2d centre(camera->config().view_x_mm, camera->config().view_y_mm);
    if (a.centre_mm.size() == 2) centre = {a.centre_mm[0], a.centre_mm[1]};
    at::CameraCalibration cal = daemon::simBoardCalibration(*camera, *bench.world(), spec, centre);
    at::saveCalibration(cal, a.output);
    if (ctx.json) {
      std::cout << nlohmann::json{{"ok", true},
                                  {"output", a.output},
                                  {"views", 0},
                                  {"plane", true},
                                  {"board_centre_mm", {centre.x, centre.y}}}
                       .dump()
                << "\n";
    } else {
      std::cout << "plane homography from a " << spec.squares_x << "x" << spec.squares_y << " board of "
                << spec.square_mm << " mm squares at (" << centre.x << ", " << centre.y
                << ") mm on the simulated bench's plane -> " << a.output << "\n";
    }
  } catch (const std::exception& e) {
    return fail(e.what());
  }
  return 0;
}

int runCalibrate(const CalibrateArgs& a, Context& ctx) {
  quietVideoBackends();
  auto fail = [&](const std::string& msg) {
    std::cerr << "metabench track-calibrate: " << msg << "\n";
    return kExitBadInput;
  };
  at::CharucoBoardSpec spec;
  if (std::sscanf(a.board.c_str(), "%dx%d", &spec.squares_x, &spec.squares_y) != 2)
    return fail("--board must look like 7x5 (squares across x down)");
  spec.square_mm = a.square_mm, spec.marker_mm = a.marker_mm, spec.dictionary = a.dictionary;
  if (!a.sim_bench.empty()) return runSimCalibrate(a, spec, ctx);
  if (a.images.empty()) return fail("give board images from different angles (or --sim-bench CONFIG)");
  std::vector<cv::Mat> imgs;
  for (const auto& p : a.images) {
    cv::Mat m = cv::imread(p, cv::IMREAD_GRAYSCALE);
    if (m.empty()) return fail("cannot read image '" + p + "'");
    imgs.push_back(m);
  }
  try {
    at::CameraCalibration cal = at::calibrateCharuco(imgs, spec);
    if (!a.plane_image.empty()) {
      cv::Mat m = cv::imread(a.plane_image, cv::IMREAD_GRAYSCALE);
      if (m.empty()) return fail("cannot read plane image '" + a.plane_image + "'");
      cal.plane_px_to_mm = at::planeFromCharuco(m, spec, cal);
    }
    at::saveCalibration(cal, a.output);
    if (ctx.json) {
      std::cout << nlohmann::json{{"ok", true},
                                  {"output", a.output},
                                  {"views", cal.views},
                                  {"rms_px", cal.reprojection_rms_px},
                                  {"plane", cal.plane_px_to_mm.has_value()}}
                       .dump()
                << "\n";
    } else {
      std::cout << "calibrated from " << cal.views << " views, reprojection RMS " << cal.reprojection_rms_px
                << " px -> " << a.output << "\n";
    }
  } catch (const std::exception& e) {
    return fail(e.what());
  }
  return 0;
}

}  // namespace

void registerTrackCommands(CLI::App& app, Context& ctx) {
  auto args = std::make_shared<TrackArgs>();
  auto* t =
      app.add_subcommand("track", "track ArUco markers in a recorded video and write their paths as CSV");
  t->add_option("video", args->video, "video file, image sequence (frame_%04d.png) or stream URL")
      ->required();
  t->add_option("--dictionary", args->dictionary,
                "ArUco dictionary, e.g. 4x4_50 (default), 5x5_100, apriltag_36h11");
  t->add_option("--calibration", args->calibration, "camera calibration file from track-calibrate");
  t->add_option("--marker-size-mm", args->marker_size_mm,
                "black-square side of the printed markers (mm scale)")
      ->check(CLI::PositiveNumber);
  t->add_option("-o,--output", args->output, "tracks CSV to write")->required();
  t->add_option("--overlay", args->overlay,
                "picture (.png/.jpg) or video (.avi/.mp4) of the tracked markers");
  t->add_option("--ids", args->ids, "accept only these marker ids")->delimiter(',');
  t->add_option("--full-search-interval", args->full_search_interval, "frames between full-frame detections")
      ->check(CLI::Range(1, 100000));
  t->callback([args, &ctx] { ctx.exit_code = runTrack(*args, ctx); });

  auto cargs = std::make_shared<CalibrateArgs>();
  auto* c = app.add_subcommand("track-calibrate", "calibrate the camera from images of a ChArUco board");
  c->add_option("images", cargs->images, "board images from different angles");
  c->add_option("--board", cargs->board,
                "squares across x down (default 7x5; odd rows avoid a 4.6 layout change)");
  c->add_option("--square-mm", cargs->square_mm, "chessboard square side")->check(CLI::PositiveNumber);
  c->add_option("--marker-mm", cargs->marker_mm, "marker side inside a square")->check(CLI::PositiveNumber);
  c->add_option("--dictionary", cargs->dictionary, "the board's marker dictionary");
  c->add_option("--plane", cargs->plane_image, "an image of the board lying on the specimen plane (for mm)");
  c->add_option("-o,--output", cargs->output, "calibration file to write (.yml or .json)")->required();
  c->add_option("--sim-bench", cargs->sim_bench,
                "a simulated bench's config: lay a virtual board on its plane and photograph it with its sim "
                "camera (plane homography; no images)");
  c->add_option("--at", cargs->centre_mm, "with --sim-bench: the board's centre X,Y on the plane (mm)")
      ->delimiter(',')
      ->expected(2);
  c->callback([cargs, &ctx] { ctx.exit_code = runCalibrate(*cargs, ctx); });
}

}  // namespace metabench::cli
