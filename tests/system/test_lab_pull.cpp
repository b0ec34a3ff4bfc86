// Pulling from the lab database against a real PostgreSQL 15 (tests/fixtures/postgres_server.h): two
// simulated benches share specimens and a lab-wide calibration, a label registered on both is reported and
// refused and then resolved by a relabel, a specimen edited on its bench reaches the other, specimens are
// registered lab-wide, one bench fetches the other's runs and fits one calibration from both benches' runs
// that both then predict with, and bad requests change nothing. Skipped, with the reason, where the server
// cannot be started.
#include <gtest/gtest.h>
#include <httplib.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tests/fixtures/postgres_server.h"
#include "tests/system/daemon_process.h"
#include "tests/system/lab_helpers.h"

using json = nlohmann::json;
using namespace metabench::testing;

namespace {

// The benches push and pull only when asked (`lab push`), so that what each has seen is under the test's
// control: a bench that is "offline" is one that has not been asked.
LabBench startBench(const std::string& name, const std::string& id, const std::string& url) {
  return startLabBench(name, "simulated", id, url, "summary", "3600");
}

void pushPull(LabBench& b) {
  auto push = b.daemon->cli("lab push --timeout 60");
  ASSERT_EQ(push.exit_code, 0) << push.out << b.daemon->stderrText();
}

// The bench's specimen of this label, from `specimen list --json` (null when it has none).
json specimenLabelled(DaemonProcess& d, const std::string& label) {
  auto list = d.cli("specimen list --json");
  EXPECT_EQ(list.exit_code, 0) << list.out;
  json found;
  int count = 0;
  const json all = json::parse(list.out);
  for (const auto& s : all["specimens"])
    if (s["label"] == label) found = s, ++count;
  EXPECT_LE(count, 1) << "label " << label << " twice on one bench";
  return found;
}

// GET of the daemon's API with its token; the status and the JSON body.
std::pair<int, json> apiGet(const LabBench& b, const std::string& path) {
  httplib::Client http("127.0.0.1", b.daemon->port());
  http.set_read_timeout(30, 0);
  auto r = http.Get(("/api/v1" + path).c_str(), {{"Authorization", "Bearer " + readToken(b.db + ".token")}});
  if (!r) return {0, json()};
  return {r->status, json::parse(r->body, nullptr, false)};
}

int runSpring(DaemonProcess& d, const std::string& specimen) {
  auto run = d.cli("run spring --specimen " + specimen + " --wait --json");
  EXPECT_EQ(run.exit_code, 0) << run.out;
  return run.exit_code == 0 ? json::parse(run.out)["id"].get<int>() : 0;
}

// A bench that samples = "all" and pushes and pulls only when asked; `frame_compliance_mm_per_n` replaces the
// shipped config's load-frame compliance (the one every deflection subtracts) when not empty.
LabBench startFetchBench(const std::string& name, const std::string& id, const std::string& url,
                         const std::string& samples, const std::string& frame_compliance_mm_per_n = "") {
  LabBench b;
  b.dir = tempDir(name);
  b.db = (b.dir / "bench.db").string();
  std::string config = labConfig("simulated", id, url, samples, "3600");
  if (!frame_compliance_mm_per_n.empty()) {
    const std::string shipped = "frame_compliance_mm_per_n = 0.002";
    config.replace(config.find(shipped), shipped.size(),
                   "frame_compliance_mm_per_n = " + frame_compliance_mm_per_n);
  }
  writeFile(b.dir / "bench.toml", config);
  b.daemon = std::make_unique<DaemonProcess>(b.dir, (b.dir / "bench.toml").string(), b.db);
  return b;
}

// Registers a spring of batch `batch` with one geometry and runs it; returns the run id.
int springRun(DaemonProcess& d, const std::string& label, const std::string& batch, const std::string& set) {
  auto add = d.cli("specimen add --type bistable_spring --label " + label + " --material PLA --batch " +
                   batch + " --set " + set + " --json");
  EXPECT_EQ(add.exit_code, 0) << add.out;
  if (add.exit_code != 0) return 0;
  return runSpring(d, json::parse(add.out)["id"].dump());
}

double result(const json& run, const std::string& name, const char* source) {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

std::string joined(const std::vector<int>& ids, const char* separator) {
  std::string out;
  for (int id : ids) out += (out.empty() ? "" : separator) + std::to_string(id);
  return out;
}

// What a bench database holds, to tell that a refused request changed nothing.
std::string contents(const std::string& db) {
  return text(
      db,
      "SELECT (SELECT count(*) FROM runs) || ':' || (SELECT count(*) FROM samples) || ':' || (SELECT "
      "count(*) FROM results) || ':' || (SELECT count(*) FROM events) || ':' || (SELECT count(*) FROM "
      "specimens)");
}

}  // namespace

TEST(LabPull, ASpecimenOfOneBenchRunsOnTheOtherAndALabCalibrationIsUsedThere) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("pull_share");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  auto a = startBench("pull-a", "bench-a", url);
  auto b = startBench("pull-b", "bench-b", url);
  ASSERT_TRUE(a.daemon->running()) << a.daemon->stderrText();
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();

  // Registered and run on A; B pulls it, with its origin.
  const int on_a = addSpring(*a.daemon, "P1", "B7");
  ASSERT_GT(runSpring(*a.daemon, std::to_string(on_a)), 0);
  pushPull(a);
  pushPull(b);
  const json pulled = specimenLabelled(*b.daemon, "P1");
  ASSERT_TRUE(pulled.is_object()) << "B did not pull P1";
  ASSERT_TRUE(pulled["origin"].is_object()) << pulled.dump();
  EXPECT_EQ(pulled["origin"]["bench"], "bench-a");
  EXPECT_EQ(pulled["origin"]["local_id"], on_a);
  const std::int64_t global = pulled["origin"]["global_id"];
  EXPECT_EQ(pg->psql("pull_share", "SELECT global_id FROM specimens WHERE bench = 'bench-a' AND local_id = " +
                                       std::to_string(on_a)),
            std::to_string(global));
  auto shown = b.daemon->cli("specimen show " + pulled["id"].dump());
  EXPECT_NE(shown.out.find("registered on bench 'bench-a' as specimen " + std::to_string(on_a)),
            std::string::npos)
      << shown.out;

  // B runs it (by label), and the lab sees both benches' runs of the one specimen; it is not pushed back.
  ASSERT_GT(runSpring(*b.daemon, "P1"), 0);
  pushPull(b);
  EXPECT_EQ(pgCount(*pg, "pull_share", "SELECT count(*) FROM specimens WHERE label = 'P1'"), 1);
  EXPECT_EQ(
      pg->psql("pull_share",
               "SELECT string_agg(DISTINCT bench, ',') || ':' || count(*) || ':' || min(label) FROM lab_runs "
               "WHERE specimen_global_id = " +
                   std::to_string(global)),
      "bench-a,bench-b:2:P1");
  EXPECT_EQ(pg->psql("pull_share",
                     "SELECT runs || ':' || array_to_string(benches, ',') FROM runs_per_batch WHERE "
                     "batch = 'B7'"),
            "2:bench-a,bench-b");
  // The lab-wide list through B's daemon: every bench's specimens, with their bench.
  auto lab_list = b.daemon->cli("specimen list --lab --json");
  ASSERT_EQ(lab_list.exit_code, 0) << lab_list.out;
  std::set<std::string> benches;
  const json lab_specimens = json::parse(lab_list.out);
  for (const auto& s : lab_specimens["specimens"]) benches.insert(s["bench"].get<std::string>());
  EXPECT_EQ(benches, (std::set<std::string>{"bench-a"}));  // B registered none of its own

  // A calibration fitted on A from three springs of batch B8, activated lab-wide.
  const std::vector<std::string> geometry = {"arm_angle_deg=20", "arm_angle_deg=30", "arm_angle_deg=40"};
  std::string runs;
  for (std::size_t i = 0; i < geometry.size(); ++i) {
    auto add = a.daemon->cli("specimen add --type bistable_spring --label C" + std::to_string(i) +
                             " --material PLA --batch B8 --set " + geometry[i] + " --json");
    ASSERT_EQ(add.exit_code, 0) << add.out;
    const int run = runSpring(*a.daemon, json::parse(add.out)["id"].dump());
    runs += (runs.empty() ? "" : ",") + std::to_string(run);
  }
  auto cal = a.daemon->cli("calibrate --model bit-cell --runs " + runs + " --params modulus_factor --json");
  ASSERT_EQ(cal.exit_code, 0) << cal.out;
  const int cal_id = json::parse(cal.out)["id"];
  auto activate = a.daemon->cli("calibration activate " + std::to_string(cal_id) + " --lab --json");
  ASSERT_EQ(activate.exit_code, 0) << activate.out;
  EXPECT_EQ(json::parse(activate.out)["lab_state"], "active");

  // B pulls it and predicts a run of its own specimen of that scope with it; the run names it.
  pushPull(b);
  const int d1 = addSpring(*b.daemon, "D1", "B8");
  const int on_b = runSpring(*b.daemon, std::to_string(d1));
  ASSERT_GT(on_b, 0);
  auto run_b = json::parse(b.daemon->cli("show " + std::to_string(on_b) + " --json").out);
  ASSERT_TRUE(run_b["calibration_id"].is_number()) << run_b.dump();
  ASSERT_TRUE(run_b["calibration_origin"].is_object()) << run_b.dump();
  EXPECT_EQ(run_b["calibration_origin"]["bench"], "bench-a");
  EXPECT_EQ(run_b["calibration_origin"]["local_id"], cal_id);
  auto copy =
      json::parse(b.daemon->cli("calibration show " + run_b["calibration_id"].dump() + " --json").out);
  EXPECT_EQ(copy["lab_state"], "active") << copy.dump();
  EXPECT_EQ(copy["params"]["modulus_factor"]["value"],
            json::parse(cal.out)["params"]["modulus_factor"]["value"]);
  // The copy is not pushed back as a calibration of B's.
  pushPull(b);
  EXPECT_EQ(pgCount(*pg, "pull_share", "SELECT count(*) FROM calibrations WHERE bench = 'bench-b'"), 0);
  auto lab_cals = json::parse(b.daemon->cli("calibration list --lab --json").out)["calibrations"];
  ASSERT_EQ(lab_cals.size(), 1u) << lab_cals.dump();
  EXPECT_EQ(lab_cals[0]["bench"], "bench-a");
  EXPECT_EQ(lab_cals[0]["lab_state"], "active");

  // Retired lab-wide (from B, naming its copy): B's next run is predicted with the nominal model again.
  auto retire = b.daemon->cli("calibration retire " + run_b["calibration_id"].dump() + " --lab --json");
  ASSERT_EQ(retire.exit_code, 0) << retire.out;
  EXPECT_EQ(
      pg->psql("pull_share", "SELECT lab_state FROM calibrations WHERE bench = 'bench-a' AND local_id = " +
                                 std::to_string(cal_id)),
      "retired");
  const int after = runSpring(*b.daemon, std::to_string(d1));
  auto run_after = json::parse(b.daemon->cli("show " + std::to_string(after) + " --json").out);
  EXPECT_TRUE(run_after["calibration_id"].is_null()) << run_after.dump();
}

TEST(LabPull, ALabelRegisteredOnTwoBenchesIsReportedAndRefusedNotMerged) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("pull_conflict");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  auto a = startBench("conflict-a", "bench-a", url);
  auto b = startBench("conflict-b", "bench-b", url);
  ASSERT_TRUE(a.daemon->running()) << a.daemon->stderrText();
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  // Both register X1 before either has pushed (offline from each other).
  const int xa = addSpring(*a.daemon, "X1", "B9");
  const int xb = addSpring(*b.daemon, "X1", "B9");
  pushPull(a);
  pushPull(b);
  pushPull(a);
  EXPECT_EQ(pgCount(*pg, "pull_conflict", "SELECT count(*) FROM specimens WHERE label = 'X1'"), 2);
  EXPECT_EQ(
      pg->psql("pull_conflict", "SELECT array_to_string(benches, ',') FROM lab_conflicts WHERE label = 'X1'"),
      "bench-a,bench-b");

  for (auto [bench, mine, other, other_id] :
       {std::tuple{&a, xa, "bench-b", xb}, std::tuple{&b, xb, "bench-a", xa}}) {
    // The local specimen stays; the other is not pulled; status lists the conflict.
    const json local = specimenLabelled(*bench->daemon, "X1");
    ASSERT_TRUE(local.is_object());
    EXPECT_EQ(local["id"], mine);
    EXPECT_TRUE(local["origin"].is_null()) << local.dump();
    auto status = json::parse(bench->daemon->cli("lab status --json").out);
    ASSERT_EQ(status["conflicts"].size(), 1u) << status.dump();
    EXPECT_EQ(status["conflicts"][0]["label"], "X1");
    EXPECT_EQ(status["conflicts"][0]["other_bench"], other);
    EXPECT_EQ(status["conflicts"][0]["other_local_id"], other_id);
    auto text = bench->daemon->cli("lab status");
    EXPECT_NE(text.out.find("CONFLICT label 'X1'"), std::string::npos) << text.out;
    // The log (the daemon's stdout) names both benches.
    const std::string log = readFile(bench->dir / "daemon.out") + bench->daemon->stderrText();
    EXPECT_NE(log.find("specimen label 'X1' conflicts: bench '" + std::string(other) + "'"),
              std::string::npos)
        << log;
    // Named by label the specimen is refused, naming both; by id it runs.
    auto refused = bench->daemon->cli("run spring --specimen X1 2>&1");
    EXPECT_NE(refused.exit_code, 0) << refused.out;
    EXPECT_NE(refused.out.find("ambiguous"), std::string::npos) << refused.out;
    EXPECT_NE(refused.out.find(std::string("bench '") + other + "'"), std::string::npos) << refused.out;
    EXPECT_EQ(scalar(bench->db, "SELECT count(*) FROM runs"), 0);
  }
  EXPECT_GT(runSpring(*b.daemon, std::to_string(xb)), 0);
  auto lab_list = json::parse(a.daemon->cli("specimen list --lab --json").out)["specimens"];
  ASSERT_EQ(lab_list.size(), 2u) << lab_list.dump();
  EXPECT_TRUE(lab_list[0]["conflict"].get<bool>());
}

TEST(LabPull, LabWideSpecimensAndTheRefusals) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("pull_import");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  auto a = startBench("import-a", "bench-a", url);
  ASSERT_TRUE(a.daemon->running()) << a.daemon->stderrText();
  writeFile(a.dir / "lab.csv",
            "label,type,material,batch,arm_angle_deg\nL1,bistable_spring,PLA,B5,25\n"
            "L2,bistable_spring,PLA,B5,30\n");
  const std::string csv = (a.dir / "lab.csv").string();
  auto imported = runCommand(cliPath() + " lab specimen import " + csv + " --json --url '" + url + "'");
  ASSERT_EQ(imported.exit_code, 0) << imported.out;
  EXPECT_EQ(json::parse(imported.out)["specimens"].size(), 2u);
  EXPECT_EQ(pg->psql("pull_import",
                     "SELECT string_agg(label, ',' ORDER BY label) FROM specimens WHERE bench = 'lab'"),
            "L1,L2");
  // Again: every label is in use, nothing is written.
  auto again = runCommand(cliPath() + " lab specimen import " + csv + " --url '" + url + "' 2>&1");
  EXPECT_EQ(again.exit_code, 1) << again.out;
  EXPECT_NE(again.out.find("labels in use in the lab; nothing was imported"), std::string::npos) << again.out;
  EXPECT_EQ(pgCount(*pg, "pull_import", "SELECT count(*) FROM specimens"), 2);

  // The bench pulls them, marked lab-wide, and runs one.
  pushPull(a);
  const json l1 = specimenLabelled(*a.daemon, "L1");
  ASSERT_TRUE(l1.is_object());
  EXPECT_EQ(l1["origin"]["bench"], "lab");
  EXPECT_DOUBLE_EQ(l1["params"]["arm_angle_deg"].get<double>(), 25.0);
  ASSERT_GT(runSpring(*a.daemon, "L1"), 0);
  pushPull(a);
  EXPECT_EQ(
      pg->psql("pull_import", "SELECT label || ':' || specimen_bench FROM lab_runs WHERE bench = 'bench-a'"),
      "L1:lab");

  // Unknown ids, a load-frame calibration, a bench without [lab], and a server that is down.
  auto unknown = a.daemon->cli("calibration activate 999 --lab 2>&1");
  EXPECT_NE(unknown.exit_code, 0);
  EXPECT_NE(unknown.out.find("no calibration 999"), std::string::npos) << unknown.out;
  auto plain = startSimBench("import-nolab");
  ASSERT_TRUE(plain.daemon->running()) << plain.daemon->stderrText();
  for (const char* cmd : {"specimen list --lab", "calibration list --lab"}) {
    auto r = plain.daemon->cli(std::string(cmd) + " 2>&1");
    EXPECT_NE(r.exit_code, 0) << cmd;
    EXPECT_NE(r.out.find("no [lab]"), std::string::npos) << cmd << ": " << r.out;
  }
  const std::int64_t before = scalar(a.db, "SELECT count(*) FROM specimens");
  pg->stop("fast");
  auto down = a.daemon->cli("specimen list --lab 2>&1");
  EXPECT_NE(down.exit_code, 0);
  EXPECT_NE(down.out.find("lab database"), std::string::npos) << down.out;
  auto down_import = runCommand(cliPath() + " lab specimen import " + csv + " --url '" + url + "' 2>&1");
  EXPECT_EQ(down_import.exit_code, 3) << down_import.out;
  pg->start();
  EXPECT_EQ(scalar(a.db, "SELECT count(*) FROM specimens"), before);
  // A bad CSV is refused before anything is sent.
  writeFile(a.dir / "bad.csv", "label,type,nosuch_param\nB1,bistable_spring,3\n");
  auto bad = runCommand(cliPath() + " lab specimen import " + (a.dir / "bad.csv").string() + " --url '" +
                        url + "' 2>&1");
  EXPECT_EQ(bad.exit_code, 2) << bad.out;
  EXPECT_EQ(pgCount(*pg, "pull_import", "SELECT count(*) FROM specimens"), 2);
}

TEST(LabPull, ACalibrationFittedFromBothBenchesRunsIsUsedByBoth) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("fetch_both");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  // A subtracts the true load-frame compliance of the simulated world ([world] 0.0035 mm/N), B the shipped
  // config's 0.002 mm/N: each bench's frame calibration belongs to its own runs.
  auto a = startFetchBench("fetch-a", "bench-a", url, "all", "0.0035");
  auto b = startFetchBench("fetch-b", "bench-b", url, "all");
  ASSERT_TRUE(a.daemon->running()) << a.daemon->stderrText();
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();

  // Springs of one batch, of different geometry, three run on each bench.
  const std::vector<std::string> on_a_set = {"arm_angle_deg=20", "arm_angle_deg=30", "arm_angle_deg=40"};
  const std::vector<std::string> on_b_set = {"arm_angle_deg=25", "arm_angle_deg=35",
                                             "arm_angle_deg=30 --set thickness_mm=0.16"};
  std::vector<int> runs_a, runs_b;
  for (std::size_t i = 0; i < 3; ++i) {
    runs_a.push_back(springRun(*a.daemon, "FA" + std::to_string(i), "F1", on_a_set[i]));
    runs_b.push_back(springRun(*b.daemon, "FB" + std::to_string(i), "F1", on_b_set[i]));
  }
  for (int id : runs_a) ASSERT_GT(id, 0);
  for (int id : runs_b) ASSERT_GT(id, 0);
  pushPull(a);
  pushPull(b);

  // B fetches A's runs by their lab-wide ids.
  std::vector<int> globals;
  for (int id : runs_a)
    globals.push_back(static_cast<int>(
        pgCount(*pg, "fetch_both",
                "SELECT global_id FROM runs WHERE bench = 'bench-a' AND local_id = " + std::to_string(id))));
  const std::string before_fetch = contents(b.db);
  auto fetch = b.daemon->cli("lab fetch " + joined(globals, " ") + " --json");
  ASSERT_EQ(fetch.exit_code, 0) << fetch.out << b.daemon->stderrText();
  const json fetched = json::parse(fetch.out);
  ASSERT_EQ(fetched["fetched"].size(), 3u) << fetched.dump();
  EXPECT_EQ(fetched["already"].size(), 0u);
  std::vector<int> copies(3, 0);
  for (const json& f : fetched["fetched"]) {
    // A's run of this copy (in lab-wide id order: a push gives the newest of a batch the lowest id).
    const auto it = std::find(runs_a.begin(), runs_a.end(), f["local_id"].get<int>());
    ASSERT_NE(it, runs_a.end()) << f.dump();
    const std::size_t i = static_cast<std::size_t>(it - runs_a.begin());
    EXPECT_EQ(f["global_id"], globals[i]);
    EXPECT_EQ(f["bench"], "bench-a");
    const int copy = f["run"];
    copies[i] = copy;
    const json shown = json::parse(b.daemon->cli("show " + std::to_string(copy) + " --json").out);
    EXPECT_EQ(shown["source"], "lab");
    EXPECT_EQ(shown["state"], "completed");
    ASSERT_TRUE(shown["origin"].is_object()) << shown.dump();
    EXPECT_EQ(shown["origin"]["bench"], "bench-a");
    EXPECT_EQ(shown["origin"]["local_id"], runs_a[i]);
    EXPECT_EQ(shown["origin"]["global_id"], globals[i]);
    // On B's copy of A's specimen.
    const json specimen = specimenLabelled(*b.daemon, "FA" + std::to_string(i));
    ASSERT_TRUE(specimen.is_object());
    EXPECT_EQ(shown["specimen"], specimen["id"]);
    EXPECT_EQ(specimen["origin"]["bench"], "bench-a");
    // Every sample as A recorded it: its deflections carry A's frame compliance, not B's.
    const std::string a_run = std::to_string(runs_a[i]), b_run = std::to_string(copy);
    const std::string digest =
        "SELECT count(*) || ':' || printf('%.9f', sum(deflection_mm * force_n)) || ':' || printf('%.9f', "
        "sum(t_s + position_mm)) FROM samples WHERE run_id = ";
    EXPECT_EQ(text(b.db, digest + b_run), text(a.db, digest + a_run));
    EXPECT_GT(scalar(b.db, "SELECT count(*) FROM samples WHERE run_id = " + b_run), 100);
    EXPECT_EQ(
        text(b.db, "SELECT json_extract(plan, '$.frame_compliance_mm_per_n') FROM runs WHERE id = " + b_run),
        "0.0035");
    EXPECT_EQ(
        result(shown, "charge_force_n", "measured"),
        result(json::parse(a.daemon->cli("show " + a_run + " --json").out), "charge_force_n", "measured"));
  }
  EXPECT_NE(contents(b.db), before_fetch);
  // `runs` marks where each ran; fetching again (by id or by label) copies nothing.
  auto listed = b.daemon->cli("runs");
  EXPECT_NE(listed.out.find("bench-a"), std::string::npos) << listed.out;
  const std::string after_fetch = contents(b.db);
  auto again = b.daemon->cli("lab fetch " + joined(globals, " ") + " --json");
  ASSERT_EQ(again.exit_code, 0) << again.out;
  EXPECT_EQ(json::parse(again.out)["fetched"].size(), 0u);
  EXPECT_EQ(json::parse(again.out)["already"].size(), 3u);
  auto by_label = b.daemon->cli("lab fetch --specimen FA1 --json");
  ASSERT_EQ(by_label.exit_code, 0) << by_label.out;
  EXPECT_EQ(json::parse(by_label.out)["already"].size(), 1u);
  EXPECT_EQ(json::parse(by_label.out)["already"][0]["run"], copies[1]);
  EXPECT_EQ(contents(b.db), after_fetch);
  // Never pushed back as B's own: the lab holds B's three runs and their samples only.
  pushPull(b);
  EXPECT_EQ(pgCount(*pg, "fetch_both", "SELECT count(*) FROM runs WHERE bench = 'bench-b'"), 3);
  EXPECT_EQ(
      pgCount(*pg, "fetch_both", "SELECT count(DISTINCT run_local_id) FROM samples WHERE bench = 'bench-b'"),
      3);
  EXPECT_EQ(pgCount(*pg, "fetch_both",
                    "SELECT count(*) FROM results WHERE bench = 'bench-b' AND run_local_id IN (" +
                        joined(copies, ",") + ")"),
            0);

  // B fits one calibration from both benches' runs.
  std::vector<int> both = runs_b;
  both.insert(both.end(), copies.begin(), copies.end());
  auto cal = b.daemon->cli("calibrate --model bit-cell --runs " + joined(both, ",") +
                           " --params modulus_factor,loss_factor --json");
  ASSERT_EQ(cal.exit_code, 0) << cal.out;
  const json c = json::parse(cal.out);
  const int cal_id = c["id"];
  EXPECT_EQ(c["scope"]["batch"], "F1");
  ASSERT_EQ(c["fit"]["per_run"].size(), 6u) << c["fit"].dump();
  std::set<int> fitted;
  for (const auto& r : c["fit"]["per_run"]) {
    fitted.insert(r["run"].get<int>());
    EXPECT_LT(r["rms_after"].get<double>(), r["rms_before"].get<double>()) << r.dump();
  }
  EXPECT_EQ(fitted, std::set<int>(both.begin(), both.end()));
  // Toward the simulated batch ([world] modulus 1.15, walls 2 % thick: forces about 1.15 * 1.02^3 = 1.22 of
  // nominal; loss 0.17) from the nominal model (1, no loss).
  const double modulus = c["params"]["modulus_factor"]["value"], loss = c["params"]["loss_factor"]["value"];
  std::cout << "fitted from both benches: modulus_factor " << modulus << ", loss_factor " << loss
            << ", residual " << c["residual"]["before"] << " -> " << c["residual"]["after"] << " N\n";
  EXPECT_NEAR(modulus, 1.15 * std::pow(1.02, 3), 0.06);
  EXPECT_NEAR(loss, 0.17, 0.03);
  EXPECT_LT(c["residual"]["after"].get<double>(), 0.3 * c["residual"]["before"].get<double>());

  // Activated lab-wide; A pulls it.
  auto activate = b.daemon->cli("calibration activate " + std::to_string(cal_id) + " --lab --json");
  ASSERT_EQ(activate.exit_code, 0) << activate.out;
  pushPull(a);

  // A run on each bench of a new spring of the batch is predicted with it and names it.
  const int new_a = springRun(*a.daemon, "FA9", "F1", "arm_angle_deg=28");
  const int new_b = springRun(*b.daemon, "FB9", "F1", "arm_angle_deg=32");
  ASSERT_GT(new_a, 0);
  ASSERT_GT(new_b, 0);
  const json run_a = json::parse(a.daemon->cli("show " + std::to_string(new_a) + " --json").out);
  const json run_b = json::parse(b.daemon->cli("show " + std::to_string(new_b) + " --json").out);
  ASSERT_TRUE(run_a["calibration_origin"].is_object()) << run_a.dump();
  EXPECT_EQ(run_a["calibration_origin"]["bench"], "bench-b");
  EXPECT_EQ(run_a["calibration_origin"]["local_id"], cal_id);
  EXPECT_EQ(run_b["calibration_id"], cal_id);
  for (auto [d, run] : {std::pair{&a, run_a}, std::pair{&b, run_b}}) {
    // The same run predicted with the nominal model, for comparison.
    const std::string id = run["id"].dump();
    auto nominal = d->daemon->cli("repredict " + id + " --calibration none --json");
    ASSERT_EQ(nominal.exit_code, 0) << nominal.out;
    const json again_shown = json::parse(d->daemon->cli("show " + id + " --json").out);
    const double measured = result(run, "charge_force_n", "measured");
    const double calibrated = result(run, "charge_force_n", "predicted");
    const double plain = again_shown["repredictions"]["0"]["charge_force_n"]["value"];
    std::cout << "run " << id << ": charge force measured " << measured << " N, calibrated " << calibrated
              << " N, nominal " << plain << " N\n";
    EXPECT_GT(std::abs(plain - measured) / measured, 0.15);
    EXPECT_LT(std::abs(calibrated - measured), 0.5 * std::abs(plain - measured));
  }
}

TEST(LabPull, FetchRefusalsChangeNothing) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("fetch_bad");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  auto a = startFetchBench("fetchbad-a", "bench-a", url, "all");
  auto b = startFetchBench("fetchbad-b", "bench-b", url, "all");
  auto summary = startFetchBench("fetchbad-c", "bench-c", url, "summary");
  for (auto* bench : {&a, &b, &summary}) ASSERT_TRUE(bench->daemon->running()) << bench->daemon->stderrText();
  const int on_a = springRun(*a.daemon, "GA", "G1", "arm_angle_deg=25");
  const int on_c = springRun(*summary.daemon, "GC", "G1", "arm_angle_deg=30");
  const int on_b = springRun(*b.daemon, "GB", "G1", "arm_angle_deg=35");
  ASSERT_GT(on_a, 0);
  ASSERT_GT(on_c, 0);
  ASSERT_GT(on_b, 0);
  pushPull(a);
  pushPull(summary);
  pushPull(b);
  auto global = [&](const std::string& bench, int local) {
    return std::to_string(pgCount(
        *pg, "fetch_bad",
        "SELECT global_id FROM runs WHERE bench = '" + bench + "' AND local_id = " + std::to_string(local)));
  };
  const std::string ga = global("bench-a", on_a), gc = global("bench-c", on_c), gb = global("bench-b", on_b);
  const std::string before = contents(b.db);

  // An unknown lab-wide id, beside a good one: nothing is fetched.
  auto unknown = b.daemon->cli("lab fetch " + ga + " 999999 2>&1");
  EXPECT_NE(unknown.exit_code, 0);
  EXPECT_NE(unknown.out.find("the lab database has no run 999999"), std::string::npos) << unknown.out;
  EXPECT_EQ(contents(b.db), before);
  // A run whose bench pushes summaries only, beside a good one: refused, naming it.
  auto no_samples = b.daemon->cli("lab fetch " + ga + " " + gc + " 2>&1");
  EXPECT_NE(no_samples.exit_code, 0);
  EXPECT_NE(no_samples.out.find("run " + gc + " (bench 'bench-c' run " + std::to_string(on_c) + ")"),
            std::string::npos)
      << no_samples.out;
  EXPECT_NE(no_samples.out.find("samples = \"all\""), std::string::npos) << no_samples.out;
  EXPECT_EQ(contents(b.db), before);
  // The batch selection meets the same run.
  auto batch = b.daemon->cli("lab fetch --batch G1 2>&1");
  EXPECT_NE(batch.exit_code, 0);
  EXPECT_NE(batch.out.find("bench 'bench-c'"), std::string::npos) << batch.out;
  EXPECT_EQ(contents(b.db), before);
  // This bench's own run, and a request that names nothing or two things.
  auto own = b.daemon->cli("lab fetch " + gb + " 2>&1");
  EXPECT_NE(own.exit_code, 0);
  EXPECT_NE(own.out.find("this bench's own run " + std::to_string(on_b)), std::string::npos) << own.out;
  EXPECT_EQ(b.daemon->cli("lab fetch 2>&1").exit_code, 2);
  EXPECT_EQ(b.daemon->cli("lab fetch " + ga + " --batch G1 2>&1").exit_code, 2);
  EXPECT_EQ(contents(b.db), before);

  // A bench without [lab].
  auto plain = startSimBench("fetchbad-nolab");
  ASSERT_TRUE(plain.daemon->running()) << plain.daemon->stderrText();
  const std::string plain_before = contents(plain.db);
  auto nolab = plain.daemon->cli("lab fetch " + ga + " 2>&1");
  EXPECT_NE(nolab.exit_code, 0);
  EXPECT_NE(nolab.out.find("no [lab]"), std::string::npos) << nolab.out;
  EXPECT_EQ(contents(plain.db), plain_before);

  // The server down.
  pg->stop("fast");
  auto down = b.daemon->cli("lab fetch " + ga + " 2>&1");
  EXPECT_NE(down.exit_code, 0);
  EXPECT_NE(down.out.find("lab database"), std::string::npos) << down.out;
  EXPECT_EQ(contents(b.db), before);
  pg->start();

  // Back up, the good run alone is fetched.
  auto good = b.daemon->cli("lab fetch " + ga + " --json");
  ASSERT_EQ(good.exit_code, 0) << good.out;
  EXPECT_EQ(json::parse(good.out)["fetched"].size(), 1u);
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM runs WHERE source = 'lab' AND origin_bench = 'bench-a'"), 1);
}

TEST(LabPull, AnEditOnTheOriginBenchReachesTheOtherBenchAtItsNextPull) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("pull_edit");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  auto a = startBench("edit-a", "bench-a", url);
  auto b = startBench("edit-b", "bench-b", url);
  ASSERT_TRUE(a.daemon->running()) << a.daemon->stderrText();
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();

  const int on_a = addSpring(*a.daemon, "E1", "B1");
  pushPull(a);
  pushPull(b);
  const json copy = specimenLabelled(*b.daemon, "E1");
  ASSERT_TRUE(copy.is_object()) << "B did not pull E1";
  EXPECT_EQ(copy["batch"], "B1");
  // A run on B's copy before the edit: what it recorded stays as it was.
  const int run_b = runSpring(*b.daemon, copy["id"].dump());
  ASSERT_GT(run_b, 0);
  const std::string run_sql =
      "SELECT method_params || '|' || plan || '|' || (SELECT group_concat(name || '=' || "
      "value, ',') FROM results WHERE run_id = " +
      std::to_string(run_b) + ") FROM runs WHERE id = " + std::to_string(run_b);
  const std::string run_before = text(b.db, run_sql);
  const std::string revision_sql =
      "SELECT revision FROM specimens WHERE bench = 'bench-a' AND local_id = " + std::to_string(on_a);
  const std::int64_t revision_before = pgCount(*pg, "pull_edit", revision_sql);

  // Edited on A: batch and notes.
  auto edit = a.daemon->cli("specimen edit " + std::to_string(on_a) +
                            " --batch B2 --notes 'reprinted support' --json");
  ASSERT_EQ(edit.exit_code, 0) << edit.out;
  EXPECT_EQ(json::parse(edit.out)["batch"], "B2");
  EXPECT_EQ(json::parse(edit.out)["material"], "PLA");  // untouched
  pushPull(a);
  EXPECT_GT(pgCount(*pg, "pull_edit", revision_sql), revision_before);
  EXPECT_EQ(pg->psql("pull_edit",
                     "SELECT batch || ':' || notes || ':' || (updated_at > created_at) FROM "
                     "specimens WHERE label = 'E1'"),
            "B2:reprinted support:true");
  // B's copy follows at its next pull; the one row, not a second.
  pushPull(b);
  const json after = specimenLabelled(*b.daemon, "E1");
  ASSERT_TRUE(after.is_object());
  EXPECT_EQ(after["id"], copy["id"]);
  EXPECT_EQ(after["batch"], "B2");
  EXPECT_EQ(after["notes"], "reprinted support");
  EXPECT_EQ(after["params"], copy["params"]);
  EXPECT_EQ(text(b.db, run_sql), run_before);
  EXPECT_EQ(json::parse(b.daemon->cli("lab status --json").out)["pulled"]["specimen_updates"], 1);
  // A pull with nothing new changes nothing.
  pushPull(b);
  EXPECT_EQ(json::parse(b.daemon->cli("lab status --json").out)["pulled"]["specimen_updates"], 1);

  // The copy belongs to A: B may not edit or relabel it; nor may a field runs depend on be edited.
  auto not_owner = b.daemon->cli("specimen edit " + after["id"].dump() + " --notes x 2>&1");
  EXPECT_EQ(not_owner.exit_code, 1) << not_owner.out;
  EXPECT_NE(not_owner.out.find("registered on bench 'bench-a'"), std::string::npos) << not_owner.out;
  auto relabel = b.daemon->cli("specimen relabel " + after["id"].dump() + " E9 2>&1");
  EXPECT_EQ(relabel.exit_code, 1) << relabel.out;
  EXPECT_NE(relabel.out.find("relabel it there"), std::string::npos) << relabel.out;
  auto nothing = a.daemon->cli("specimen edit " + std::to_string(on_a) + " 2>&1");
  EXPECT_EQ(nothing.exit_code, 2) << nothing.out;
  EXPECT_EQ(text(b.db, "SELECT notes FROM specimens WHERE id = " + after["id"].dump()), "reprinted support");
}

TEST(LabPull, AConflictIsRecordedListedAndClearedOnBothBenchesByARelabel) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("pull_relabel");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  auto a = startBench("relabel-a", "bench-a", url);
  auto b = startBench("relabel-b", "bench-b", url);
  ASSERT_TRUE(a.daemon->running()) << a.daemon->stderrText();
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  const int xa = addSpring(*a.daemon, "X1", "B9");
  const int xb = addSpring(*b.daemon, "X1", "B9");
  addSpring(*b.daemon, "Y1", "B9");
  pushPull(a);
  pushPull(b);
  pushPull(a);
  pushPull(b);  // a pass more: nothing new is recorded twice

  for (auto [bench, mine, other, other_id] :
       {std::tuple{&a, xa, "bench-b", xb}, std::tuple{&b, xb, "bench-a", xa}}) {
    // One event per conflict, naming both benches and ids.
    EXPECT_EQ(scalar(bench->db, "SELECT count(*) FROM events WHERE kind = 'lab_conflict' AND run_id = 0"), 1);
    const std::string event = text(bench->db, "SELECT detail FROM events WHERE kind = 'lab_conflict'");
    EXPECT_NE(event.find("bench '" + std::string(other) + "' registered it as specimen " +
                         std::to_string(other_id)),
              std::string::npos)
        << event;
    EXPECT_NE(event.find("this bench has specimen " + std::to_string(mine)), std::string::npos) << event;
    // The CLI and the API list it, with the lab's view.
    auto listed = bench->daemon->cli("lab conflicts --json");
    ASSERT_EQ(listed.exit_code, 0) << listed.out;
    const json l = json::parse(listed.out);
    ASSERT_EQ(l["conflicts"].size(), 1u) << l.dump();
    EXPECT_EQ(l["conflicts"][0]["label"], "X1");
    EXPECT_EQ(l["conflicts"][0]["specimen"], mine);
    EXPECT_EQ(l["conflicts"][0]["other_bench"], other);
    EXPECT_EQ(l["conflicts"][0]["other_local_id"], other_id);
    ASSERT_EQ(l["lab"]["labels"].size(), 1u) << l.dump();
    EXPECT_EQ(l["lab"]["labels"][0]["benches"], json({"bench-a", "bench-b"}));
    auto [status, api] = apiGet(*bench, "/lab/conflicts");
    EXPECT_EQ(status, 200);
    EXPECT_EQ(api["conflicts"], l["conflicts"]);
    auto human = bench->daemon->cli("lab conflicts");
    EXPECT_NE(human.out.find("CONFLICT label 'X1'"), std::string::npos) << human.out;
  }

  // A's X1 is relabelled: not to a label in use here (Y1, pulled from B), in the lab (Z1, which B has pushed
  // and A not pulled yet), or a number.
  addSpring(*b.daemon, "Z1", "B9");
  pushPull(b);
  for (auto [label, why] :
       {std::pair{"X1", "labelled 'X1' already"}, std::pair{"Y1", "on this bench"},
        std::pair{"Z1", "of bench 'bench-b' in the lab database"}, std::pair{"42", "is a number"}}) {
    auto refused = a.daemon->cli("specimen relabel " + std::to_string(xa) + " " + label + " 2>&1");
    EXPECT_NE(refused.exit_code, 0) << label;
    EXPECT_NE(refused.out.find(why), std::string::npos) << refused.out;
  }
  auto relabel = a.daemon->cli("specimen relabel " + std::to_string(xa) + " X2 --json");
  ASSERT_EQ(relabel.exit_code, 0) << relabel.out;
  EXPECT_EQ(json::parse(relabel.out)["label"], "X2");
  EXPECT_TRUE(json::parse(relabel.out)["pushed"].get<bool>()) << relabel.out;
  EXPECT_EQ(pg->psql("pull_relabel", "SELECT label FROM specimens WHERE bench = 'bench-a' AND local_id = " +
                                         std::to_string(xa)),
            "X2");
  pushPull(b);
  pushPull(a);

  // Gone on both benches and in the lab; each has pulled the other's specimen.
  EXPECT_EQ(pg->psql("pull_relabel", "SELECT count(*) FROM lab_conflicts"), "0");
  for (auto* bench : {&a, &b}) {
    EXPECT_EQ(scalar(bench->db, "SELECT count(*) FROM lab_conflicts"), 0);
    const json l = json::parse(bench->daemon->cli("lab conflicts --json").out);
    EXPECT_TRUE(l["conflicts"].empty()) << l.dump();
    EXPECT_TRUE(l["lab"]["labels"].empty()) << l.dump();
    EXPECT_EQ(scalar(bench->db, "SELECT count(*) FROM events WHERE kind = 'lab_conflict_cleared'"), 1);
  }
  const json x1_on_a = specimenLabelled(*a.daemon, "X1");
  ASSERT_TRUE(x1_on_a.is_object());
  EXPECT_EQ(x1_on_a["origin"]["bench"], "bench-b");
  EXPECT_EQ(x1_on_a["origin"]["local_id"], xb);
  const json x2_on_b = specimenLabelled(*b.daemon, "X2");
  ASSERT_TRUE(x2_on_b.is_object());
  EXPECT_EQ(x2_on_b["origin"]["bench"], "bench-a");
  EXPECT_EQ(x2_on_b["origin"]["local_id"], xa);
  // And the label names one specimen on each bench again.
  EXPECT_GT(runSpring(*b.daemon, "X1"), 0);
  EXPECT_GT(runSpring(*a.daemon, "X1"), 0);
}
