// Lab replication against a real PostgreSQL 15 (a throwaway server, tests/fixtures/postgres_server.h): the
// lab schema and its refusals, two simulated benches replicating, and a server outage in the middle of a
// run. Skipped, with the reason, where the server cannot be started.
#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <set>
#include <thread>

#include <nlohmann/json.hpp>

#include "daemon/lab/lab_schema.h"
#include "daemon/lab/pg.h"
#include "tests/fixtures/postgres_server.h"
#include "tests/system/daemon_process.h"
#include "tests/system/lab_helpers.h"

using json = nlohmann::json;
using namespace metabench::testing;
namespace lab = metabench::daemon::lab;

namespace {

// Every replicated table of one bench: its rows in the bench database equal its rows in the lab database.
void expectMirrored(PostgresServer& pg, const std::string& labdb, const LabBench& b, const std::string& id) {
  for (const char* t : {"specimens", "runs", "results", "events", "cycles", "calibrations", "samples"}) {
    // Specimens and calibrations pulled from other benches are theirs, not this bench's.
    const bool pulled = std::string(t) == "specimens" || std::string(t) == "calibrations";
    EXPECT_EQ(pgCount(pg, labdb, std::string("SELECT count(*) FROM ") + t + " WHERE bench = '" + id + "'"),
              scalar(b.db, std::string("SELECT count(*) FROM ") + t +
                               (pulled ? " WHERE origin_bench IS NULL" : "")))
        << t << " of " << id;
  }
  // The run rows as they are now (state and sample count change after the first push).
  EXPECT_EQ(pg.psql(labdb,
                    "SELECT string_agg(local_id || ':' || state || ':' || sample_count, ',' ORDER BY "
                    "local_id) FROM runs WHERE bench = '" +
                        id + "'"),
            text(b.db,
                 "SELECT group_concat(id || ':' || state || ':' || sample_count, ',') FROM (SELECT * FROM "
                 "runs ORDER BY id)"));
  // Samples have no gaps: seq 0..n-1 per run.
  EXPECT_EQ(pgCount(pg, labdb,
                    "SELECT count(*) FROM (SELECT run_local_id FROM samples WHERE bench = '" + id +
                        "' GROUP BY run_local_id HAVING max(seq) + 1 <> count(*)) g"),
            0);
}

}  // namespace

TEST(LabSchema, InitMigrateAndTheirRefusals) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("schema_test");
  auto init = runCommand(cliPath() + " lab init --url '" + url + "'");
  ASSERT_EQ(init.exit_code, 0) << init.out;
  const std::string version = std::to_string(lab::kLabSchemaVersion);
  EXPECT_NE(init.out.find("lab schema version " + version + " created"), std::string::npos) << init.out;
  EXPECT_EQ(pg->psql("schema_test", "SELECT value FROM lab_meta WHERE key = 'schema_version'"),
            std::to_string(lab::kLabSchemaVersion));
  for (const char* t : {"benches", "specimens", "runs", "results", "events", "cycles", "calibrations",
                        "samples", "latest_results", "runs_per_batch", "bench_current_runs", "lab_runs",
                        "lab_conflicts", "lab_calibrations"})
    EXPECT_EQ(pg->psql("schema_test", std::string("SELECT to_regclass('") + t + "') IS NOT NULL"), "t") << t;

  auto again = runCommand(cliPath() + " lab init --url '" + url + "' 2>&1");
  EXPECT_EQ(again.exit_code, 1);
  EXPECT_NE(again.out.find("has the lab schema already (version " + version + ")"), std::string::npos)
      << again.out;
  auto migrate = runCommand(cliPath() + " lab migrate --url '" + url + "'");
  EXPECT_EQ(migrate.exit_code, 0) << migrate.out;
  EXPECT_NE(migrate.out.find("already at version " + version), std::string::npos) << migrate.out;

  // A lab schema from a newer metabench is refused, and left as it is.
  pg->psql("schema_test", "UPDATE lab_meta SET value = '99' WHERE key = 'schema_version'");
  auto newer = runCommand(cliPath() + " lab migrate --url '" + url + "' 2>&1");
  EXPECT_EQ(newer.exit_code, 1);
  EXPECT_NE(newer.out.find("schema version 99, newer than this metabench knows (" + version + ")"),
            std::string::npos)
      << newer.out;
  EXPECT_EQ(pg->psql("schema_test", "SELECT value FROM lab_meta WHERE key = 'schema_version'"), "99");

  // A database without the schema: migrate says to init; runs says the same.
  const std::string empty = pg->createDatabase("schema_empty");
  auto none = runCommand(cliPath() + " lab migrate --url '" + empty + "' 2>&1");
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_NE(none.out.find("no lab schema; create it with `metabench lab init`"), std::string::npos)
      << none.out;
  auto runs = runCommand(cliPath() + " lab runs --url '" + empty + "' 2>&1");
  EXPECT_EQ(runs.exit_code, 1);
  EXPECT_NE(runs.out.find("metabench lab init"), std::string::npos) << runs.out;
}

TEST(LabSchema, Version1MigratesKeepingItsRowsAndLinkingRunsToSpecimensByGlobalId) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("schema_v1");
  {
    lab::PgConnection c({url, "", 5});
    EXPECT_EQ(lab::initLabSchema(c, 1).to_version, 1);
    c.exec(
        "INSERT INTO specimens(bench, local_id, label, cell_type, model, params, created_at) VALUES"
        "('bench-a', 4, 'S4', 'bistable_spring', 'bit-cell', '{}', now());"
        "INSERT INTO runs(bench, local_id, specimen_local_id, method, method_params, bench_config, plan, "
        "state, "
        "created_at) VALUES('bench-a', 9, 4, 'spring', '{}', '', '{}', 'completed', now());"
        "INSERT INTO calibrations(bench, local_id, cell_type, state, params, runs, created_at) VALUES"
        "('bench-a', 2, 'bistable_spring', 'active', '{}', '[9]', now())");
  }
  // A bench of this version refuses the old schema until it is migrated.
  auto runs = runCommand(cliPath() + " lab runs --url '" + url + "' 2>&1");
  EXPECT_EQ(runs.exit_code, 1);
  EXPECT_NE(runs.out.find("run `metabench lab migrate`"), std::string::npos) << runs.out;
  auto migrate = runCommand(cliPath() + " lab migrate --url '" + url + "'");
  ASSERT_EQ(migrate.exit_code, 0) << migrate.out;
  EXPECT_NE(migrate.out.find("migrated from version 1 to " + std::to_string(lab::kLabSchemaVersion)),
            std::string::npos)
      << migrate.out;
  EXPECT_EQ(pg->psql("schema_v1", "SELECT label || ':' || local_id FROM lab_runs"), "S4:9");
  EXPECT_EQ(pg->psql("schema_v1", "SELECT r.specimen_global_id = s.global_id FROM runs r, specimens s"), "t");
  EXPECT_EQ(pg->psql("schema_v1", "SELECT global_id IS NOT NULL AND lab_state IS NULL FROM calibrations"),
            "t");
}

TEST(LabSchema, Version2MigratesToVersion3NumberingSpecimenRevisionsThatChangeWithTheRow) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("schema_v2");
  {
    lab::PgConnection c({url, "", 5});
    EXPECT_EQ(lab::initLabSchema(c, 2).to_version, 2);
    c.exec(
        "INSERT INTO specimens(bench, local_id, label, cell_type, model, params, created_at) VALUES"
        "('bench-a', 1, 'S1', 'bistable_spring', 'bit-cell', '{}', now()),"
        "('bench-b', 1, 'S2', 'bistable_spring', 'bit-cell', '{}', now())");
  }
  auto migrate = runCommand(cliPath() + " lab migrate --url '" + url + "'");
  ASSERT_EQ(migrate.exit_code, 0) << migrate.out;
  EXPECT_NE(migrate.out.find("migrated from version 2 to 3"), std::string::npos) << migrate.out;
  // Numbered in global id order; the rows keep everything else.
  EXPECT_EQ(pg->psql("schema_v2",
                     "SELECT string_agg(label || '=' || revision, ',' ORDER BY global_id) FROM specimens"),
            "S1=1,S2=2");
  // A new row and a changed row take the next revisions; an upsert of the same values takes none.
  pg->psql("schema_v2",
           "INSERT INTO specimens(bench, local_id, label, cell_type, model, params, created_at) VALUES"
           "('bench-a', 2, 'S3', 'bistable_spring', 'bit-cell', '{}', now())");
  EXPECT_EQ(pg->psql("schema_v2", "SELECT revision FROM specimens WHERE label = 'S3'"), "3");
  pg->psql("schema_v2", "UPDATE specimens SET notes = 'edited' WHERE label = 'S1'");
  EXPECT_EQ(
      pg->psql("schema_v2",
               "SELECT revision || ':' || (updated_at >= created_at) FROM specimens WHERE label = 'S1'"),
      "4:true");
  pg->psql("schema_v2", "UPDATE specimens SET notes = 'edited' WHERE label = 'S1'");
  EXPECT_EQ(pg->psql("schema_v2", "SELECT max(revision) FROM specimens"), "4");
}

TEST(LabSchema, ConnectionErrorsSayWhatIsWrong) {
  REQUIRE_SERVER(pg);
  auto missing = runCommand(cliPath() + " lab runs --url '" + pg->url("no_such_db") + "' 2>&1");
  EXPECT_EQ(missing.exit_code, 3);
  EXPECT_NE(missing.out.find("database \"no_such_db\" does not exist"), std::string::npos) << missing.out;
  auto password = runCommand(cliPath() + " lab init --url 'postgresql://u:secret@localhost/lab' 2>&1");
  EXPECT_EQ(password.exit_code, 2);
  EXPECT_NE(password.out.find("holds a password"), std::string::npos) << password.out;
  auto nothing = runCommand(cliPath() + " lab init 2>&1");
  EXPECT_EQ(nothing.exit_code, 2);
  EXPECT_NE(nothing.out.find("--config BENCH.toml"), std::string::npos) << nothing.out;
}

TEST(LabPg, CopyLoadsEscapedTextAndRollsBackWithItsTransaction) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("pg_test");
  lab::PgConnection c({url, "", 5});
  EXPECT_GE(c.serverVersion(), lab::kMinServerVersion);
  c.exec("CREATE TABLE t (k bigint PRIMARY KEY, s text)");
  const std::string odd = "tab\there, new\nline, back\\slash";
  EXPECT_EQ(c.copyIn("COPY t (k, s) FROM STDIN", "1\t" + lab::copyEscape(odd) + "\n2\tplain\n"), 2);
  auto r = c.query("SELECT s FROM t WHERE k = $1", {std::string("1")});
  ASSERT_EQ(r.rows(), 1);
  EXPECT_EQ(r.text(0, 0), odd);
  {
    lab::PgTransaction tx(c);
    c.copyIn("COPY t (k, s) FROM STDIN", "3\tthree\n");
    // No commit: gone with the transaction.
  }
  EXPECT_EQ(c.query("SELECT count(*) FROM t").integer(0, 0), 2);
  // A duplicate key fails the COPY whole, with the server's message.
  try {
    c.copyIn("COPY t (k, s) FROM STDIN", "4\tfour\n1\tagain\n");
    FAIL() << "expected a duplicate-key error";
  } catch (const lab::PgError& e) {
    EXPECT_EQ(e.sqlstate(), "23505") << e.what();
    EXPECT_FALSE(e.connectionLost());
  }
  EXPECT_EQ(c.query("SELECT count(*) FROM t").integer(0, 0), 2);
}

TEST(LabReplication, TwoBenchesReplicateAndALabWideQueryReturnsBoth) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("two_benches");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  auto a = startLabBench("lab-a", "simulated", "bench-a", url);
  auto b = startLabBench("lab-b", "simulated", "bench-b", url);
  ASSERT_TRUE(a.daemon->running()) << a.daemon->stderrText();
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  for (int i = 0; i < 2; ++i) {
    for (auto* bench : {&a, &b}) {
      // Labels are lab-wide: each bench's own (the other bench pulls them).
      const int s = addSpring(*bench->daemon, (bench == &a ? "A" : "B") + std::to_string(i), "B7");
      auto run = bench->daemon->cli("run spring --specimen " + std::to_string(s) + " --wait --json");
      ASSERT_EQ(run.exit_code, 0) << run.out;
    }
  }
  for (auto* bench : {&a, &b}) {
    auto push = bench->daemon->cli("lab push --timeout 60");
    ASSERT_EQ(push.exit_code, 0) << push.out << bench->daemon->stderrText();
  }
  expectMirrored(*pg, "two_benches", a, "bench-a");
  expectMirrored(*pg, "two_benches", b, "bench-b");
  EXPECT_GT(scalar(a.db, "SELECT count(*) FROM samples"), 1000);

  // The lab-wide list holds both benches' runs of the batch, and filters by bench.
  auto runs = runCommand(cliPath() + " lab runs --batch B7 --json --url '" + url + "'");
  ASSERT_EQ(runs.exit_code, 0) << runs.out;
  auto list = json::parse(runs.out);
  ASSERT_EQ(list.size(), 4u) << list.dump();
  std::set<std::string> benches;
  std::set<std::int64_t> global_ids;
  for (const auto& r : list) {
    benches.insert(r["bench"].get<std::string>());
    global_ids.insert(r["global_id"].get<std::int64_t>());
    EXPECT_EQ(r["state"], "completed");
    EXPECT_EQ(r["batch"], "B7");
  }
  EXPECT_EQ(benches, (std::set<std::string>{"bench-a", "bench-b"}));
  EXPECT_EQ(global_ids.size(), 4u);  // lab-wide ids are unique across benches
  auto only_b =
      json::parse(runCommand(cliPath() + " lab runs --bench bench-b --json --url '" + url + "'").out);
  EXPECT_EQ(only_b.size(), 2u);
  // The views: runs per batch over both benches; the latest measured charge force of each specimen.
  EXPECT_EQ(pg->psql("two_benches",
                     "SELECT runs || ':' || completed || ':' || array_to_string(benches, ',') FROM "
                     "runs_per_batch WHERE batch = 'B7'"),
            "4:4:bench-a,bench-b");
  EXPECT_EQ(
      pgCount(*pg, "two_benches",
              "SELECT count(*) FROM latest_results WHERE name = 'charge_force_n' AND source = 'measured'"),
      4);
  EXPECT_EQ(
      pgCount(*pg, "two_benches", "SELECT count(*) FROM bench_current_runs WHERE run_global_id IS NULL"),
      2);  // both idle

  // Status shows the connection and no lag.
  auto status = json::parse(a.daemon->cli("lab status --json").out);
  EXPECT_TRUE(status["connected"].get<bool>()) << status.dump();
  EXPECT_EQ(status["lag"]["rows"], 0) << status.dump();
  EXPECT_EQ(status["lag"]["samples"]["rows"], 0) << status.dump();
  EXPECT_TRUE(status["last_error"].is_null()) << status.dump();

  // A restarted bench pushes nothing twice: its cursor is in the lab database.
  a.daemon->stop(SIGTERM);
  a.daemon = std::make_unique<DaemonProcess>(a.dir, (a.dir / "bench.toml").string(), a.db);
  ASSERT_EQ(a.daemon->cli("lab push --timeout 60").exit_code, 0);
  expectMirrored(*pg, "two_benches", a, "bench-a");

  // Another bench database under an id already in use is refused, named in its status; the bench works on.
  auto clash = startLabBench("lab-clash", "simulated", "bench-a", url);
  ASSERT_TRUE(clash.daemon->running()) << clash.daemon->stderrText();
  EXPECT_NE(clash.daemon->cli("lab push --timeout 2").exit_code, 0);
  auto clash_status = json::parse(clash.daemon->cli("lab status --json").out);
  EXPECT_NE(clash_status["last_error"].get<std::string>().find("bench id 'bench-a' is already used"),
            std::string::npos)
      << clash_status.dump();
  const int s = addSpring(*clash.daemon, "C1", "B7");
  EXPECT_EQ(clash.daemon->cli("run spring --specimen " + std::to_string(s) + " --wait").exit_code, 0);
  EXPECT_EQ(pgCount(*pg, "two_benches", "SELECT count(*) FROM specimens WHERE label = 'C1'"), 0);
}

TEST(LabReplication, ServerStoppedMidRunCatchesUpWithoutLossOrDuplicates) {
  REQUIRE_SERVER(pg);
  const std::string url = pg->createDatabase("outage");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  // Real time, so that the run is in progress while the server is down.
  auto a = startLabBench("lab-outage", "real", "bench-a", url);
  ASSERT_TRUE(a.daemon->running()) << a.daemon->stderrText();
  const int s = addSpring(*a.daemon, "O1", "B9");
  auto submitted = a.daemon->cli("run spring --specimen " + std::to_string(s) + " --json");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.out;
  const int run = json::parse(submitted.out)["id"];
  // Wait until samples have reached the lab database, then take the server away.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < deadline &&
         pgCount(*pg, "outage", "SELECT count(*) FROM samples WHERE bench = 'bench-a'") < 200)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_GE(pgCount(*pg, "outage", "SELECT count(*) FROM samples WHERE bench = 'bench-a'"), 200);
  ASSERT_EQ(text(a.db, "SELECT state FROM runs WHERE id = " + std::to_string(run)), "running");
  pg->stop("immediate");

  // The run completes untouched while the lab is gone, and the bench says what is wrong.
  const std::string state_sql = "SELECT state FROM runs WHERE id = " + std::to_string(run);
  const auto run_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (std::chrono::steady_clock::now() < run_deadline &&
         (text(a.db, state_sql) == "running" || text(a.db, state_sql) == "queued"))
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  auto shown = json::parse(a.daemon->cli("show " + std::to_string(run) + " --json").out);
  EXPECT_EQ(shown["state"], "completed") << shown.dump();
  EXPECT_EQ(scalar(a.db, "SELECT count(*) FROM samples WHERE run_id = " + std::to_string(run)),
            scalar(a.db, "SELECT sample_count FROM runs WHERE id = " + std::to_string(run)));
  auto down = json::parse(a.daemon->cli("lab status --json").out);
  EXPECT_FALSE(down["connected"].get<bool>()) << down.dump();
  EXPECT_FALSE(down["last_error"].is_null()) << down.dump();
  EXPECT_GT(down["lag"]["rows"].get<std::int64_t>() + down["lag"]["samples"]["rows"].get<std::int64_t>(), 0)
      << down.dump();

  pg->start();
  auto push = a.daemon->cli("lab push --timeout 60");
  ASSERT_EQ(push.exit_code, 0) << push.out << a.daemon->stderrText();
  expectMirrored(*pg, "outage", a, "bench-a");
  EXPECT_EQ(pg->psql("outage",
                     "SELECT state FROM runs WHERE bench = 'bench-a' AND local_id = " + std::to_string(run)),
            "completed");
}
