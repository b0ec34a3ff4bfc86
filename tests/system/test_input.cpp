// System tests of input handling: atomic specimen import, paginated lists, strict request bodies, exit codes,
// Ctrl-C on `run --wait`, batch checks, config cross-checks at start, a foreign database.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <sqlite3.h>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "tests/system/daemon_process.h"

using metabench::testing::CommandResult;
using metabench::testing::DaemonProcess;
using metabench::testing::readFile;
using metabench::testing::readToken;
using metabench::testing::scalar;
using metabench::testing::simConfig;
using metabench::testing::tempDir;
using metabench::testing::writeFile;
using nlohmann::json;

namespace {

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  auto pos = text.find(from);
  if (pos == std::string::npos) throw std::runtime_error("no '" + from + "' in the config");
  return text.replace(pos, from.size(), to);
}

struct Reply {
  int status = 0;
  json body;
  std::string text;
  httplib::Headers headers;
  std::string message() const {
    return body.is_object() && body.contains("error") ? body["error"].value("message", "") : "";
  }
  std::string code() const {
    return body.is_object() && body.contains("error") ? body["error"].value("code", "") : "";
  }
};

struct Api {
  httplib::Client http;
  std::string bearer;
  Api(int port, const std::filesystem::path& token_file) : http("127.0.0.1", port) {
    http.set_read_timeout(120, 0);
    http.set_write_timeout(120, 0);
    bearer = "Bearer " + readToken(token_file);
  }
  static Reply reply(const httplib::Result& r) {
    Reply out;
    if (!r) return out;
    out.status = r->status;
    out.text = r->body;
    out.headers = r->headers;
    out.body = json::parse(r->body, nullptr, false);
    return out;
  }
  Reply get(const std::string& path, bool auth = true) {
    httplib::Headers h;
    if (auth) h.emplace("Authorization", bearer);
    return reply(http.Get(("/api/v1" + path).c_str(), h));
  }
  Reply post(const std::string& path, const std::string& body, const std::string& type = "application/json") {
    httplib::Headers h{{"Authorization", bearer}};
    return reply(http.Post(("/api/v1" + path).c_str(), h, body, type.c_str()));
  }
};

// CLI output with stderr kept apart.
struct Cli {
  int code;
  std::string out, err;
};

Cli cli(const DaemonProcess& d, const std::filesystem::path& dir, const std::string& args,
        const std::string& env = "") {
  auto err_file = dir / "cli.err";
  CommandResult r =
      metabench::testing::runCommand(env + " METABENCH_SERVER=" + d.url() + " " + METABENCH_CLI_PATH + " " +
                                     args + " 2>" + err_file.string() + " </dev/null");
  return {r.exit_code, r.out, readFile(err_file)};
}

// A daemon started with exactly these arguments (for tests of start-up refusals and listen addresses).
struct Started {
  int code = -1;  // exit code, or -1 while it runs
  pid_t pid = -1;
  std::string url, err;
  int port = 0;
  ~Started() {
    if (pid > 0) {
      ::kill(pid, SIGTERM);
      ::waitpid(pid, nullptr, 0);
    }
  }
};

std::unique_ptr<Started> startDaemon(const std::filesystem::path& dir, std::vector<std::string> args) {
  auto s = std::make_unique<Started>();
  auto out = dir / "d.out", err = dir / "d.err";
  std::filesystem::remove(out);
  std::filesystem::remove(err);
  args.insert(args.begin(), METABENCHD_PATH);
  args.push_back("--log-level");
  args.push_back("warn");
  s->pid = ::fork();
  if (s->pid == 0) {
    std::freopen(out.c_str(), "w", stdout);
    std::freopen(err.c_str(), "w", stderr);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  for (int i = 0; i < 1000; ++i) {
    std::string text = readFile(out);
    auto pos = text.find("listening on ");
    if (pos != std::string::npos && text.find('\n', pos) != std::string::npos) {
      s->url = text.substr(pos + 13, text.find('\n', pos) - pos - 13);
      s->port = std::stoi(s->url.substr(s->url.rfind(':') + 1));
      s->err = readFile(err);
      return s;
    }
    int status;
    if (::waitpid(s->pid, &status, WNOHANG) == s->pid) {
      s->code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      s->pid = -1;
      s->err = readFile(err);
      return s;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  throw std::runtime_error("metabenchd neither started nor stopped: " + readFile(err));
}

std::string specimenCsv(int rows, const std::string& prefix) {
  std::string csv = "label,type,material,arm_angle_deg,bridge_length_ratio\n";
  for (int i = 0; i < rows; ++i) {
    csv += prefix + std::to_string(i) + ",bistable_spring,PLA," + std::to_string(30 + i % 10) + ",0.3\n";
  }
  return csv;
}

}  // namespace

TEST(Input, ImportIsOneTransactionCheckedWholeByTheDaemon) {
  auto dir = tempDir("import");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running()) << d.stderrText();

  // Invalid rows after valid ones: nothing is registered, and every problem names its line and column.
  writeFile(dir / "bad.csv",
            "label,type,arm_angle_deg\nA-1,bistable_spring,30\nA-2,bistable_spring,31\nA-3,bistable_spring,"
            "steep\nA-4,bistable_spring,99999\n");
  auto bad = cli(d, dir, "specimen import " + (dir / "bad.csv").string());
  EXPECT_EQ(bad.code, 2) << bad.err;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM specimens"), 0);
  EXPECT_NE(bad.err.find("bad.csv:4: column 'arm_angle_deg': 'steep' is not a number"), std::string::npos)
      << bad.err;
  EXPECT_NE(bad.err.find("bad.csv:5: "), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("nothing was imported"), std::string::npos) << bad.err;

  // The corrected file then imports (no "exists already" from a half-done first attempt), BOM and all.
  writeFile(dir / "good.csv",
            "\xEF\xBB\xBFlabel,type,arm_angle_deg\r\nA-1,bistable_spring,30\r\n"
            "A-2,bistable_spring,31\r\nA-3,bistable_spring,32\r\n,bistable_spring,33\r\n");
  auto good = cli(d, dir, "specimen import " + (dir / "good.csv").string() + " --json");
  ASSERT_EQ(good.code, 0) << good.err;
  auto added = json::parse(good.out)["specimens"];
  ASSERT_EQ(added.size(), 4u);
  EXPECT_EQ(added[0]["label"], "A-1");
  EXPECT_EQ(added[3]["label"], "S-0004");
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM specimens"), 4);

  // A label already stored refuses the whole file, naming the line; the new rows are not registered.
  writeFile(dir / "again.csv", "label,arm_angle_deg\nB-1,30\nA-2,30\nB-2,30\n");
  auto again = cli(d, dir, "specimen import " + (dir / "again.csv").string());
  EXPECT_EQ(again.code, 1) << again.err;
  EXPECT_NE(again.err.find("again.csv:3: a specimen labelled 'A-2' exists already"), std::string::npos)
      << again.err;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM specimens"), 4);

  // Invalid UTF-8 names the file and line.
  writeFile(dir / "latin1.csv", "label,material\nC-1,PLA\nC-2,M\xE9tal\n");
  auto latin = cli(d, dir, "specimen import " + (dir / "latin1.csv").string());
  EXPECT_EQ(latin.code, 2);
  EXPECT_NE(latin.err.find("latin1.csv:3: not UTF-8"), std::string::npos) << latin.err;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM specimens"), 4);

  // One request: the daemon takes the CSV text itself; a large file goes through in one transaction.
  Api api(d.port(), dir / "bench.db.token");
  auto many = api.post("/specimens/import?file=many.csv", specimenCsv(5000, "M-"), "text/csv");
  ASSERT_EQ(many.status, 201) << many.text.substr(0, 500);
  EXPECT_EQ(many.body["imported"], 5000);
  EXPECT_EQ(many.body["first_id"], 5);
  EXPECT_EQ(many.body["last_id"], 5004);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM specimens"), 5004);
  // JSON rows are the other form; the thesis sweep uses it.
  auto sweep = cli(d, dir, "specimen import --thesis-sweep --batch b1 --json");
  ASSERT_EQ(sweep.code, 0) << sweep.err;
  EXPECT_EQ(json::parse(sweep.out)["specimens"].size(), 75u);
  auto twice = cli(d, dir, "specimen import --thesis-sweep --batch b1");
  EXPECT_EQ(twice.code, 1);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM specimens"), 5079);
}

TEST(Input, ListsArePaginated) {
  auto dir = tempDir("pages");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running());
  Api api(d.port(), dir / "bench.db.token");
  ASSERT_EQ(api.post("/specimens/import", specimenCsv(2500, "P-"), "text/csv").status, 201);

  auto first = api.get("/specimens");
  ASSERT_EQ(first.status, 200);
  EXPECT_EQ(first.body.size(), 100u);  // the default page
  EXPECT_EQ(first.headers.find("X-Total-Count")->second, "2500");
  EXPECT_EQ(first.headers.find("X-Next-Offset")->second, "100");
  auto last = api.get("/specimens?limit=1000&offset=2000");
  ASSERT_EQ(last.body.size(), 500u);
  EXPECT_EQ(last.body[0]["id"], 2001);
  EXPECT_EQ(last.headers.count("X-Next-Offset"), 0u);
  auto too_big = api.get("/specimens?limit=1001");
  EXPECT_EQ(too_big.status, 400);
  EXPECT_NE(too_big.message().find("'limit' must be an integer in [1, 1000]"), std::string::npos);

  // The CLI follows the pages: all by default, or --limit/--offset.
  auto all = cli(d, dir, "specimen list --json");
  ASSERT_EQ(all.code, 0) << all.err;
  EXPECT_EQ(json::parse(all.out)["specimens"].size(), 2500u);
  auto some = json::parse(cli(d, dir, "specimen list --limit 5 --offset 10 --json").out)["specimens"];
  ASSERT_EQ(some.size(), 5u);
  EXPECT_EQ(some[0]["id"], 11);

  // Runs: newest first, paged the same way.
  for (int i = 1; i <= 3; ++i) {
    ASSERT_EQ(api.post("/runs", json{{"method", "spring"}, {"specimen", i}}.dump()).status, 201);
  }
  auto runs = api.get("/runs?limit=2&offset=1");
  ASSERT_EQ(runs.status, 200);
  ASSERT_EQ(runs.body.size(), 2u);
  EXPECT_EQ(runs.body[0]["id"], 2);
  EXPECT_EQ(runs.headers.find("X-Total-Count")->second, "3");
  auto listed = cli(d, dir, "runs --limit 2 --offset 1 --json");
  ASSERT_EQ(listed.code, 0) << listed.err;
  EXPECT_EQ(json::parse(listed.out)["runs"].size(), 2u);
}

TEST(Input, ApiRefusesUnknownKeysAndWrongContentTypes) {
  auto dir = tempDir("strict");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running());
  Api api(d.port(), dir / "bench.db.token");
  ASSERT_EQ(api.post("/specimens", R"({"label": "K-1"})").status, 201);

  auto spec = api.post("/specimens", R"({"label": "K-2", "materail": "PLA"})");
  EXPECT_EQ(spec.status, 400);
  EXPECT_EQ(spec.code(), "unknown-key");
  EXPECT_NE(spec.message().find("'materail'"), std::string::npos);
  auto run = api.post("/runs", R"({"method": "spring", "specimen": 1, "param": {"speed_mm_s": 1}})");
  EXPECT_EQ(run.status, 400);
  EXPECT_NE(run.message().find("unknown key 'param'"), std::string::npos) << run.text;
  EXPECT_EQ(api.post("/runs/1/abort", R"({"now": true})").status, 400);
  EXPECT_EQ(api.post("/estop/reset", R"({"force": true})").status, 400);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM specimens"), 1);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM runs"), 0);

  // Not JSON: 415, whatever the body looks like.
  auto plain = api.post("/specimens", R"({"label": "K-3"})", "text/plain");
  EXPECT_EQ(plain.status, 415);
  EXPECT_EQ(plain.code(), "unsupported-media-type");
  EXPECT_EQ(
      api.post("/runs", R"({"method": "spring", "specimen": 1})", "application/x-www-form-urlencoded").status,
      415);
  EXPECT_EQ(api.post("/specimens/import", "label\nX\n", "text/plain").status, 415);
  EXPECT_EQ(api.post("/specimens", R"({"label": "K-4"})", "application/json; charset=utf-8").status, 201);

  // Messages speak plainly: no JSON-library codes.
  auto broken = api.post("/specimens", "{\"label\": ");
  EXPECT_EQ(broken.status, 400);
  EXPECT_EQ(broken.message().find("[json.exception"), std::string::npos) << broken.message();
  EXPECT_NE(broken.message().find("not valid JSON"), std::string::npos);

  // An e-stop with a bad body still stops the bench, and says what was wrong with the body.
  auto estop = api.post("/estop", R"({"reasn": "typo"})");
  EXPECT_EQ(estop.status, 400);
  EXPECT_NE(estop.message().find("latched all the same"), std::string::npos) << estop.text;
  EXPECT_EQ(api.get("/status").body["estop"]["latched"], true);

  // Too large and too long: named, not a bare "request failed".
  auto big = api.post("/specimens", "{\"notes\": \"" + std::string(2 << 20, 'x') + "\"}");
  EXPECT_EQ(big.status, 413);
  EXPECT_NE(big.message().find("exceeds the limit"), std::string::npos) << big.text;
  auto lng = api.get("/specimens/" + std::string(20000, '1'));
  EXPECT_EQ(lng.status, 414);
  EXPECT_NE(lng.message().find("URI too long"), std::string::npos) << lng.text;
}

TEST(Input, RunSubmittedWhileTheEstopIsLatchedIsRefusedAtSubmission) {
  auto dir = tempDir("estop409");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running());
  Api api(d.port(), dir / "bench.db.token");
  ASSERT_EQ(api.post("/specimens", "{}").status, 201);
  ASSERT_EQ(api.post("/estop", R"({"reason": "door open"})").status, 200);
  auto refused = api.post("/runs", R"({"method": "spring", "specimen": 1})");
  EXPECT_EQ(refused.status, 409);
  EXPECT_EQ(refused.code(), "estop-latched");
  EXPECT_NE(refused.message().find("door open"), std::string::npos) << refused.text;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM runs"), 0);  // nothing queued to fail later
  auto via_cli = cli(d, dir, "run spring --specimen 1 --wait");
  EXPECT_EQ(via_cli.code, 1);
  EXPECT_NE(via_cli.err.find("emergency stop is latched"), std::string::npos) << via_cli.err;
}

TEST(Input, ExitCodesFollowTheReadme) {
  auto dir = tempDir("exits");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running());
  ASSERT_EQ(cli(d, dir, "specimen add --label E-1").code, 0);
  // 2: bad input (argument parse errors, malformed ids, bad parameters).
  for (const char* args :
       {"show abc", "show 0", "show -3", "specimen show 1x", "runs --limit many", "no-such-command",
        "run spring", "run spring --specimen 1 --set speed=3", "specimen add --set no_such_param=1",
        "batch spring --specimens 1,x", "batch spring --specimens 0-2", "export 1 --format xml"}) {
    auto r = cli(d, dir, args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.err;
  }
  // 1: refused or failed.
  auto absent = cli(d, dir, "show 999");
  EXPECT_EQ(absent.code, 1);
  EXPECT_NE(absent.err.find("no run 999"), std::string::npos);
  EXPECT_EQ(cli(d, dir, "run spring --specimen 1 --set max_force_n=1000000").code, 1);
  // 3: daemon unreachable (nothing listens on port 1).
  EXPECT_EQ(metabench::testing::runCommand("METABENCH_SERVER=http://127.0.0.1:1 " +
                                           std::string(METABENCH_CLI_PATH) + " status 2>/dev/null")
                .exit_code,
            3);
  // 4: no token.
  auto no_token = cli(d, dir, "--token-file " + (dir / "absent.token").string() + " estop");
  EXPECT_EQ(no_token.code, 4) << no_token.err;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM runs"), 0);
  // --help is not an error.
  EXPECT_EQ(cli(d, dir, "run --help").code, 0);
}

TEST(Input, BatchChecksEveryIdFirstAndItsTablesNameSpecimenAndRun) {
  auto dir = tempDir("batchids");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running());
  writeFile(dir / "s.csv", "label,arm_angle_deg\nBA-1,30\nBA-2,40\n");
  ASSERT_EQ(cli(d, dir, "specimen import " + (dir / "s.csv").string()).code, 0);
  auto missing = cli(d, dir, "batch spring --specimens 1,2,7,9 -o " + (dir / "none").string());
  EXPECT_EQ(missing.code, 2);
  EXPECT_NE(missing.err.find("no specimen 7, 9"), std::string::npos) << missing.err;
  EXPECT_NE(missing.err.find("nothing was run"), std::string::npos) << missing.err;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM runs"), 0);
  EXPECT_EQ(cli(d, dir, "batch nosuch --specimens 1-2").code, 2);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM runs"), 0);

  auto ok = cli(d, dir, "batch spring --specimens 1-2 -o " + (dir / "out").string() + " --json");
  ASSERT_EQ(ok.code, 0) << ok.err;
  std::string csv = readFile(dir / "out" / "table.csv");
  EXPECT_EQ(csv.rfind("specimen_id,label,run_id,", 0), 0u) << csv;
  EXPECT_NE(csv.find("\n1,BA-1,1,"), std::string::npos) << csv;
  EXPECT_NE(csv.find("\n2,BA-2,2,"), std::string::npos) << csv;
  std::string md = readFile(dir / "out" / "table.md");
  EXPECT_EQ(md.rfind("| specimen | label | run |", 0), 0u) << md;
  EXPECT_NE(md.find("| 2 | BA-2 | 2 |"), std::string::npos) << md;
}

TEST(Input, CtrlCOnRunWaitLeavesTheRunAndSaysHowToAbortIt) {
  auto dir = tempDir("sigint");
  writeFile(dir / "bench.toml", simConfig("real"));
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running());
  Api api(d.port(), dir / "bench.db.token");
  ASSERT_EQ(api.post("/specimens", "{}").status, 201);

  auto err = dir / "wait.err";
  pid_t pid = ::fork();
  if (pid == 0) {
    int null = ::open("/dev/null", O_RDWR);
    ::dup2(null, STDIN_FILENO);  // not a terminal: no question, the command says how to abort
    std::freopen((dir / "wait.out").c_str(), "w", stdout);
    std::freopen(err.c_str(), "w", stderr);
    ::setenv("METABENCH_SERVER", d.url().c_str(), 1);
    ::execl(METABENCH_CLI_PATH, METABENCH_CLI_PATH, "run", "spring", "--specimen", "1", "--set",
            "speed_mm_s=0.5", "--wait", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  bool running = false;
  for (int i = 0; i < 400 && !running; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
    auto r = api.get("/runs/1");
    running = r.status == 200 && r.body["state"] == "running";
  }
  ASSERT_TRUE(running);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ::kill(pid, SIGINT);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 130);
  std::string text = readFile(err);
  EXPECT_NE(text.find("run 1 continues on the bench; abort it with `metabench abort 1`"), std::string::npos)
      << text;
  EXPECT_EQ(api.get("/runs/1").body["state"], "running");  // Ctrl-C on the client did not stop the bench
  ASSERT_EQ(api.post("/runs/1/abort", "").status, 200);
}

TEST(Input, CtrlCOnRunWaitAtATerminalAsksAndAbortsOnYes) {
  auto dir = tempDir("sigint-tty");
  writeFile(dir / "bench.toml", simConfig("real"));
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running());
  Api api(d.port(), dir / "bench.db.token");
  ASSERT_EQ(api.post("/specimens", "{}").status, 201);

  int master = -1;
  pid_t pid = ::forkpty(&master, nullptr, nullptr, nullptr);
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::setenv("METABENCH_SERVER", d.url().c_str(), 1);
    ::execl(METABENCH_CLI_PATH, METABENCH_CLI_PATH, "run", "spring", "--specimen", "1", "--set",
            "speed_mm_s=0.5", "--wait", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  std::string screen;
  auto drain = [&](int ms) {  // reads what the terminal shows (the CLI blocks if nobody reads)
    pollfd p{master, POLLIN, 0};
    char buf[4096];
    while (::poll(&p, 1, ms) > 0) {
      ssize_t n = ::read(master, buf, sizeof buf);
      if (n <= 0) break;
      screen.append(buf, static_cast<std::size_t>(n));
      ms = 0;
    }
  };
  bool running = false;
  for (int i = 0; i < 400 && !running; ++i) {
    drain(25);
    auto r = api.get("/runs/1");
    running = r.status == 200 && r.body["state"] == "running";
  }
  ASSERT_TRUE(running);
  drain(300);
  ::kill(pid, SIGINT);
  for (int i = 0; i < 200 && screen.find("[y/N]") == std::string::npos; ++i) drain(25);
  EXPECT_NE(screen.find("run 1 continues on the bench. Abort the run? [y/N]"), std::string::npos) << screen;
  ASSERT_EQ(::write(master, "y\n", 2), 2);
  int status = 0;
  pid_t reaped = 0;
  for (int i = 0; i < 800 && (reaped = ::waitpid(pid, &status, WNOHANG)) == 0; ++i) {
    drain(25);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));  // the terminal closes before the exit
  }
  ::close(master);
  ASSERT_EQ(reaped, pid) << screen;
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 1) << screen;  // the run did not complete
  EXPECT_EQ(api.get("/runs/1").body["state"], "aborted");
}

TEST(Input, ConfigCrossChecksRefuseTheStartNamingFileAndLine) {
  auto dir = tempDir("crosscheck");
  struct Case {
    std::string from, to, expected;
  };
  std::vector<Case> cases = {
      {"travel_margin_mm = 0.5", "travel_margin_mm = 25",
       "key 'safety.travel_margin_mm': 25 mm at both ends"},
      {"sample_rate_hz = 1000", "sample_rate_hz = 30000",
       "key 'bench.sample_rate_hz': 30000 Hz is faster than gauge 'gauge'"},
      {"max_force_n = 45", "max_force_n = 60", "key 'safety.max_force_n': 60 N exceeds the capacity"},
      {"listen = \"127.0.0.1:18080\"", "listen = \"127.0.0.1\"", "key 'api.listen': expected HOST:PORT"},
      {"listen = \"127.0.0.1:18080\"", "listen = \"127.0.0.1:70000\"", "key 'api.listen': port must be"},
  };
  for (const auto& c : cases) {
    writeFile(dir / "bad.toml", replaced(simConfig(), c.from, c.to));
    auto s = startDaemon(dir, {"--config", (dir / "bad.toml").string(), "--db", (dir / "bad.db").string()});
    EXPECT_EQ(s->code, 2) << c.to;
    EXPECT_NE(s->err.find(c.expected), std::string::npos) << s->err;
    EXPECT_NE(s->err.find("bad.toml:"), std::string::npos) << s->err;
  }
  writeFile(dir / "good.toml", simConfig());
  auto s = startDaemon(dir, {"--config", (dir / "good.toml").string(), "--listen", "nowhere"});
  EXPECT_EQ(s->code, 2);
  EXPECT_NE(s->err.find("--listen: expected HOST:PORT"), std::string::npos) << s->err;
  auto parse = startDaemon(dir, {"--no-such-option"});
  EXPECT_EQ(parse->code, 2);
}

TEST(Input, ListenBeyondLoopbackWarnsAndNeedsTheTokenForReads) {
  auto dir = tempDir("wide");
  writeFile(dir / "bench.toml",
            replaced(simConfig(), "listen = \"127.0.0.1:18080\"", "listen = \"0.0.0.0:0\""));
  auto s = startDaemon(dir, {"--config", (dir / "bench.toml").string(), "--db", (dir / "bench.db").string()});
  ASSERT_EQ(s->code, -1) << s->err;
  EXPECT_NE(s->err.find("warning: the API listens on 0.0.0.0"), std::string::npos) << s->err;
  Api api(s->port, dir / "bench.db.token");
  EXPECT_EQ(api.get("/status", false).status, 401);
  EXPECT_EQ(api.get("/specimens", false).status, 401);
  EXPECT_EQ(api.get("/status", true).status, 200);
  std::string server = "METABENCH_SERVER=http://127.0.0.1:" + std::to_string(s->port) + " ";
  auto without =
      metabench::testing::runCommand(server + METABENCH_CLI_PATH + " status 2>" + (dir / "e").string());
  EXPECT_EQ(without.exit_code, 4);
  EXPECT_NE(readFile(dir / "e").find("requires the API token for every request"), std::string::npos);
  auto with = metabench::testing::runCommand(server + METABENCH_CLI_PATH + " status --json --token-file " +
                                             (dir / "bench.db.token").string());
  EXPECT_EQ(with.exit_code, 0);
}

TEST(Input, ADatabaseThatIsNotMetabenchsIsRefusedUntouched) {
  auto dir = tempDir("foreign");
  writeFile(dir / "bench.toml", simConfig());
  // Not SQLite at all.
  writeFile(dir / "notes.txt", "shopping list\n");
  auto text =
      startDaemon(dir, {"--config", (dir / "bench.toml").string(), "--db", (dir / "notes.txt").string()});
  EXPECT_EQ(text->code, 2);
  EXPECT_NE(text->err.find("is not a SQLite database"), std::string::npos) << text->err;
  EXPECT_EQ(readFile(dir / "notes.txt"), "shopping list\n");
  // SQLite, but somebody else's.
  std::string other = (dir / "other.db").string();
  sqlite3* db = nullptr;
  sqlite3_open(other.c_str(), &db);
  sqlite3_exec(db,
               "CREATE TABLE orders(id INTEGER PRIMARY KEY, item TEXT); INSERT INTO orders(item) VALUES('x')",
               nullptr, nullptr, nullptr);
  sqlite3_close(db);
  std::string before = readFile(other);
  auto foreign = startDaemon(dir, {"--config", (dir / "bench.toml").string(), "--db", other});
  EXPECT_EQ(foreign->code, 2);
  EXPECT_NE(foreign->err.find("is not a metabench database"), std::string::npos) << foreign->err;
  EXPECT_EQ(readFile(other), before);
  EXPECT_FALSE(std::filesystem::exists(other + "-wal"));
  EXPECT_EQ(scalar(other, "SELECT count(*) FROM sqlite_master WHERE name='specimens'"), 0);
  // A metabench database and an empty file are fine.
  writeFile(dir / "empty.db", "");
  auto empty = startDaemon(dir, {"--config", (dir / "bench.toml").string(), "--db",
                                 (dir / "empty.db").string(), "--listen", "127.0.0.1:0"});
  EXPECT_EQ(empty->code, -1) << empty->err;
}
