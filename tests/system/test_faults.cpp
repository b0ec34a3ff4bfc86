// Faults survived: each fault injected into a daemon in the middle of a run, on the simulated bench or on a
// bench of emulated serial devices, and what must hold after it: the stage stopped, the run ended with a
// reason naming the fault, the API answering, the database sound, and every sample the daemon had reported
// stored still there. The table of faults is in tests/system/README.md.
#include <gtest/gtest.h>

#include <sys/resource.h>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include <cerrno>
#include <cmath>
#include <ctime>
#include <functional>

#include "tests/drivers/emulators/grbl_emulator.h"
#include "tests/drivers/emulators/mark10_emulator.h"
#include "tests/drivers/emulators/zaber_emulator.h"
#include "tests/system/daemon_process.h"

using namespace metabench::testing;
using json = nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// The daemon's API with its token.
struct Api {
  httplib::Client http;
  std::string token;

  Api(const DaemonProcess& d, const std::string& db) : http(d.url()), token(readToken(db + ".token")) {
    http.set_read_timeout(10, 0);
  }
  std::pair<int, json> get(const std::string& path) {
    auto r = http.Get(("/api/v1" + path).c_str(), {{"Authorization", "Bearer " + token}});
    if (!r) return {0, json()};
    return {r->status, json::parse(r->body, nullptr, false)};
  }
  std::pair<int, json> post(const std::string& path, const json& body) {
    auto r = http.Post(("/api/v1" + path).c_str(), {{"Authorization", "Bearer " + token}}, body.dump(),
                       "application/json");
    if (!r) return {0, json()};
    return {r->status, json::parse(r->body, nullptr, false)};
  }
  json run(std::int64_t id) { return get("/runs/" + std::to_string(id)).second; }

  // Adds a specimen and queues a spring run on it; returns the run id.
  std::int64_t startSpring(const json& params) {
    auto [s, specimen] = post("/specimens", json{{"type", "bistable_spring"}});
    EXPECT_EQ(s, 201) << specimen.dump();
    auto [s2, run] =
        post("/runs", json{{"method", "spring"}, {"specimen", specimen["id"]}, {"params", params}});
    EXPECT_EQ(s2, 201) << run.dump();
    return run.value("id", std::int64_t{0});
  }

  // Waits (real time) until the run has at least `n` samples committed; returns how many it reported.
  std::int64_t waitSamples(std::int64_t id, std::int64_t n, double timeout_s = 20) {
    auto t0 = Clock::now();
    std::int64_t seen = 0;
    while (since(t0) < timeout_s) {
      auto r = run(id);
      seen = r.value("sample_count", std::int64_t{0});
      if (seen >= n || (r.contains("state") && r["state"] != "running" && r["state"] != "queued")) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return seen;
  }

  // Waits (real time) until the run is no longer queued or running.
  json waitEnded(std::int64_t id, double timeout_s = 30) {
    auto t0 = Clock::now();
    json r;
    while (since(t0) < timeout_s) {
      r = run(id);
      if (r.contains("state") && r["state"] != "running" && r["state"] != "queued") break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return r;
  }
};

// What must hold after every fault: the run ended in one of `states` with `reason` in its error, the API
// answers, the database passes its integrity check, and no sample the daemon had reported stored before the
// fault (`acknowledged`) is missing: the stored samples are the run's count, without a gap.
void expectSurvived(Api& api, const std::string& db, const json& run, const std::vector<std::string>& states,
                    const std::string& reason, std::int64_t acknowledged) {
  ASSERT_TRUE(run.contains("state")) << run.dump();
  const auto state = run["state"].get<std::string>();
  EXPECT_NE(std::find(states.begin(), states.end(), state), states.end()) << run.dump(1);
  EXPECT_NE(run["error"].get<std::string>().find(reason), std::string::npos)
      << "the run's error names the fault (" << reason << "): " << run.dump(1);
  auto [code, status] = api.get("/status");
  EXPECT_EQ(code, 200) << "the daemon still answers";
  EXPECT_EQ(status["active_run"], nullptr) << status.dump();
  EXPECT_EQ(text(db, "PRAGMA integrity_check"), "ok");
  const std::string id = std::to_string(run["id"].get<std::int64_t>());
  const std::int64_t stored = scalar(db, "SELECT count(*) FROM samples WHERE run_id=" + id);
  EXPECT_GE(stored, acknowledged) << "samples reported stored before the fault were lost";
  EXPECT_GT(acknowledged, 0) << "the fault came after samples were stored";
  EXPECT_EQ(stored, run["sample_count"].get<std::int64_t>());
  EXPECT_EQ(scalar(db, "SELECT coalesce(max(seq) + 1, 0) FROM samples WHERE run_id=" + id), stored);
}

// The stage has stopped: `position` reads the same twice, 300 ms apart (real time).
void expectStageStopped(const std::function<double()>& position) {
  const double a = position();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const double b = position();
  EXPECT_NEAR(a, b, 1e-6) << "the stage still moves";
}

// The stage position the idle daemon reads (its monitor polls the devices between runs).
double livePosition(Api& api) {
  std::this_thread::sleep_for(std::chrono::milliseconds(150));  // one monitor reading after the run
  auto [code, status] = api.get("/status");
  EXPECT_EQ(code, 200);
  if (!status.contains("live") || status["live"].is_null()) return NAN;
  EXPECT_FALSE(status["live"]["moving"].get<bool>()) << status.dump();
  return status["live"]["position_mm"].get<double>();
}

// A simulated bench in real time, with the fault shim preloaded into the daemon (control file and the
// database's folder as the prefix of the files whose writes it can fail).
struct ShimmedBench {
  metabench::testing::TestDir dir;  // declared first: it goes last, after the daemon
  std::string db;
  std::filesystem::path control;
  std::unique_ptr<DaemonProcess> daemon;

  explicit ShimmedBench(const std::string& name, bool shim = true,
                        const std::string& config = simConfig("real")) {
    dir = tempDir(name);
    db = (dir / "data" / "bench.db").string();
    std::filesystem::create_directories(dir / "data");
    control = dir / "shim.control";
    writeFile(dir / "bench.toml", config);
    if (shim) {
      env = {std::string("LD_PRELOAD=") + METABENCH_FAULT_SHIM, "METABENCH_SHIM_CONTROL=" + control.string(),
             "METABENCH_SHIM_PATHS=" + (dir / "data").string() + "/"};
    }
    start();
  }
  void start() {
    daemon = std::make_unique<DaemonProcess>(dir, (dir / "bench.toml").string(), db,
                                             std::vector<std::string>{}, env);
  }
  std::vector<std::string> env;
  ~ShimmedBench() {
    // Writes work again before the daemon is stopped: it stores what it holds, then exits.
    std::filesystem::remove(control);
    if (daemon && daemon->pid() > 0) ::prlimit(daemon->pid(), RLIMIT_FSIZE, &kUnlimited, nullptr);
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
  }
  static constexpr struct rlimit kUnlimited { RLIM_INFINITY, RLIM_INFINITY };
  // Rewrites the control file (a new modification time: the shim reads it within a few milliseconds).
  void set(const std::string& text) {
    writeFile(control.string() + ".new", text);
    std::filesystem::rename(control.string() + ".new", control);
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
  }
};

// Waits until the active run has ended with a storage fault: the bench is free, the run's end waits for
// storage. Returns the status then.
json waitEndedOnStorageFault(Api& api, double timeout_s = 10) {
  auto t0 = Clock::now();
  json s;
  while (since(t0) < timeout_s) {
    s = api.get("/status").second;
    if (s["active_run_error"].is_string() && !s["storage"]["fault"].is_null()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_TRUE(s["active_run_error"].is_string()) << s.dump(1);
  EXPECT_NE(s["active_run_error"].dump().find("storage"), std::string::npos) << s.dump(1);
  return s;
}

// Waits until storage reports no fault and nothing pending.
json waitStorageHealthy(Api& api, double timeout_s = 20) {
  auto t0 = Clock::now();
  json s;
  while (since(t0) < timeout_s) {
    s = api.get("/status").second;
    if (s.contains("storage") && s["storage"]["fault"].is_null() && s["storage"]["pending_rows"] == 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return s;
}

}  // namespace

// ---- the database ---------------------------------------------------------------------------------------

// The disk fails under the daemon: every write to its database files fails with EIO (the shim). The
// storage faults, the sampler stops the stage and ends the run; once writes work again everything the run
// recorded is written, the run's end included.
TEST(Faults, StorageWriteFailureMidRun) {
  ShimmedBench b("faults-eio");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto id = api.startSpring({{"speed_mm_s", 0.5}});
  const auto acknowledged = api.waitSamples(id, 500);
  b.set("write_errno " + std::to_string(EIO));
  // The run ends while storage is down: the daemon answers, shows the fault, and the stage is stopped.
  json status = waitEndedOnStorageFault(api);
  EXPECT_NE(status["storage"]["fault"].get<std::string>().find("I/O"), std::string::npos) << status.dump(1);
  expectStageStopped([&] { return livePosition(api); });
  b.set("write_errno 0");
  status = waitStorageHealthy(api);
  EXPECT_TRUE(status["storage"]["fault"].is_null()) << status.dump(1);
  auto run = api.waitEnded(id);
  expectSurvived(api, b.db, run, {"failed"}, "storage", acknowledged);
  EXPECT_EQ(run["stop_reason"], "storage");
}

// The disk fails and stays failed, and the daemon is told to stop (an operator, systemd): it does not wait
// for the disk for ever. It stops within its grace period, saying what it could not write; what was committed
// before the fault is intact, and the next start recovers the run as interrupted.
TEST(Faults, StoppingWhileTheDiskStaysFailed) {
  ShimmedBench b("faults-eio-stop");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  std::int64_t id = 0, acknowledged = 0;
  {
    Api api(*b.daemon, b.db);
    id = api.startSpring({{"speed_mm_s", 0.5}});
    acknowledged = api.waitSamples(id, 500);
    b.set("write_errno " + std::to_string(EIO));
    waitEndedOnStorageFault(api);
  }
  const auto t0 = Clock::now();
  ASSERT_TRUE(b.daemon->stopWithin(SIGTERM, 30)) << "SIGTERM did not stop a daemon whose disk fails";
  EXPECT_LT(since(t0), 25.0);
  EXPECT_EQ(b.daemon->exitCode(), 0);
  const std::string log = b.daemon->stdoutText();
  EXPECT_NE(log.find("stopping without writing the rest"), std::string::npos) << log;
  EXPECT_NE(log.find("unwritten"), std::string::npos) << "what is lost is said: " << log;
  b.set("write_errno 0");
  b.start();
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto run = api.run(id);
  EXPECT_EQ(run["state"], "interrupted") << run.dump(1);
  const std::string rid = std::to_string(id);
  const std::int64_t stored = scalar(b.db, "SELECT count(*) FROM samples WHERE run_id=" + rid);
  EXPECT_GE(stored, acknowledged) << "samples committed before the fault were lost";
  EXPECT_EQ(scalar(b.db, "SELECT coalesce(max(seq) + 1, 0) FROM samples WHERE run_id=" + rid), stored);
  EXPECT_EQ(text(b.db, "PRAGMA integrity_check"), "ok");
}

// The disk is full: ENOSPC on every write to the database files. SQLite reports SQLITE_FULL; the daemon
// ends the run as for any storage fault and writes everything once there is space again.
TEST(Faults, FullDiskMidRun) {
  ShimmedBench b("faults-enospc");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto id = api.startSpring({{"speed_mm_s", 0.5}});
  const auto acknowledged = api.waitSamples(id, 500);
  b.set("write_errno " + std::to_string(ENOSPC));
  json status = waitEndedOnStorageFault(api);
  EXPECT_NE(status["storage"]["fault"].get<std::string>().find("full"), std::string::npos) << status.dump(1);
  expectStageStopped([&] { return livePosition(api); });
  // A request that would write is refused at once with the reason, not queued behind the fault.
  auto [code, refused] = api.post("/specimens", json{{"type", "bistable_spring"}});
  EXPECT_GE(code, 500) << refused.dump();
  EXPECT_NE(refused.dump().find("full"), std::string::npos) << refused.dump();
  b.set("write_errno 0");
  status = waitStorageHealthy(api);
  EXPECT_TRUE(status["storage"]["fault"].is_null()) << status.dump(1);
  auto run = api.waitEnded(id);
  expectSurvived(api, b.db, run, {"failed"}, "full", acknowledged);
  EXPECT_EQ(run["stop_reason"], "storage");
}

// A file-size limit (RLIMIT_FSIZE, as `ulimit -f` or systemd's LimitFSIZE set it) reached mid-run: the
// kernel sends SIGXFSZ, which would kill the daemon; it ignores the signal, so the write fails with EFBIG
// and the storage fault path takes over.
TEST(Faults, FileSizeLimitMidRun) {
  ShimmedBench b("faults-fsize", false);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto id = api.startSpring({{"speed_mm_s", 0.5}});
  const auto acknowledged = api.waitSamples(id, 500);
  struct rlimit none {
    0, RLIM_INFINITY
  };
  ASSERT_EQ(::prlimit(b.daemon->pid(), RLIMIT_FSIZE, &none, nullptr), 0) << std::strerror(errno);
  json status = waitEndedOnStorageFault(api);
  ASSERT_EQ(::kill(b.daemon->pid(), 0), 0) << "the daemon was killed by the limit";
  expectStageStopped([&] { return livePosition(api); });
  ASSERT_EQ(::prlimit(b.daemon->pid(), RLIMIT_FSIZE, &ShimmedBench::kUnlimited, nullptr), 0);
  status = waitStorageHealthy(api);
  EXPECT_TRUE(status["storage"]["fault"].is_null()) << status.dump(1);
  auto run = api.waitEnded(id);
  expectSurvived(api, b.db, run, {"failed"}, "storage", acknowledged);
}

// A second daemon started on the database of a running one is refused with a clear message, before it
// touches anything; the first one's run goes on and completes with every sample.
TEST(Faults, SecondDaemonOnTheSameDatabaseMidRun) {
  ShimmedBench b("faults-second", false);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto id = api.startSpring({{"speed_mm_s", 5}});
  const auto acknowledged = api.waitSamples(id, 200);
  const std::string token = readToken(b.db + ".token");
  DaemonProcess second(b.dir, (b.dir / "bench.toml").string(), b.db);
  EXPECT_FALSE(second.running());
  EXPECT_EQ(second.exitCode(), 3);
  EXPECT_NE(second.stderrText().find("in use by another metabenchd"), std::string::npos)
      << second.stderrText();
  EXPECT_NE(second.stderrText().find(std::to_string(b.daemon->pid())), std::string::npos)
      << "the message names the holder: " << second.stderrText();
  EXPECT_EQ(readToken(b.db + ".token"), token);
  auto run = api.waitEnded(id);
  EXPECT_EQ(run["state"], "completed") << run.dump(1);
  EXPECT_EQ(text(b.db, "PRAGMA integrity_check"), "ok");
  const std::string rid = std::to_string(id);
  EXPECT_GE(run["sample_count"].get<std::int64_t>(), acknowledged);
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM samples WHERE run_id=" + rid), run["sample_count"]);
  EXPECT_EQ(scalar(b.db, "SELECT max(seq) + 1 FROM samples WHERE run_id=" + rid), run["sample_count"]);
  EXPECT_EQ(api.get("/status").first, 200);
}

// ---- the clock ------------------------------------------------------------------------------------------

// The wall clock steps back an hour, then forward a day, mid-run (an NTP correction, an operator setting
// the date). Timing runs on the monotonic clock: no watchdog trip, no gap or reversal in the samples' times,
// and the run completes.
TEST(Faults, WallClockJumpsMidRun) {
  ShimmedBench b("faults-clock");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto id = api.startSpring({{"speed_mm_s", 5}});
  api.waitSamples(id, 300);
  b.set("wall_offset_s -3600");
  api.waitSamples(id, 1500);
  b.set("wall_offset_s 86400");
  auto run = api.waitEnded(id);
  EXPECT_EQ(run["state"], "completed") << run.dump(1);
  auto status = api.get("/status").second;
  EXPECT_FALSE(status["estop"]["latched"].get<bool>()) << status.dump(1);
  const std::string rid = std::to_string(id);
  // Samples at the recording rate throughout: the largest step between consecutive samples is the rate's.
  const double max_step_s = std::stod(text(
      b.db, "SELECT max(d) FROM (SELECT t_s - lag(t_s) OVER (ORDER BY seq) AS d FROM samples WHERE run_id=" +
                rid + ")"));
  EXPECT_LT(max_step_s, 0.2) << "a gap in the samples' times";
  EXPECT_EQ(scalar(b.db,
                   "SELECT count(*) FROM (SELECT t_s - lag(t_s) OVER (ORDER BY seq) AS d FROM samples "
                   "WHERE run_id=" +
                       rid + ") WHERE d <= 0"),
            0)
      << "sample times go backwards";
  EXPECT_EQ(text(b.db, "PRAGMA integrity_check"), "ok");
}

// ---- the calibration certificate ----------------------------------------------------------------------

// The gauge's certificate is due today. A durability run and a spring run behind it are queued while it is
// valid; then the daemon is killed and comes back two days later (the wall clock, through the shim). The
// queued spring run is checked again when it starts and refused before anything moves; the interrupted
// durability run cannot be resumed without a reason, and with one it goes on, the reason stored.
TEST(Faults, CertificateExpiresWhileRunsWait) {
  std::string config = simConfig("simulated");
  auto replace = [&](const std::string& from, const std::string& to) {
    auto at = config.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    config.replace(at, from.size(), to);
  };
  replace("driver = \"sim-gauge\"\n", "driver = \"sim-gauge\"\nserial = \"SIM-G-7\"\n");
  replace("[safety]\n", "[safety]\nrequire_certificate = true\n");
  ShimmedBench b("faults-cert", true, config);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  char today[16];
  std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  std::strftime(today, sizeof today, "%Y-%m-%d", &tm);
  auto cert =
      b.daemon->cli(std::string("instrument cert add --device gauge --id CAL-T --issued 2026-01-01 --due ") +
                    today + " --standard iso7500-1 --class 1 --range-n 0.5:50");
  ASSERT_EQ(cert.exit_code, 0) << cert.out;
  std::int64_t durability = 0, spring = 0;
  {
    Api api(*b.daemon, b.db);
    auto [s, specimen] = api.post("/specimens", json{{"type", "bistable_spring"}});
    ASSERT_EQ(s, 201) << specimen.dump();
    auto [s1, d] = api.post(
        "/runs",
        json{{"method", "durability"}, {"specimen", specimen["id"]}, {"params", {{"cycles", 1000000}}}});
    ASSERT_EQ(s1, 201) << d.dump();
    durability = d["id"];
    auto [s2, r] = api.post("/runs", json{{"method", "spring"}, {"specimen", specimen["id"]}});
    ASSERT_EQ(s2, 201) << r.dump();
    spring = r["id"];
    for (int i = 0; i < 400 && scalar(b.db, "SELECT count(*) FROM cycles WHERE run_id=" + d["id"].dump()) < 3;
         ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  b.daemon->stop(SIGKILL);
  b.set("wall_offset_s 172800");
  b.start();
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  const std::string sid = std::to_string(spring);
  auto refused = api.waitEnded(spring);
  EXPECT_EQ(refused["state"], "failed") << refused.dump(1);
  const std::string error = refused["error"];
  EXPECT_NE(error.find("CAL-T"), std::string::npos) << error;
  EXPECT_NE(error.find("checked again when the run started"), std::string::npos) << error;
  EXPECT_NE(error.find("nothing moved"), std::string::npos) << error;
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM samples WHERE run_id=" + sid), 0) << "the refused run moved";
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM events WHERE kind='refused' AND run_id=" + sid), 1);

  const std::string did = std::to_string(durability);
  EXPECT_EQ(api.run(durability)["state"], "interrupted");
  auto [c1, no] = api.post("/runs/" + did + "/resume", json::object());
  EXPECT_EQ(c1, 422) << no.dump();
  EXPECT_EQ(no["error"].value("code", ""), "certificate") << no.dump();
  EXPECT_NE(no.dump().find("CAL-T"), std::string::npos) << no.dump();
  EXPECT_EQ(api.run(durability)["state"], "interrupted") << "a refused resume changes nothing";
  auto [c2, bad] = api.post("/runs/" + did + "/resume", json{{"override_cert", "  "}});
  EXPECT_EQ(c2, 422) << bad.dump();
  auto resume = b.daemon->cli("resume " + did + " --override-cert \"recalibration booked\"");
  EXPECT_EQ(resume.exit_code, 0) << resume.out;
  for (int i = 0; i < 200 && api.run(durability)["state"] == "queued"; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  EXPECT_EQ(api.run(durability)["state"], "running");
  EXPECT_EQ(text(b.db, "SELECT cert_override FROM runs WHERE id=" + did), "recalibration booked");
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM events WHERE kind='certificate-override' AND run_id=" + did),
            1);
  auto [c3, aborted] = api.post("/runs/" + did + "/abort", json::object());
  EXPECT_EQ(c3, 200) << aborted.dump();
  EXPECT_EQ(api.waitEnded(durability)["state"], "aborted");
  EXPECT_EQ(text(b.db, "PRAGMA integrity_check"), "ok");
}

// ---- the camera -----------------------------------------------------------------------------------------

// The camera goes away three seconds into a motion run, whose paths are its measurement (the sim camera fails
// every grab from its 90th frame on, as an unplugged one does): after 10 failed grabs the run ends, with the
// camera named, instead of running its stroke untracked.
TEST(Faults, CameraLostMidMotionRun) {
  auto dir = tempDir("faults-camera");
  const std::string db = (dir / "bench.db").string();
  writeFile(
      dir / "bench.toml",
      simConfig("real",
                "[devices.camera]\ndriver = \"sim-camera\"\nfps = 30\nmarker_size_mm = 6\nnoise_sigma = 2\n"
                "tilt_deg = 0\nspecimen_y_mm = 0\nview_x_mm = 45\nview_y_mm = 30\nfail_after_frames = 90\n"
                "[tracking]\ndictionary = \"4x4_50\"\nmarker_size_mm = 6\n"));
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running()) << d.stderrText();
  Api api(d, db);
  auto add =
      d.cli("specimen add --type mechanism --label FB-1 --mechanism " + std::string(METABENCH_SOURCE_DIR) +
            "/config/mechanisms/four_bar.json --set cell_size_mm=20 --set markers=21,7,33,24 --json");
  ASSERT_EQ(add.exit_code, 0) << add.out;
  auto [code, queued] =
      api.post("/runs", json{{"method", "motion"}, {"specimen", json::parse(add.out)["id"]}});
  ASSERT_EQ(code, 201) << queued.dump();
  const std::int64_t id = queued["id"];
  const auto acknowledged = api.waitSamples(id, 100);
  auto run = api.waitEnded(id);
  expectStageStopped([&] { return livePosition(api); });
  expectSurvived(api, db, run, {"failed"}, "camera 'camera' lost", acknowledged);
  EXPECT_NE(run["error"].get<std::string>().find("disconnected"), std::string::npos) << run.dump(1);
  const std::string rid = std::to_string(id);
  EXPECT_GE(scalar(db, "SELECT count(*) FROM events WHERE kind='camera' AND run_id=" + rid), 10);
  EXPECT_GT(scalar(db, "SELECT count(DISTINCT frame) FROM tracks WHERE run_id=" + rid), 0)
      << "the frames before the loss are stored";
}

// ---- serial devices -------------------------------------------------------------------------------------
#if defined(METABENCH_WITH_SERIAL)

namespace {

// A bench of emulated serial devices on pseudo-terminals, driven by the daemon's real drivers in real time:
// a Mark-10 gauge and a Zaber or GRBL stage. The emulators share a spring: the force follows the stage,
// 2 N/mm beyond 2 mm; the stage starts at 1.5 mm.
struct EmulatedBench {
  metabench::testing::TestDir dir;  // declared first: it goes last, after the daemon
  std::string db;
  Mark10Emulator gauge{metabench::drivers::mark10::Unit::kN};
  std::unique_ptr<ZaberEmulator> zaber;
  std::unique_ptr<GrblEmulator> grbl;
  std::unique_ptr<DaemonProcess> daemon;
  static constexpr double kMmPerStep = 0.001;

  EmulatedBench(const std::string& name, bool with_grbl) {
    dir = tempDir(name);
    db = (dir / "bench.db").string();
    std::string stage;
    if (with_grbl) {
      grbl = std::make_unique<GrblEmulator>(50, false);
      grbl->setPositionMm(1.5);
      stage = "driver = \"grbl\"\nport = \"" + grbl->path() +
              "\"\nmax_mm = 50\nmax_speed_mm_s = 20\nhoming_required = false\ntimeout_ms = 500\n";
    } else {
      zaber = std::make_unique<ZaberEmulator>(1, 50000);
      zaber->setHomed(true);
      zaber->setPositionSteps(1500);
      stage = "driver = \"zaber\"\nport = \"" + zaber->path() +
              "\"\nmm_per_step = 0.001\nmax_mm = 50\nmax_speed_mm_s = 20\ntimeout_ms = 500\n";
    }
    gauge.setForce([this](double) { return 2.0 * std::max(0.0, position() - 2.0); });
    // Each sampler tick is two pty round trips through three processes on a shared machine: the watchdog
    // and the driver timeouts leave room for scheduling delays, so that the injected fault, not a late
    // reply, ends the run.
    writeFile(
        dir / "bench.toml",
        "[bench]\nname = \"emulated bench\"\ntime = \"real\"\nsample_rate_hz = 100\n"
        "frame_compliance_mm_per_n = 0\n"
        "[safety]\nwatchdog_ms = 1000\nmax_force_n = 45\ncontact_force_n = 0.05\ntravel_margin_mm = 0.5\n"
        "[devices.gauge]\ndriver = \"mark10\"\nport = \"" +
            gauge.path() + "\"\ncapacity_n = 50\nunit = \"N\"\nmax_rate_hz = 200\n[devices.stage]\n" + stage);
    daemon = std::make_unique<DaemonProcess>(dir, (dir / "bench.toml").string(), db);
  }
  ~EmulatedBench() { daemon.reset(); }  // the daemon goes before its devices

  // The emulated stage's true position.
  double position() { return zaber ? zaber->positionSteps() * kMmPerStep : grbl->positionMm(); }
};

// A spring run on the emulated bench, to a few samples past contact; returns {run id, samples stored}.
std::pair<std::int64_t, std::int64_t> startAndWait(EmulatedBench& b, Api& api) {
  auto id = api.startSpring({{"approach_speed_mm_s", 0.5}, {"speed_mm_s", 0.5}, {"start_mm", 1.6}});
  return {id, id > 0 ? api.waitSamples(id, 60) : 0};
}

}  // namespace

// The gauge's USB cable is pulled mid-run: its pseudo-terminal hangs up.
TEST(Faults, GaugeUnpluggedMidRun) {
  EmulatedBench b("faults-unplug", false);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto [id, acknowledged] = startAndWait(b, api);
  ASSERT_EQ(api.run(id)["state"], "running") << api.run(id).dump(1);
  b.gauge.disconnect();
  auto run = api.waitEnded(id);
  expectStageStopped([&] { return b.position(); });
  EXPECT_FALSE(b.zaber->busy());
  expectSurvived(api, b.db, run, {"failed"}, "gauge 'gauge'", acknowledged);
  auto status = api.get("/status").second;
  bool shown = false;
  for (const auto& d : status["devices"]) shown = shown || (d["role"] == "gauge" && d["fault"] != "");
  EXPECT_TRUE(shown) << "status shows the gauge's fault: " << status.dump(1);
}

// The gauge answers with noise instead of readings, or not at all.
struct SerialGarbage {
  const char* name;
  std::function<void(ReplyFaults&)> inject;
};

class GaugeGarbage : public ::testing::TestWithParam<SerialGarbage> {};

TEST_P(GaugeGarbage, MidRun) {
  EmulatedBench b(std::string("faults-") + GetParam().name, false);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto [id, acknowledged] = startAndWait(b, api);
  ASSERT_EQ(api.run(id)["state"], "running") << api.run(id).dump(1);
  GetParam().inject(b.gauge.faults());
  auto run = api.waitEnded(id);
  expectStageStopped([&] { return b.position(); });
  EXPECT_FALSE(b.zaber->busy());
  expectSurvived(api, b.db, run, {"failed"}, "gauge 'gauge'", acknowledged);
  // The noise quoted in the error is escaped: the run and the list of runs still read as JSON.
  for (unsigned char c : run["error"].get<std::string>()) EXPECT_TRUE(c >= 0x20 && c < 0x7f) << run.dump();
  EXPECT_EQ(api.get("/runs").first, 200);
}

INSTANTIATE_TEST_SUITE_P(
    Faults, GaugeGarbage,
    ::testing::Values(SerialGarbage{"garbage", [](ReplyFaults& f) { f.garbage_only = true; }},
                      SerialGarbage{"timeout", [](ReplyFaults& f) { f.no_reply = true; }}),
    [](const auto& info) { return std::string(info.param.name); });

// The stage controller raises an alarm mid-run (GRBL ALARM:1, a hard limit).
TEST(Faults, StageAlarmMidRun) {
  EmulatedBench b("faults-alarm", true);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto [id, acknowledged] = startAndWait(b, api);
  ASSERT_EQ(api.run(id)["state"], "running") << api.run(id).dump(1);
  b.grbl->alarmAt(b.position() + 0.3);
  auto run = api.waitEnded(id);
  expectStageStopped([&] { return b.position(); });
  expectSurvived(api, b.db, run, {"failed"}, "stage 'stage'", acknowledged);
  EXPECT_NE(run["error"].get<std::string>().find("ALARM"), std::string::npos) << run.dump(1);
}

// The stage stalls mid-run (Zaber FS: the motor lost steps against a jam).
TEST(Faults, StageStallMidRun) {
  EmulatedBench b("faults-stall", false);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Api api(*b.daemon, b.db);
  auto [id, acknowledged] = startAndWait(b, api);
  ASSERT_EQ(api.run(id)["state"], "running") << api.run(id).dump(1);
  b.zaber->stallAt(b.zaber->positionSteps() + 300);
  auto run = api.waitEnded(id);
  expectStageStopped([&] { return b.position(); });
  EXPECT_FALSE(b.zaber->busy());
  expectSurvived(api, b.db, run, {"failed"}, "stage", acknowledged);
}

#endif  // METABENCH_WITH_SERIAL
