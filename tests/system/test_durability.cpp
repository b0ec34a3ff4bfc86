// Durability cycling through the daemon process: every stop reason trips on a virtual spring made to trip
// it, and a run killed with SIGKILL in the middle resumes (by request, and by the daemon itself at start)
// with contiguous cycles and an intact database.
#include <gtest/gtest.h>

#include <httplib.h>

#include <nlohmann/json.hpp>

#include "tests/system/daemon_process.h"

using namespace metabench::testing;
using json = nlohmann::json;

namespace {

// The simulated bench with [world]/[bench] keys replaced (each must already be in the file).
std::string configWith(const std::vector<std::pair<std::string, std::string>>& keys) {
  std::string text = simConfig();
  for (const auto& [key, value] : keys) {
    auto pos = text.find("\n" + key + " = ");
    if (pos == std::string::npos)
      throw std::runtime_error("no key " + key + " in the simulated bench config");
    auto end = text.find('\n', pos + 1);
    text.replace(pos + 1, end - pos - 1, key + " = " + value);
  }
  return text;
}

json waitEnded(DaemonProcess& d, int run, int tries = 1200) {
  json r;
  for (int i = 0; i < tries; ++i) {
    r = json::parse(d.cli("show " + std::to_string(run) + " --json").out);
    if (r["state"] != "queued" && r["state"] != "running") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return r;
}

int startRun(DaemonProcess& d, const std::string& sets) {
  auto add = d.cli("specimen add --type bistable_spring --json");
  EXPECT_EQ(add.exit_code, 0) << add.out;
  auto id = std::to_string(json::parse(add.out)["id"].get<int>());
  auto run = d.cli("run durability --specimen " + id + " " + sets + " --json");
  EXPECT_EQ(run.exit_code, 0) << run.out;
  return json::parse(run.out)["id"].get<int>();
}

// The stored cycles of a run: contiguous from 0, and the stop rule applied to them.
void expectContiguous(const std::string& db, int run) {
  std::string r = std::to_string(run);
  EXPECT_EQ(scalar(db, "SELECT min(cycle) FROM cycles WHERE run_id=" + r), 0);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM cycles WHERE run_id=" + r),
            scalar(db, "SELECT max(cycle) + 1 FROM cycles WHERE run_id=" + r));
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM samples WHERE run_id=" + r),
            scalar(db, "SELECT max(seq) + 1 FROM samples WHERE run_id=" + r));
}

std::int64_t lastCycle(const std::string& db, int run) {
  return scalar(db, "SELECT max(cycle) FROM cycles WHERE run_id=" + std::to_string(run));
}

}  // namespace

TEST(Durability, EachStopReasonTripsOnASpringMadeToTripIt) {
  auto dir = tempDir("dur-stops");
  std::string db = (dir / "bench.db").string();
  // Short-lived prints without scatter, so that each run reaches its stop in a few hundred cycles.
  struct Case {
    std::vector<std::pair<std::string, std::string>> world;
    std::string sets, reason;
  };
  const std::vector<Case> cases = {
      // No plastic set: the snap survives, the force fades; a 10 % drop stops it.
      {{{"fatigue_life_cycles", "300"}, {"fatigue_set", "0"}},
       "--set cycles=100000 --set stop_drop_pct=10",
       "force_drop"},
      // The default set takes the snap away before the force has dropped 50 %.
      {{{"fatigue_life_cycles", "300"}}, "--set cycles=100000 --set stop_drop_pct=50", "no_snap"},
      // No set and the no-snap stop off: it cycles on until it cracks.
      {{{"fatigue_life_cycles", "300"}, {"fatigue_set", "0"}},
       "--set cycles=100000 --set stop_on_no_snap=0",
       "break"},
      {{{"fatigue_life_cycles", "0"}}, "--set cycles=25", "cycles_done"},
      {{{"fatigue_life_cycles", "0"}}, "--set cycles=100000 --set max_duration_h=0.01", "duration"},
  };
  for (const auto& c : cases) {
    std::vector<std::pair<std::string, std::string>> keys = c.world;
    keys.push_back({"fatigue_scatter_pct", "0"});
    writeFile(dir / "bench.toml", configWith(keys));
    for (const char* ext : {"", "-wal", "-shm"}) std::filesystem::remove(db + ext);
    DaemonProcess d(dir, (dir / "bench.toml").string(), db);
    ASSERT_TRUE(d.running()) << d.stderrText();
    int run = startRun(d, c.sets);
    json r = waitEnded(d, run);
    EXPECT_EQ(r["state"], "completed") << c.reason << ": " << r.dump();
    EXPECT_EQ(r["stop_reason"], c.reason);
    // The stop is an event naming the reason and its cycle.
    bool stop_event = false;
    for (const auto& e : r["events"]) {
      if (e["kind"] == "stop") {
        stop_event = e["detail"].get<std::string>().find(c.reason + " at cycle " +
                                                         std::to_string(lastCycle(db, run))) == 0;
      }
    }
    EXPECT_TRUE(stop_event) << r["events"].dump();
    expectContiguous(db, run);
    EXPECT_EQ(r["results"]["cycles_completed"]["measured"], lastCycle(db, run));
    std::string id = std::to_string(run);
    if (c.reason == "force_drop") {
      // The rule, recomputed from the stored rows: the reference is the mean of cycles 1..10; the run stopped
      // at the first cycle whose last 3 cycles were all below 90 % of it.
      double ref = static_cast<double>(scalar(db,
                                              "SELECT CAST(avg(charge_force_n) * 1e6 AS INTEGER) FROM cycles "
                                              "WHERE run_id=" +
                                                  id + " AND cycle BETWEEN 1 AND 10")) /
                   1e6;
      std::string below = "charge_force_n < " + std::to_string(0.9 * ref);
      std::int64_t first_stop = scalar(db, "SELECT min(c.cycle) FROM cycles c WHERE c.run_id=" + id +
                                               " AND c.cycle >= 10 AND (SELECT count(*) "
                                               "FROM cycles p WHERE p.run_id=c.run_id AND p.cycle BETWEEN "
                                               "c.cycle-2 AND c.cycle AND p.cycle >= 1 "
                                               "AND p." +
                                               below + ") = 3");
      EXPECT_EQ(first_stop, lastCycle(db, run));
      EXPECT_GE(r["results"]["charge_force_drop_pct"]["measured"].get<double>(), 10.0);
      EXPECT_EQ(scalar(db, "SELECT count(*) FROM cycles WHERE run_id=" + id + " AND snapped=0"), 0);
    }
    if (c.reason == "no_snap") {
      EXPECT_EQ(scalar(db, "SELECT snapped FROM cycles WHERE run_id=" + id + " ORDER BY cycle DESC LIMIT 1"),
                0);
      EXPECT_EQ(scalar(db, "SELECT count(*) FROM cycles WHERE run_id=" + id + " AND snapped=0"), 1);
    }
    if (c.reason == "break") {
      // Past the lost snap (stop off), until the charge force fell below 20 % of the predicted one.
      EXPECT_GT(scalar(db, "SELECT count(*) FROM cycles WHERE run_id=" + id + " AND snapped=0"), 0);
    }
    if (c.reason == "cycles_done") {
      EXPECT_EQ(lastCycle(db, run), 25);
    }
    EXPECT_EQ(text(db, "PRAGMA integrity_check"), "ok");
  }
}

TEST(Durability, AKilledRunResumesWithoutAGapOrADuplicateCycle) {
  auto dir = tempDir("dur-resume");
  std::string db = (dir / "bench.db").string();
  writeFile(dir / "bench.toml", configWith({{"fatigue_life_cycles", "0"}}));
  int run = 0;
  std::int64_t killed_at = 0;
  {
    DaemonProcess d(dir, (dir / "bench.toml").string(), db);
    ASSERT_TRUE(d.running()) << d.stderrText();
    run = startRun(d, "--set cycles=1000000");
    for (int i = 0; i < 400 && lastCycle(db, run) < 60; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    d.stop(SIGKILL);
    killed_at = lastCycle(db, run);
  }
  ASSERT_GE(killed_at, 60);
  std::int64_t resumed_from = 0;
  {
    DaemonProcess d(dir, (dir / "bench.toml").string(), db);
    ASSERT_TRUE(d.running()) << d.stderrText();
    json r = json::parse(d.cli("show " + std::to_string(run) + " --json").out);
    EXPECT_EQ(r["state"], "interrupted");
    EXPECT_TRUE(r["resumable"].get<bool>());
    resumed_from = r["cycles"]["last_completed"];
    // What was observed up to the last stored cycle is reported (restored from its checkpoint).
    EXPECT_EQ(r["results"]["cycles_completed"]["measured"], resumed_from);
    EXPECT_TRUE(r["results"]["reference_charge_force_n"]["measured"].is_number());
    EXPECT_GE(resumed_from, killed_at);  // what was committed before the kill
    EXPECT_NE(r["error"].get<std::string>().find("last completed cycle " + std::to_string(resumed_from)),
              std::string::npos)
        << r["error"];
    httplib::Client client(d.url());
    client.set_bearer_token_auth(readToken(db + ".token"));
    auto res = client.Post("/api/v1/runs/" + std::to_string(run) + "/resume", "{}", "application/json");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200) << res->body;
    for (int i = 0; i < 400 && lastCycle(db, run) < resumed_from + 40; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    EXPECT_GE(lastCycle(db, run), resumed_from + 40);
    // A second resume while it runs is refused.
    res = client.Post("/api/v1/runs/" + std::to_string(run) + "/resume", "{}", "application/json");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 409);
    d.stop(SIGKILL);
  }
  expectContiguous(db, run);
  // Killed again; this time the bench resumes it by itself at start.
  std::int64_t second = lastCycle(db, run);
  writeFile(dir / "auto.toml", configWith({{"fatigue_life_cycles", "0"}}));
  std::string autocfg = readFile(dir / "auto.toml");
  autocfg.replace(autocfg.find("[bench]\n"), 8, "[bench]\nresume_interrupted = true\n");
  writeFile(dir / "auto.toml", autocfg);
  {
    DaemonProcess d(dir, (dir / "auto.toml").string(), db);
    ASSERT_TRUE(d.running()) << d.stderrText();
    for (int i = 0; i < 400 && lastCycle(db, run) < second + 20; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    EXPECT_GE(lastCycle(db, run), second + 20);
    auto abort = d.cli("abort " + std::to_string(run));
    EXPECT_EQ(abort.exit_code, 0) << abort.out;
    json r = waitEnded(d, run);
    EXPECT_EQ(r["state"], "aborted");
    int resumes = 0, contacts = 0;
    for (const auto& e : r["events"]) {
      resumes += e["kind"] == "resume";
      contacts += e["kind"] == "contact";
      if (e["kind"] == "resume") {
        EXPECT_NE(e["detail"].get<std::string>().find("s down"), std::string::npos);
      }
    }
    EXPECT_EQ(resumes, 2);
    EXPECT_EQ(contacts, 3);  // re-approached each time
  }
  expectContiguous(db, run);
  EXPECT_EQ(text(db, "PRAGMA integrity_check"), "ok");
  // The cycle in progress at each kill was discarded as a cycle: its raw samples (if kept) are marked.
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM samples WHERE run_id=" + std::to_string(run) +
                           " AND discarded=1 AND cycle <= (SELECT max(cycle) FROM cycles WHERE run_id=" +
                           std::to_string(run) + ") AND cycle NOT IN (" + std::to_string(resumed_from + 1) +
                           "," + std::to_string(second + 1) + ")"),
            0);
}
