// Accuracy and speed of marker tracking against OpenCV's ArUco refinement modes on synthetic ground-truth
// sequences (rendered, optionally MJPG-compressed through cv::VideoWriter). Single thread, all methods timed
// interleaved frame by frame in the same process, so machine drift hits them alike.
//
//   tracking_bench [--frames N] [--scenario baseline|sizes|noisy|lossless|bench-mm|all] [--keep DIR]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "analysis/tracking/aruco_backend.h"
#include "analysis/tracking/calibration.h"
#include "analysis/tracking/edge_refine.h"
#include "analysis/tracking/tracker.h"
#include "config/section.h"
#include "drivers/camera/sim_camera.h"
#include "drivers/linear_stage.h"
#include "drivers/registry.h"
#include "sim/camera/marker_sequence.h"
#include "sim/world.h"
#include "tests/fixtures/charuco_plane.h"
#include "tests/fixtures/scratch_dir.h"

using namespace metabench;
namespace at = metabench::analysis::tracking;

namespace {

constexpr double kWrongPx = 1.5;  // a report this far from the truth is at a wrong place

struct Scenario {
  std::string name;
  sim::MarkerSequenceSpec spec;
  bool mjpg = true;
};

struct Stats {
  std::vector<double> err;  // fully visible markers that were reported
  std::map<int, std::vector<double>> err_by_side;
  std::map<int, std::pair<int, int>> det_by_side;  // reported, expected
  long expected = 0, reported = 0, wrong = 0;
  long occl_frames = 0, occl_reported = 0, occl_wrong = 0;
  double occl_max = 0;
  std::vector<double> ms;
};

double rms(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x * x;
  return v.empty() ? 0 : std::sqrt(s / v.size());
}
double pct(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

std::vector<cv::Mat> makeFrames(const Scenario& sc, const at::MarkerDictionary& dict,
                                std::vector<std::vector<sim::MarkerTruth>>& truth, const std::string& dir) {
  std::vector<cv::Mat> frames;
  auto patterns = [&](int id) { return dict.pattern(id); };
  std::string path = dir + "/" + sc.name + ".avi";
  cv::VideoWriter writer;
  if (sc.mjpg) {
    writer.open(path, cv::CAP_FFMPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30, sc.spec.size, false);
    if (!writer.isOpened()) throw std::runtime_error("cannot write " + path);
  }
  for (int i = 0; i < sc.spec.frames; ++i) {
    sim::RenderedFrame f = sim::renderSequenceFrame(sc.spec, patterns, i);
    truth.push_back(f.truth);
    if (sc.mjpg)
      writer.write(f.image);
    else
      frames.push_back(f.image);
  }
  if (sc.mjpg) {
    writer.release();
    cv::VideoCapture cap(path);
    cv::Mat bgr, grey;
    while (cap.read(bgr)) {
      if (bgr.channels() == 3)
        cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
      else
        grey = bgr;
      frames.push_back(grey.clone());
    }
    if (frames.size() != truth.size()) throw std::runtime_error("decoded frame count differs from written");
  }
  return frames;
}

bool g_verbose = false;

void score(Stats& st, const std::vector<sim::MarkerTruth>& truth, const std::map<int, cv::Point2d>& got,
           const std::map<int, int>& nominal_side, const cv::Mat& frame, long long index, bool ours) {
  for (const auto& t : truth) {
    auto it = got.find(t.id);
    int side = nominal_side.at(t.id);
    bool full = t.inside_image && t.visible_fraction >= 0.999;
    double e = it != got.end() ? cv::norm(it->second - t.centre_px) : -1;
    if (full) {
      ++st.expected;
      auto& ds = st.det_by_side[side];
      ++ds.second;
      if (e < 0 && ours && g_verbose) {
        at::RefinedMarker r = at::refineMarkerEdges(frame, t.corners_px, 6);
        std::printf("  frame %lld: marker %d missed (refined from truth: %s)\n", index, t.id,
                    r.ok ? "ok" : r.reject_reason.c_str());
      }
      if (e >= 0) {
        ++st.reported, ++ds.first;
        if (e > kWrongPx)
          ++st.wrong;
        else
          st.err.push_back(e), st.err_by_side[side].push_back(e);
      }
    } else {
      ++st.occl_frames;
      if (e >= 0) {
        ++st.occl_reported;
        st.occl_max = std::max(st.occl_max, e);
        if (e > kWrongPx) ++st.occl_wrong;
        if (ours && g_verbose && e > 0.3)
          std::printf("  frame %lld: partly hidden marker %d (%.0f %% visible) reported %.3f px off\n", index,
                      t.id, 100 * t.visible_fraction, e);
      }
    }
  }
  // Ids reported that are not in the truth at all are wrong too.
  for (const auto& [id, p] : got) {
    bool known = std::any_of(truth.begin(), truth.end(), [id = id](const auto& t) { return t.id == id; });
    if (!known) ++st.wrong;
  }
}

void runScenario(const Scenario& sc, const std::string& dir) {
  auto dict = at::MarkerDictionary::byName("4x4_50");
  std::vector<std::vector<sim::MarkerTruth>> truth;
  std::vector<cv::Mat> frames = makeFrames(sc, dict, truth, dir);

  const std::vector<at::CornerRefine> modes = {at::CornerRefine::kNone, at::CornerRefine::kSubpix,
                                               at::CornerRefine::kContour, at::CornerRefine::kAprilTag};
  std::vector<at::ArucoDetector> dets;
  for (auto m : modes) {
    at::DetectorSettings s;
    s.refine = m;
    dets.emplace_back(dict, s);
  }
  at::TrackerSettings ts;
  ts.dictionary = "4x4_50";
  at::MarkerTracker tracker(ts);
  std::vector<Stats> st(modes.size() + 1);
  std::map<int, int> nominal;
  for (size_t k = 0; k < sc.spec.ids.size(); ++k)
    nominal[sc.spec.ids[k]] = static_cast<int>(std::lround(sc.spec.sides_px[k % sc.spec.sides_px.size()]));

  using Clock = std::chrono::steady_clock;
  for (size_t i = 0; i < frames.size(); ++i) {
    for (size_t m = 0; m <= modes.size(); ++m) {
      std::map<int, cv::Point2d> got;
      auto t0 = Clock::now();
      if (m < modes.size()) {
        auto found = dets[m].detect(frames[i]);
        double dt = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        st[m].ms.push_back(dt);
        std::map<int, int> count;
        for (auto& d : found) ++count[d.id];
        for (auto& d : found) {
          std::array<cv::Point2d, 4> c = {cv::Point2d(d.corners[0]), cv::Point2d(d.corners[1]),
                                          cv::Point2d(d.corners[2]), cv::Point2d(d.corners[3])};
          got[d.id] = at::quadCentre(c);
        }
      } else {
        auto obs = tracker.process(frames[i], static_cast<long long>(i), i / 30.0);
        double dt = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        st[m].ms.push_back(dt);
        for (auto& o : obs.markers) got[o.id] = o.centre_px;
      }
      score(st[m], truth[i], got, nominal, frames[i], static_cast<long long>(i), m == modes.size());
    }
  }

  std::printf("\n== %s: %d x %d, %zu frames, %zu markers, sides", sc.name.c_str(), sc.spec.size.width,
              sc.spec.size.height, frames.size(), sc.spec.ids.size());
  for (double s : sc.spec.sides_px) std::printf(" %.0f", s);
  std::printf(" px, blur %.2f, noise %.1f, %s ==\n", sc.spec.render.blur_sigma_px, sc.spec.render.noise_sigma,
              sc.mjpg ? "MJPG" : "lossless");
  std::printf("%-18s %9s %9s %9s %9s %9s %8s %6s %14s %9s\n", "method", "ms/frame", "ms median", "detected",
              "rms px", "p95 px", "max px", "wrong", "occl rep/wrong", "occl max");
  for (size_t m = 0; m <= modes.size(); ++m) {
    const Stats& s = st[m];
    double mean = 0;
    for (double x : s.ms) mean += x / s.ms.size();
    std::string name =
        m < modes.size() ? std::string("opencv-") + at::cornerRefineName(modes[m]) : "metabench";
    std::printf("%-18s %9.2f %9.2f %8.2f%% %9.4f %9.4f %8.4f %6ld %7ld/%-6ld %9.3f\n", name.c_str(), mean,
                pct(s.ms, 0.5), 100.0 * s.reported / std::max<long>(1, s.expected), rms(s.err),
                pct(s.err, 0.95), s.err.empty() ? 0 : *std::max_element(s.err.begin(), s.err.end()), s.wrong,
                s.occl_reported, s.occl_wrong, s.occl_max);
  }
  if (st.back().err_by_side.size() > 1) {
    std::printf("by marker side (rms px / max px / detected):\n%-18s", "side px");
    for (auto& [side, v] : st.back().err_by_side) std::printf(" %22d", side);
    std::printf("\n");
    for (size_t m = 0; m <= modes.size(); ++m) {
      std::string name =
          m < modes.size() ? std::string("opencv-") + at::cornerRefineName(modes[m]) : "metabench";
      std::printf("%-18s", name.c_str());
      for (auto& [side, v] : st.back().err_by_side) {
        auto& e = st[m].err_by_side[side];
        auto d = st[m].det_by_side[side];
        std::printf("  %6.4f/%6.3f/%6.1f%%", rms(e), e.empty() ? 0 : *std::max_element(e.begin(), e.end()),
                    100.0 * d.first / std::max(1, d.second));
      }
      std::printf("\n");
    }
  }
  auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x / v.size();
    return s;
  };
  std::printf("speed-up over opencv-subpix: %.2fx (mean ms/frame), %.2fx (median); rms ratio: %.2f\n",
              mean(st[1].ms) / mean(st.back().ms), pct(st[1].ms, 0.5) / pct(st.back().ms, 0.5),
              rms(st.back().err) / std::max(1e-12, rms(st[1].err)));
}

// The simulated bench: markers on the stage carriage, the stage moved in known steps, positions in mm through
// a plane homography from a rendered ChArUco board on the plane. Reports displacement error and static
// jitter.
void runBenchMm(int steps) {
  sim::SimClock clock;
  sim::World world(clock, {.frame_compliance_mm_per_n = 0, .seed = 3});
  drivers::DriverContext ctx{clock, &world};
  auto sopts =
      config::Section::parse("driver='sim-stage'\nmin_mm = 0\nmax_mm = 50\nmax_speed_mm_s = 20\n", "bench");
  auto stage_dev = drivers::createDevice({"stage", "sim-stage", sopts}, ctx);
  auto& stage = dynamic_cast<drivers::LinearStage&>(*stage_dev);
  stage.open();
  drivers::SimCameraConfig cfg;
  cfg.marker_size_mm = 12;  // 42 px at 3.5 px/mm
  cfg.markers = {{0, -45, -25, true}, {1, -15, 25, true}, {2, 15, -25, true}, {3, 45, 25, true},
                 {4, -30, 0, true},   {5, 30, 0, true},   {6, 0, 40, true}};
  cfg.tilt_deg = 8;
  cfg.view_x_mm = 10;
  cfg.render.noise_sigma = 2.5;
  drivers::SimCamera camera("camera", cfg, world);
  camera.open();
  drivers::SimCameraConfig bcfg = cfg;
  bcfg.markers.clear();
  drivers::SimCamera board_cam("board", bcfg, world);
  at::CharucoBoardSpec board{
      .squares_x = 9, .squares_y = 7, .square_mm = 20, .marker_mm = 15, .dictionary = "5x5_100"};
  metabench::testing::placeCharucoBoard(board_cam, board, 10);
  board_cam.open();
  at::CameraCalibration cal;
  cal.image_size = camera.resolution();
  cal.camera_matrix = cv::Matx33d(cfg.focal_px, 0, 639.5, 0, cfg.focal_px, 359.5, 0, 0, 1);
  cv::Matx33d plane = at::planeFromCharuco(board_cam.grab().value().image, board, cal);
  at::TrackerSettings ts;
  for (auto& m : cfg.markers) ts.expected_ids.insert(m.id);
  at::MarkerTracker tracker(ts);
  std::map<int, std::vector<cv::Point2d>> jitter_mm;
  auto measure = [&](int frames, bool record) {
    std::map<int, cv::Point2d> sum;
    std::map<int, int> n;
    for (int i = 0; i < frames; ++i) {
      clock.advance(1.0 / cfg.fps);  // the camera never moves simulated time: the benchmark does
      auto f = camera.grab();
      auto obs = tracker.process(f.value().image, f.value().index, f.value().t.mono_s);
      if (i < frames / 2) continue;
      for (auto& o : obs.markers) {
        cv::Point2d mm = at::applyHomography(plane, o.centre_px);
        sum[o.id] += mm, ++n[o.id];
        if (record) jitter_mm[o.id].push_back(mm);
      }
    }
    for (auto& [id, v] : sum) v *= 1.0 / n[id];
    return sum;
  };
  auto base = measure(60, true);
  double ss = 0, worst = 0;
  int count = 0, missing = 0;
  const double step_mm = 1.5;
  for (int k = 1; k <= steps; ++k) {
    if (!stage.moveTo(k * step_mm, 10).ok()) break;
    auto now = measure(16, false);
    missing += static_cast<int>(cfg.markers.size() - now.size());
    for (auto& [id, p] : now) {
      double e = cv::norm(p - base[id] - cv::Point2d(k * step_mm, 0));
      ss += e * e, worst = std::max(worst, e), ++count;
    }
  }
  double jitter = 0;
  for (auto& [id, v] : jitter_mm) {
    cv::Point2d m(0, 0);
    for (auto& p : v) m += p * (1.0 / v.size());
    double s2 = 0;
    for (auto& p : v) s2 += (p - m).dot(p - m) / v.size();
    jitter = std::max(jitter, std::sqrt(s2));
  }
  std::printf(
      "\n== bench-mm: sim stage, %zu markers of %.0f mm (%.0f px), %.2f px/mm, tilt %.0f deg, noise %.1f "
      "==\n",
      cfg.markers.size(), cfg.marker_size_mm, cfg.marker_size_mm * cfg.focal_px / cfg.distance_mm,
      cfg.focal_px / cfg.distance_mm, cfg.tilt_deg, cfg.render.noise_sigma);
  std::printf(
      "%d steps of %.1f mm: displacement error RMS %.4f mm, max %.4f mm over %d marker-steps (%d missing); "
      "static jitter (worst marker, 30 frames) %.4f mm\n",
      steps, step_mm, std::sqrt(ss / std::max(1, count)), worst, count, missing, jitter);
}

}  // namespace

int main(int argc, char** argv) {
  cv::setNumThreads(1);
  int frames = 150;
  std::string which = "all", keep;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--frames" && i + 1 < argc)
      frames = std::stoi(argv[++i]);
    else if (a == "--scenario" && i + 1 < argc)
      which = argv[++i];
    else if (a == "--keep" && i + 1 < argc)
      keep = argv[++i];
    else if (a == "--verbose")
      g_verbose = true;
    else {
      std::fprintf(
          stderr,
          "usage: tracking_bench [--frames N] [--scenario baseline|sizes|noisy|lossless|bench-mm|all] "
          "[--keep DIR]\n");
      return 2;
    }
  }
  metabench::testing::ScratchDir scratch;  // without --keep, the frames go with it at the end
  if (keep.empty()) scratch = metabench::testing::ScratchDir("tracking-bench");
  const std::string dir = keep.empty() ? scratch.string() : keep;
  std::filesystem::create_directories(dir);

  std::vector<Scenario> all;
  {
    Scenario s{"baseline", {}, true};
    s.spec.frames = frames;
    s.spec.ids = {0, 1, 2, 3, 4, 5, 6};
    all.push_back(s);
  }
  {
    Scenario s{"lossless", {}, false};
    s.spec.frames = frames;
    s.spec.ids = {0, 1, 2, 3, 4, 5, 6};
    all.push_back(s);
  }
  {
    Scenario s{"sizes", {}, true};
    s.spec.frames = frames;
    s.spec.ids = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
    s.spec.sides_px = {24, 32, 40, 48, 56, 64, 72, 80, 88, 96, 24, 32};
    s.spec.render.noise_sigma = 2.0;
    s.spec.motion_px = 25;
    s.spec.occlusion = false;
    all.push_back(s);
  }
  {
    Scenario s{"noisy", {}, true};
    s.spec.frames = frames;
    s.spec.ids = {0, 1, 2, 3, 4, 5, 6};
    s.spec.render.noise_sigma = 6.0;
    all.push_back(s);
  }
  for (auto& s : all)
    if (which == "all" || which == s.name) runScenario(s, dir);
  if (which == "all" || which == "bench-mm") runBenchMm(20);
  return 0;
}
