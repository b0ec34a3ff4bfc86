// System tests of the bench's defences: one daemon per port and per database, recovery after a force trip
// through the supervisor, and an API that answers e-stop and status whatever other clients do.
#include <gtest/gtest.h>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "tests/system/daemon_process.h"

using metabench::testing::connectLoopback;
using metabench::testing::DaemonProcess;
using metabench::testing::readFile;
using metabench::testing::readToken;
using metabench::testing::simConfig;
using metabench::testing::tempDir;
using metabench::testing::writeFile;
using nlohmann::json;

namespace {

double seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace

TEST(Hardening, ASecondDaemonOnTheSamePortIsRefusedAndTheFirstKeepsWorking) {
  auto dir = tempDir("two-ports");
  writeFile(dir / "bench.toml", simConfig());
  DaemonProcess first(dir, (dir / "bench.toml").string(), (dir / "a.db").string());
  ASSERT_TRUE(first.running()) << first.stderrText();
  std::string token = readToken(dir / "a.db.token");
  auto listen = "127.0.0.1:" + std::to_string(first.port());
  DaemonProcess second(dir, (dir / "bench.toml").string(), (dir / "b.db").string(), {"--listen", listen});
  EXPECT_FALSE(second.running());
  EXPECT_EQ(second.exitCode(), 3);
  EXPECT_NE(second.stderrText().find("in use"), std::string::npos) << second.stderrText();
  EXPECT_FALSE(std::filesystem::exists(dir / "b.db.token")) << "a daemon that cannot start writes no token";
  // Every request still reaches the first daemon, with its token.
  httplib::Client http("127.0.0.1", first.port());
  for (int i = 0; i < 20; ++i) {
    auto r =
        http.Post("/api/v1/estop/reset", {{"Authorization", "Bearer " + token}}, "{}", "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << r->body;
  }
}

TEST(Hardening, ASecondDaemonOnTheSameDatabaseIsRefusedAndTouchesNothing) {
  auto dir = tempDir("two-dbs");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess first(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(first.running()) << first.stderrText();
  std::string token = readToken(dir / "bench.db.token");
  auto add = first.cli("specimen add --type bistable_spring --json");
  ASSERT_EQ(add.exit_code, 0) << add.out;
  auto id = json::parse(add.out)["id"].get<int>();
  auto queued = first.cli("run spring --specimen " + std::to_string(id) + " --json");
  ASSERT_EQ(queued.exit_code, 0) << queued.out;
  auto run = json::parse(queued.out)["id"].get<int>();

  DaemonProcess second(dir, (dir / "bench.toml").string(), db);
  EXPECT_FALSE(second.running());
  EXPECT_EQ(second.exitCode(), 3);
  EXPECT_NE(second.stderrText().find("in use by another metabenchd"), std::string::npos)
      << second.stderrText();
  EXPECT_EQ(readToken(dir / "bench.db.token"), token) << "the running daemon's token is untouched";
  // The first daemon's run is not marked interrupted; it completes.
  auto waited = first.cli("show " + std::to_string(run) + " --json");
  for (int i = 0; i < 200 && json::parse(waited.out)["state"] == "running"; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    waited = first.cli("show " + std::to_string(run) + " --json");
  }
  auto state = json::parse(waited.out)["state"].get<std::string>();
  EXPECT_TRUE(state == "completed" || state == "queued" || state == "running") << state;
  EXPECT_NE(state, "interrupted");
}

TEST(Hardening, AfterAForceTripTheStageIsRetractedThroughTheSupervisor) {
  auto dir = tempDir("recover");
  // The printed part is three times as stiff as its design: the run's limit (twice the predicted peak)
  // trips with the stage pressed into it.
  std::string text = simConfig();
  text.replace(text.find("youngs_modulus_factor = 1.15"), 28, "youngs_modulus_factor = 3.00");
  writeFile(dir / "bench.toml", text);
  DaemonProcess d(dir, (dir / "bench.toml").string(), (dir / "bench.db").string());
  ASSERT_TRUE(d.running()) << d.stderrText();
  auto add = d.cli("specimen add --type bistable_spring --json");
  auto id = std::to_string(json::parse(add.out)["id"].get<int>());
  auto tripped = d.cli("run spring --specimen " + id + " --wait --json");
  EXPECT_NE(tripped.exit_code, 0);
  auto status = json::parse(d.cli("status --json").out);
  EXPECT_TRUE(status["estop"]["latched"].get<bool>());
  ASSERT_FALSE(status["live"].is_null());
  double pressed = status["live"]["force_n"].get<double>();
  EXPECT_GT(pressed, 15.0) << "the stage stays pressed into the specimen";
  EXPECT_GT(status["live"]["position_mm"].get<double>(), 5.0);

  ASSERT_EQ(d.cli("estop --reset").exit_code, 0);
  // A run now would trip at once: it is refused with what to do.
  auto refused = d.cli("run spring --specimen " + id + " --json");
  EXPECT_EQ(refused.exit_code, 1) << refused.out;
  EXPECT_NE(refused.out.find("retract"), std::string::npos) << refused.out;
  // Towards the specimen is refused while it is loaded; nothing moved.
  auto towards = d.cli("jog 0.5 --json");
  EXPECT_EQ(towards.exit_code, 1) << towards.out;
  EXPECT_NE(towards.out.find("only moves that unload"), std::string::npos) << towards.out;
  // Too fast is refused as bad input.
  EXPECT_EQ(d.cli("retract --speed 50").exit_code, 2);
  // Retract: off the specimen, slowly, supervised.
  auto retracted = d.cli("retract --distance 3 --json");
  ASSERT_EQ(retracted.exit_code, 0) << retracted.out;
  auto r = json::parse(retracted.out);
  EXPECT_LT(std::abs(r["force_n"].get<double>()), 0.5) << r.dump();
  EXPECT_LT(r["position_mm"].get<double>(), status["live"]["position_mm"].get<double>() - 2.9);
  status = json::parse(d.cli("status --json").out);
  EXPECT_FALSE(status["estop"]["latched"].get<bool>());
  for (const auto& dev : status["devices"]) EXPECT_EQ(dev["fault"], "") << dev.dump();
  // Unloaded, the stage can be homed, and a run is accepted again.
  auto homed = d.cli("home --json");
  ASSERT_EQ(homed.exit_code, 0) << homed.out;
  EXPECT_NEAR(json::parse(homed.out)["position_mm"].get<double>(), 0.0, 1e-3);
  auto again = d.cli("run spring --specimen " + id + " --set max_force_n=45 --json");
  EXPECT_EQ(again.exit_code, 0) << again.out;
}

TEST(Hardening, EstopAndStatusAnswerDespiteIdleAndHalfSentConnections) {
  auto dir = tempDir("starve");
  writeFile(dir / "bench.toml", simConfig());
  DaemonProcess d(dir, (dir / "bench.toml").string(), (dir / "bench.db").string());
  ASSERT_TRUE(d.running()) << d.stderrText();
  std::string token = readToken(dir / "bench.db.token");
  std::vector<int> held;
  for (int i = 0; i < 32; ++i) held.push_back(connectLoopback(d.port()));  // idle
  for (int i = 0; i < 100; ++i) {                                          // half-sent requests
    int fd = connectLoopback(d.port());
    std::string partial = "POST /api/v1/runs HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n{\"meth";
    ASSERT_EQ(::send(fd, partial.data(), partial.size(), 0), static_cast<ssize_t>(partial.size()));
    held.push_back(fd);
  }
  for (int fd : held) ASSERT_GE(fd, 0);
  httplib::Client http("127.0.0.1", d.port());
  http.set_connection_timeout(5, 0);
  http.set_read_timeout(5, 0);
  auto t0 = std::chrono::steady_clock::now();
  auto status = http.Get("/api/v1/status", {{"Authorization", "Bearer " + token}});
  double status_s = seconds(t0);
  ASSERT_TRUE(status);
  EXPECT_EQ(status->status, 200);
  t0 = std::chrono::steady_clock::now();
  auto estop = http.Post("/api/v1/estop", {{"Authorization", "Bearer " + token}}, "{}", "application/json");
  double estop_s = seconds(t0);
  ASSERT_TRUE(estop);
  EXPECT_EQ(estop->status, 200);
  // Before, 32 idle sockets delayed the e-stop by 6.5 s; the figures under load are in the benchmark
  // (bench_api_load). Here: it answers, and well within a second even on a loaded machine.
  EXPECT_LT(status_s, 1.0);
  EXPECT_LT(estop_s, 1.0);
  auto cli = d.cli("status --json");
  EXPECT_EQ(cli.exit_code, 0);
  EXPECT_TRUE(json::parse(cli.out)["estop"]["latched"].get<bool>());
  for (int fd : held) ::close(fd);
}

TEST(Hardening, QueuedRunsSurviveARestartAndRunAfterIt) {
  auto dir = tempDir("requeue");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  std::vector<int> runs;
  {
    DaemonProcess d(dir, (dir / "bench.toml").string(), db);
    ASSERT_TRUE(d.running()) << d.stderrText();
    auto add = d.cli("specimen add --type bistable_spring --json");
    auto id = std::to_string(json::parse(add.out)["id"].get<int>());
    // A slow first run (tens of seconds of wall time even in simulated time), two behind it.
    for (const char* sets :
         {"--set speed_mm_s=0.001 --set sample_rate_hz=5000", "--set speed_mm_s=1", "--set speed_mm_s=1"}) {
      auto queued = d.cli("run spring --specimen " + id + " " + sets + " --json");
      ASSERT_EQ(queued.exit_code, 0) << queued.out;
      runs.push_back(json::parse(queued.out)["id"].get<int>());
    }
    for (int i = 0; i < 400; ++i) {
      auto s = json::parse(d.cli("status --json").out);
      if (s["active_run"] == runs[0] && s["queued"] == 2) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    d.stop(SIGKILL);
  }
  DaemonProcess again(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(again.running()) << again.stderrText();
  auto first = json::parse(again.cli("show " + std::to_string(runs[0]) + " --json").out);
  EXPECT_EQ(first["state"], "interrupted");
  // The two queued runs were queued again, in order, and complete.
  for (int r : {runs[1], runs[2]}) {
    json run;
    for (int i = 0; i < 600; ++i) {
      run = json::parse(again.cli("show " + std::to_string(r) + " --json").out);
      if (run["state"] != "queued" && run["state"] != "running") break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    EXPECT_EQ(run["state"], "completed") << run.dump();
  }
  auto a = json::parse(again.cli("show " + std::to_string(runs[1]) + " --json").out);
  auto b = json::parse(again.cli("show " + std::to_string(runs[2]) + " --json").out);
  EXPECT_LT(a["started_at"].get<std::string>(), b["started_at"].get<std::string>());
}
