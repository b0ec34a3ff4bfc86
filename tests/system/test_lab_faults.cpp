// Lab replication when the lab server is in the way: password authentication (right and wrong password), a
// server older than PostgreSQL 15, and a table locked by another session (the statement timeout). The bench's
// run must complete untouched in every case. Skipped, with the reason, where no PostgreSQL 15 can be started.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <chrono>
#include <memory>
#include <thread>

#include <nlohmann/json.hpp>

#include "daemon/lab/pg.h"
#include "tests/fixtures/old_postgres_server.h"
#include "tests/fixtures/postgres_server.h"
#include "tests/system/daemon_process.h"
#include "tests/system/lab_helpers.h"

using json = nlohmann::json;
using namespace metabench::testing;
namespace lab = metabench::daemon::lab;

namespace {

std::unique_ptr<PostgresServer> startServer(const std::string& name, std::string* why) {
  try {
    return std::make_unique<PostgresServer>(name, &testFailed);
  } catch (const std::exception& e) {
    *why = e.what();
    return nullptr;
  }
}

#define REQUIRE_OWN_SERVER(var, name)                                  \
  std::string why_##var;                                               \
  std::unique_ptr<PostgresServer> var = startServer(name, &why_##var); \
  if (!var) GTEST_SKIP() << "no PostgreSQL 15 server for the lab tests: " << why_##var

using Bench = LabBench;

Bench startBench(const std::string& name, const std::string& id, const std::string& lab_keys) {
  Bench b;
  b.dir = tempDir(name);
  b.db = (b.dir / "bench.db").string();
  writeFile(b.dir / "bench.toml",
            labConfigWithKeys("simulated", id, lab_keys + "\nsamples = \"all\"\npush_interval_s = 0.2"));
  b.daemon = std::make_unique<DaemonProcess>(b.dir, (b.dir / "bench.toml").string(), b.db);
  return b;
}

// Adds a spring and runs it to the end; returns the run id (0 when it did not complete).
int runSpring(DaemonProcess& d, const std::string& label) {
  auto add = d.cli("specimen add --type bistable_spring --label " + label + " --batch B1 --json");
  EXPECT_EQ(add.exit_code, 0) << add.out;
  if (add.exit_code != 0) return 0;
  auto run = d.cli("run spring --specimen " + std::to_string(json::parse(add.out)["id"].get<int>()) +
                   " --wait --json");
  EXPECT_EQ(run.exit_code, 0) << run.out;
  if (run.exit_code != 0) return 0;
  auto r = json::parse(run.out);
  EXPECT_EQ(r["state"], "completed") << run.out;
  return r["id"].get<int>();
}

// The run is whole in the bench database: completed, every sample stored.
void expectRunWhole(const Bench& b, int run) {
  const std::string id = std::to_string(run);
  EXPECT_EQ(text(b.db, "SELECT state FROM runs WHERE id = " + id), "completed");
  EXPECT_GT(scalar(b.db, "SELECT count(*) FROM samples WHERE run_id = " + id), 100);
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM samples WHERE run_id = " + id),
            scalar(b.db, "SELECT sample_count FROM runs WHERE id = " + id));
}

// Waits until `lab status` reports a last_error; returns the status.
json waitForError(DaemonProcess& d, double timeout_s) {
  json status;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  do {
    status = json::parse(d.cli("lab status --json").out);
    if (status["last_error"].is_string()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  } while (std::chrono::steady_clock::now() < deadline);
  return status;
}

void expectMirrored(PostgresServer& pg, const std::string& labdb, const Bench& b, const std::string& id) {
  for (const char* t : {"specimens", "runs", "results", "events", "samples"})
    EXPECT_EQ(pgCount(pg, labdb, std::string("SELECT count(*) FROM ") + t + " WHERE bench = '" + id + "'"),
              scalar(b.db, std::string("SELECT count(*) FROM ") + t))
        << t << " of " << id;
}

void writePgpass(const std::filesystem::path& file, int port, const std::string& password) {
  writeFile(file, "*:" + std::to_string(port) + ":lab:bench_user:" + password + "\n");
  ::chmod(file.c_str(), 0600);  // libpq ignores a password file others can read
}

}  // namespace

TEST(LabFaults, PasswordAuthenticationRightAndWrong) {
  REQUIRE_OWN_SERVER(pg, "auth");
  // Passwords for every role but the fixture's superuser, over the socket as over TCP.
  pg->psql("postgres", "CREATE ROLE bench_user LOGIN PASSWORD 'right-password'");
  writeFile(
      pg->dir() / "data" / "pg_hba.conf",
      "local all postgres trust\nlocal all all scram-sha-256\nhost all all 127.0.0.1/32 scram-sha-256\n");
  ASSERT_EQ(pg->psql("postgres", "SELECT pg_reload_conf()"), "t");
  pg->createDatabase("lab");
  pg->psql("postgres", "ALTER DATABASE lab OWNER TO bench_user");
  const std::string url = pg->url("lab", "bench_user");

  const auto files = tempDir("lab-auth-files");
  writePgpass(files / "right.pgpass", pg->port(), "right-password");
  writePgpass(files / "wrong.pgpass", pg->port(), "wrong-password");
  // Without a password the server refuses; with the file it lets the role in, which creates the schema.
  auto none = runCommand(cliPath() + " lab init --url '" + url + "' --password-file " +
                         (files / "missing").string() + " 2>&1");
  EXPECT_EQ(none.exit_code, 3) << none.out;
  auto init = runCommand(cliPath() + " lab init --url '" + url + "' --password-file " +
                         (files / "right.pgpass").string() + " 2>&1");
  ASSERT_EQ(init.exit_code, 0) << init.out;

  auto good =
      startBench("lab-auth-good", "bench-good",
                 "url = \"" + url + "\"\npassword_file = \"" + (files / "right.pgpass").string() + "\"");
  ASSERT_TRUE(good.daemon->running()) << good.daemon->stderrText();
  const int good_run = runSpring(*good.daemon, "G1");
  auto push = good.daemon->cli("lab push --timeout 60");
  ASSERT_EQ(push.exit_code, 0) << push.out << good.daemon->stderrText();
  expectMirrored(*pg, "lab", good, "bench-good");
  expectRunWhole(good, good_run);

  auto bad =
      startBench("lab-auth-bad", "bench-bad",
                 "url = \"" + url + "\"\npassword_file = \"" + (files / "wrong.pgpass").string() + "\"");
  ASSERT_TRUE(bad.daemon->running()) << bad.daemon->stderrText();
  const int bad_run = runSpring(*bad.daemon, "B1");
  expectRunWhole(bad, bad_run);
  EXPECT_NE(bad.daemon->cli("lab push --timeout 2").exit_code, 0);
  auto status = waitForError(*bad.daemon, 20);
  ASSERT_TRUE(status["last_error"].is_string()) << status.dump();
  EXPECT_NE(
      status["last_error"].get<std::string>().find("password authentication failed for user \"bench_user\""),
      std::string::npos)
      << status.dump();
  EXPECT_FALSE(status["connected"].get<bool>());
  EXPECT_EQ(pgCount(*pg, "lab", "SELECT count(*) FROM benches WHERE bench = 'bench-bad'"), 0);
}

TEST(LabFaults, ServerOlderThan15IsRefused) {
  OldPostgresServer old("v14", "14.11 (Debian 14.11-1.pgdg120+1)");
  const std::string url = old.url("lab");
  auto init = runCommand(cliPath() + " lab init --url '" + url + "' 2>&1");
  EXPECT_EQ(init.exit_code, 1) << init.out;
  EXPECT_NE(init.out.find("the lab server runs PostgreSQL 14.11; metabench needs PostgreSQL 15 or newer"),
            std::string::npos)
      << init.out;

  auto b = startBench("lab-old", "bench-old", "url = \"" + url + "\"");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  const int run = runSpring(*b.daemon, "V1");
  expectRunWhole(b, run);
  auto status = waitForError(*b.daemon, 20);
  ASSERT_TRUE(status["last_error"].is_string()) << status.dump();
  EXPECT_NE(status["last_error"].get<std::string>().find("PostgreSQL 14.11; metabench needs PostgreSQL 15"),
            std::string::npos)
      << status.dump();
  EXPECT_GE(old.connections(), 2);  // the CLI and the bench both got in far enough to read the version
}

TEST(LabFaults, StatementTimeoutFreesTheReplicatorFromALockedTable) {
  REQUIRE_OWN_SERVER(pg, "lock");
  const std::string url = pg->createDatabase("lab");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  // A bad value is a config error naming the key.
  {
    auto dir = tempDir("lab-timeout-config");
    writeFile(dir / "bench.toml",
              labConfigWithKeys("simulated", "bench-x",
                                "url = \"" + url +
                                    "\"\nstatement_timeout_s = 0\nsamples = \"all\"\npush_interval_s = 0.2"));
    auto check = runCommand("timeout 30 " + std::string(METABENCHD_PATH) + " --config " +
                            (dir / "bench.toml").string() + " --db " + (dir / "x.db").string() + " 2>&1");
    EXPECT_NE(check.exit_code, 0) << check.out;
    EXPECT_NE(check.out.find("statement_timeout_s"), std::string::npos) << check.out;
  }
  auto b = startBench("lab-lock", "bench-lock", "url = \"" + url + "\"\nstatement_timeout_s = 1");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  const int first = runSpring(*b.daemon, "L1");
  ASSERT_EQ(b.daemon->cli("lab push --timeout 60").exit_code, 0) << b.daemon->stderrText();

  // Another session holds the runs table locked, as a long maintenance job or a forgotten transaction would.
  auto holder = std::make_unique<lab::PgConnection>(lab::PgConnectOptions{url, "", 5});
  holder->exec("BEGIN; LOCK TABLE runs IN ACCESS EXCLUSIVE MODE");
  const auto t0 = std::chrono::steady_clock::now();
  const int second = runSpring(*b.daemon, "L2");
  auto status = waitForError(*b.daemon, 30);
  const double waited_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(status["last_error"].is_string()) << status.dump();
  EXPECT_NE(status["last_error"].get<std::string>().find("canceling statement due to statement timeout"),
            std::string::npos)
      << status.dump();
  EXPECT_LT(waited_s, 30);
  expectRunWhole(b, first);
  expectRunWhole(b, second);
  EXPECT_GT(status["lag"]["rows"].get<std::int64_t>(), 0) << status.dump();  // nothing of the run got in

  // The CLI's own connections read the timeout from the config too: `lab runs` gives up, it does not hang.
  {
    const auto c0 = std::chrono::steady_clock::now();
    auto runs = runCommand("timeout 60 " + cliPath() + " lab runs --config " +
                           (b.dir / "bench.toml").string() + " 2>&1");
    const double cli_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count();
    EXPECT_EQ(runs.exit_code, 1) << runs.out;
    EXPECT_NE(runs.out.find("canceling statement due to statement timeout"), std::string::npos) << runs.out;
    EXPECT_LT(cli_s, 30);
  }

  // The lock goes; the next push gets everything through, once.
  holder->exec("ROLLBACK");
  holder.reset();
  auto push = b.daemon->cli("lab push --timeout 60");
  ASSERT_EQ(push.exit_code, 0) << push.out << b.daemon->stderrText();
  expectMirrored(*pg, "lab", b, "bench-lock");
}

TEST(LabFaults, AResumeMarksPushedSamplesDiscardedInTheLabToo) {
  REQUIRE_OWN_SERVER(pg, "resume");
  const std::string url = pg->createDatabase("lab");
  ASSERT_EQ(runCommand(cliPath() + " lab init --url '" + url + "'").exit_code, 0);
  auto b = startBench("lab-resume", "bench-r", "url = \"" + url + "\"");
  std::string config = readFile(b.dir / "bench.toml");
  const std::string fatigue = "\nfatigue_life_cycles = ";
  config.insert(config.find(fatigue) + fatigue.size(), "0 #");  // springs that never wear out
  writeFile(b.dir / "bench.toml", config);
  b.daemon->stop(SIGTERM);
  b.daemon = std::make_unique<DaemonProcess>(b.dir, (b.dir / "bench.toml").string(), b.db);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();

  auto add = b.daemon->cli("specimen add --type bistable_spring --json");
  ASSERT_EQ(add.exit_code, 0) << add.out;
  auto submitted =
      b.daemon->cli("run durability --specimen " + std::to_string(json::parse(add.out)["id"].get<int>()) +
                    " --set cycles=1000000 --set raw_every=1 --json");  // every cycle's raw samples kept
  ASSERT_EQ(submitted.exit_code, 0) << submitted.out;
  const std::string run = std::to_string(json::parse(submitted.out)["id"].get<int>());
  const std::string cycles_sql = "SELECT coalesce(max(cycle), -1) FROM cycles WHERE run_id = " + run;
  for (int i = 0; i < 600 && scalar(b.db, cycles_sql) < 30; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  ASSERT_GE(scalar(b.db, cycles_sql), 30);
  b.daemon->stop(SIGKILL);

  // Back up: everything the crash left, the unfinished cycle's samples included, reaches the lab unmarked.
  b.daemon = std::make_unique<DaemonProcess>(b.dir, (b.dir / "bench.toml").string(), b.db);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  ASSERT_EQ(b.daemon->cli("lab push --timeout 60").exit_code, 0) << b.daemon->stderrText();
  const std::int64_t next = scalar(b.db, cycles_sql) + 1;
  const std::string unfinished = " FROM samples WHERE bench = 'bench-r' AND run_local_id = " + run +
                                 " AND cycle >= " + std::to_string(next);
  ASSERT_GT(pgCount(*pg, "lab", "SELECT count(*)" + unfinished), 0) << "the crash left no unfinished cycle";
  EXPECT_EQ(pgCount(*pg, "lab", "SELECT count(*)" + unfinished + " AND discarded"), 0);

  auto resume = b.daemon->cli("resume " + run);
  ASSERT_EQ(resume.exit_code, 0) << resume.out;
  for (int i = 0; i < 600 && scalar(b.db, cycles_sql) < next + 10; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  ASSERT_EQ(b.daemon->cli("abort " + run).exit_code, 0);
  ASSERT_EQ(b.daemon->cli("lab push --timeout 60").exit_code, 0) << b.daemon->stderrText();

  // The marks in the lab are the bench's, sample for sample.
  const std::int64_t marked =
      scalar(b.db, "SELECT count(*) FROM samples WHERE discarded = 1 AND run_id = " + run);
  EXPECT_GT(marked, 0);
  EXPECT_EQ(
      pgCount(*pg, "lab",
              "SELECT count(*) FROM samples WHERE bench = 'bench-r' AND discarded AND run_local_id = " + run),
      marked);
  EXPECT_EQ(
      pg->psql("lab",
               "SELECT min(seq) || '-' || max(seq) FROM samples WHERE bench = 'bench-r' AND discarded "
               "AND run_local_id = " +
                   run),
      text(b.db, "SELECT min(seq) || '-' || max(seq) FROM samples WHERE discarded = 1 AND run_id = " + run));
  expectMirrored(*pg, "lab", b, "bench-r");
}
