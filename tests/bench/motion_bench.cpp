// Motion benchmark: a mechanism motion run on the simulated bench in simulated time — a four-bar whose stroke
// takes 20 s each way, filmed at 30 frames/s at 1280 × 720 — through the whole service path. Reports the
// run's wall time, and the share of it spent solving (the slot drive of the nominal and the printed
// mechanism), rendering (the sim camera) and tracking (the marker tracker), each timed on its own; and the
// tracker's rate on 1280 × 720 frames against the 60 frames/s a real camera delivers.
//
// Usage: bench_motion [--dir DIR]
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <spdlog/spdlog.h>

#include "analysis/tracking/calibration.h"
#include "analysis/tracking/tracker.h"
#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/methods/method.h"
#include "daemon/methods/virtual_specimen.h"
#include "daemon/service.h"
#include "drivers/camera/sim_camera.h"
#include "sim/mechanism/mechanism_cell.h"
#include "sim/mechanism/slot.h"
#include "tests/fixtures/scratch_dir.h"
#include "tests/fixtures/sim_plane_calibration.h"

using namespace metabench;
using Clock = std::chrono::steady_clock;

namespace {

const std::string kBase =
    "[bench]\ntime = \"simulated\"\nsample_rate_hz = 200\nframe_compliance_mm_per_n = 0.002\n"
    "[safety]\nwatchdog_ms = 5000\nmax_force_n = 45\n[devices.gauge]\ndriver = \"sim-gauge\"\n"
    "capacity_n = 50\nnoise_n = 0.003\nmax_rate_hz = 20000\n[devices.stage]\ndriver = \"sim-stage\"\n"
    "max_mm = 50\nmax_speed_mm_s = 20\naccel_mm_s2 = 200\nstop_decel_mm_s2 = 2000\n"
    "[devices.camera]\ndriver = \"sim-camera\"\nwidth = 1280\nheight = 720\nfps = 30\nmarker_ids = [45]\n"
    "marker_x_mm = [-100]\nmarker_y_mm = [-60]\nmarker_size_mm = 6\nnoise_sigma = 2\ntilt_deg = 12\n"
    "specimen_y_mm = 0\nview_x_mm = 0\nview_y_mm = 30\n[world]\ncontact_mm = 20\n";

double seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::unique_ptr<daemon::Bench> makeBench(const std::string& text) {
  return std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "bench")),
                                         text);
}

// The plane homography of the sim camera from its own projection (the run is timed, not the calibration).
std::string writeCalibration(const std::filesystem::path& dir) {
  auto bench = makeBench(kBase);
  auto* cam = dynamic_cast<drivers::SimCamera*>(bench->camera());
  return metabench::testing::writeExactPlaneCalibration(*cam, (dir / "plane.yml").string());
}

}  // namespace

int main(int argc, char** argv) {
  std::filesystem::path dir;  // --dir DIR keeps the files there; without, a scratch folder removed at the end
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--dir") && i + 1 < argc) dir = argv[++i];
  }
  metabench::testing::ScratchDir scratch;
  if (dir.empty()) {
    scratch = metabench::testing::ScratchDir("bench-motion");
    dir = scratch.path();
  }
  std::filesystem::create_directories(dir);
  spdlog::set_level(spdlog::level::warn);
  const std::string design = readFile(std::string(METABENCH_SOURCE_DIR) + "/config/mechanisms/four_bar.json");
  const std::string text =
      kBase + "[tracking]\ndictionary = \"4x4_50\"\ncalibration = \"" + writeCalibration(dir) + "\"\n";

  // Solving: the slot drive of the nominal mechanism (the prediction) and of the printed one (the virtual
  // print).
  daemon::SpecimenInfo specimen;
  specimen.id = 1;
  specimen.label = "FOUR-BAR";
  specimen.cell_type = "mechanism";
  specimen.design = design;
  specimen.params = {{"cell_size_mm", 20}, {"marker_id_base", 10}};
  specimen.params = sim::cellType("mechanism").resolve(specimen.cell()).params;
  auto t0 = Clock::now();
  const auto nominal =
      sim::mechanism::predictSlot(sim::mechanismOf(specimen.cell()), sim::slotOptionsOf(specimen.cell()));
  auto t1 = Clock::now();
  auto probe = makeBench(text);
  auto print = daemon::virtualPrint(specimen, probe->worldSettings());
  auto t2 = Clock::now();
  const double solve_s = seconds(t0, t1) + seconds(t1, t2);
  const double stroke_mm = nominal.stroke_mm;
  const double speed = stroke_mm / 20.0;  // 20 s each way

  // Rendering and tracking, each on its own, on the frames of one stroke of the mounted print.
  probe->world()->mount(print, 20);
  auto* cam = dynamic_cast<drivers::SimCamera*>(probe->camera());
  analysis::tracking::TrackerSettings ts;
  ts.dictionary = "4x4_50";
  analysis::tracking::MarkerTracker tracker(ts);
  const int frames = 600;  // 20 s at 30 frames/s
  double render_s = 0, track_s = 0;
  std::size_t observations = 0;
  for (int f = 0; f < frames; ++f) {
    probe->world()->setPosition(20 + stroke_mm * f / (frames - 1));
    probe->world()->forceAt(probe->clock().now_s());
    auto a = Clock::now();
    auto grabbed = cam->grab();
    auto b = Clock::now();
    if (!grabbed) {
      std::fprintf(stderr, "grab failed: %s\n", grabbed.error().describe().c_str());
      return 1;
    }
    auto obs = tracker.process(grabbed.value().image, f, f / 30.0);
    auto c = Clock::now();
    render_s += seconds(a, b);
    track_s += seconds(b, c);
    observations += obs.markers.size();
  }

  // The whole run through the service.
  const std::string db = (dir / "motion.db").string();
  for (const char* ext : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(db + ext);
  daemon::Service service(makeBench(text), db);
  auto added = service.addSpecimen({{"type", "mechanism"},
                                    {"label", "FOUR-BAR"},
                                    {"design", design},
                                    {"params", {{"cell_size_mm", 20}, {"marker_id_base", 10}}}});
  auto r0 = Clock::now();
  auto run = service.submitRun(
      {{"method", "motion"}, {"specimen", added["id"]}, {"params", {{"speed_mm_s", speed}}}});
  run = service.waitRun(run["id"], 3600);
  auto r1 = Clock::now();
  if (run["state"] != "completed") {
    std::fprintf(stderr, "run did not complete: %s\n", run.dump().c_str());
    return 1;
  }
  const double run_s = seconds(r0, r1);
  auto result = [&](const char* name) { return run["results"][name].value("measured", NAN); };
  std::printf(
      "four-bar, stroke %.2f mm each way at %.3f mm/s (20 s), 1280x720 at 30 frames/s, simulated time\n",
      stroke_mm, speed);
  std::printf("whole run (submit to completed)     %8.2f s wall\n", run_s);
  std::printf("  solving (nominal + printed)       %8.2f s  (%4.1f %% of the run)\n", solve_s,
              100 * solve_s / run_s);
  std::printf(
      "  rendering, per stroke (600 fr)    %8.2f s  (%4.1f %% of the run for both strokes; %.1f ms/frame)\n",
      render_s, 100 * 2 * render_s / run_s, 1000 * render_s / frames);
  std::printf(
      "  tracking, per stroke (600 fr)     %8.2f s  (%4.1f %% of the run for both strokes; %.1f ms/frame)\n",
      track_s, 100 * 2 * track_s / run_s, 1000 * track_s / frames);
  std::printf("tracker rate at 1280x720            %8.1f frames/s (a real camera: 60); %zu observations\n",
              frames / track_s, observations);
  std::printf("results: path_rms %.4f mm, tracking_rms %.4f mm, path_scale %.5f, markers %g\n",
              result("path_rms_mm"), result("tracking_rms_mm"), result("path_scale"),
              result("markers_tracked"));
  return 0;
}
