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
  std::filesystem::path dir;
  std::string db;
  std::filesystem::path control;
  std::unique_ptr<DaemonProcess> daemon;

  explicit ShimmedBench(const std::string& name, bool shim = true) {
    dir = tempDir(name);
    db = (dir / "data" / "bench.db").string();
    std::filesystem::create_directories(dir / "data");
    control = dir / "shim.control";
    writeFile(dir / "bench.toml", simConfig("real"));
    std::vector<std::string> env;
    if (shim) {
      env = {std::string("LD_PRELOAD=") + METABENCH_FAULT_SHIM, "METABENCH_SHIM_CONTROL=" + control.string(),
             "METABENCH_SHIM_PATHS=" + (dir / "data").string() + "/"};
    }
    daemon = std::make_unique<DaemonProcess>(dir, (dir / "bench.toml").string(), db,
                                             std::vector<std::string>{}, env);
  }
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
