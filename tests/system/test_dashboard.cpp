// System tests of the web dashboard (README "Dashboard"): metabenchd on the simulated bench, its access rules
// checked over plain HTTP, and the dashboard driven in headless Chromium.
#include <gtest/gtest.h>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "tests/fixtures/postgres_server.h"
#include "tests/system/chromium.h"
#include "tests/system/daemon_process.h"

using metabench::testing::Chromium;
using metabench::testing::DaemonProcess;
using metabench::testing::PostgresServer;
using metabench::testing::readToken;
using metabench::testing::runCommand;
using metabench::testing::simConfig;
using metabench::testing::tempDir;
using metabench::testing::writeFile;
using nlohmann::json;

namespace {

struct Reply {
  int status = 0;
  json body;
  std::string text;
  httplib::Headers headers;
};

Reply reply(const httplib::Result& r) {
  Reply out;
  if (!r) return out;
  out.status = r->status;
  out.text = r->body;
  out.headers = r->headers;
  out.body = json::parse(r->body, nullptr, false);
  return out;
}

// Plain HTTP to the daemon with exactly the headers given (httplib adds Host: 127.0.0.1:PORT unless one is
// given).
struct Http {
  httplib::Client http;
  explicit Http(int port) : http("127.0.0.1", port) { http.set_read_timeout(30, 0); }
  Reply get(const std::string& path, const httplib::Headers& h = {}) {
    return reply(http.Get(path.c_str(), h));
  }
  Reply post(const std::string& path, const httplib::Headers& h, const std::string& body = "{}") {
    return reply(http.Post(path.c_str(), h, body, "application/json"));
  }
};

// A daemon on the simulated bench with its bearer token.
struct Bench {
  metabench::testing::TestDir dir;  // declared first: it goes last, after the daemon
  std::unique_ptr<DaemonProcess> daemon;
  std::string bearer;
  Bench(const std::string& name, const std::string& time) : dir(tempDir(name)) {
    writeFile(dir / "bench.toml", simConfig(time));
    daemon = std::make_unique<DaemonProcess>(dir, (dir / "bench.toml").string(), (dir / "bench.db").string());
    if (daemon->running()) bearer = "Bearer " + readToken(dir / "bench.db.token");
  }
  httplib::Headers auth() const { return {{"Authorization", bearer}}; }
  bool latched() {
    return Http(daemon->port()).get("/api/v1/status", auth()).body["estop"]["latched"].get<bool>();
  }
};

// The session cookie ("name=value") that a login answer sets.
std::string sessionCookie(const Reply& r) {
  for (const auto& [name, value] : r.headers)
    if (name == "Set-Cookie") return value.substr(0, value.find(';'));
  return "";
}

std::string csrfOf(const std::string& html) {
  const std::string marker = "name=\"csrf-token\" content=\"";
  const auto at = html.find(marker);
  if (at == std::string::npos) return "";
  return html.substr(at + marker.size(), html.find('"', at + marker.size()) - at - marker.size());
}

// Saves a PNG of the page as it is now.
void screenshot(Chromium& browser, const std::string& page, const std::filesystem::path& file) {
  auto shot = browser.send("Page.captureScreenshot", {{"format", "png"}}, page);
  const std::string png = metabench::testing::base64Decode(shot["data"].get<std::string>());
  EXPECT_EQ(png.substr(1, 3), "PNG");
  writeFile(file, png);
}

}  // namespace

TEST(Dashboard, NoSessionIsRefusedWithNothingChanged) {
  Bench b("dash-nosession", "simulated");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Http http(b.daemon->port());
  for (const char* path : {"/", "/runs/1", "/dashboard.js", "/api/v1/status", "/api/v1/runs",
                           "/api/v1/devices", "/api/v1/dashboard/live/1", "/api/v1/runs/1/report.svg"}) {
    EXPECT_EQ(http.get(path).status, 401) << path;
  }
  auto refused = http.get("/api/v1/status");
  EXPECT_EQ(refused.body["error"]["code"], "unauthorised");
  // The page says how to get in.
  EXPECT_NE(http.get("/").text.find("metabench dashboard"), std::string::npos);
  EXPECT_EQ(http.post("/api/v1/estop", {}).status, 401);
  EXPECT_EQ(http.post("/api/v1/specimens", {}, R"({"type": "bistable_spring"})").status, 401);
  EXPECT_EQ(http.post("/api/v1/dashboard/login-code", {}).status, 401);
  // A made-up session cookie is no session.
  httplib::Headers forged{
      {"Cookie", "metabench_session_" + std::to_string(b.daemon->port()) + "=" + std::string(32, 'f')}};
  EXPECT_EQ(http.get("/api/v1/status", forged).status, 401);
  EXPECT_EQ(http.post("/api/v1/estop", forged).status, 401);
  EXPECT_FALSE(b.latched());
  EXPECT_EQ(http.get("/api/v1/specimens", b.auth()).body.size(), 0u);
  // The CLI on this machine finds the token by itself, for reads as for changes.
  auto status = b.daemon->cli("status --json");
  EXPECT_EQ(status.exit_code, 0) << status.out;
  EXPECT_EQ(json::parse(status.out)["estop"]["latched"], false);
}

TEST(Dashboard, AForgedHostIsRefusedEvenWithTheToken) {
  Bench b("dash-host", "simulated");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Http http(b.daemon->port());
  const std::string port = std::to_string(b.daemon->port());
  const std::vector<std::string> foreign = {"evil.example:" + port, "attacker.test", "127.0.0.1:1",
                                            "localhost.evil:" + port};
  for (const std::string& host : foreign) {
    httplib::Headers h{{"Host", host}, {"Authorization", b.bearer}};
    auto r = http.post("/api/v1/estop", h);
    EXPECT_EQ(r.status, 403) << host;
    EXPECT_EQ(r.body["error"]["code"], "forbidden-host") << host;
    EXPECT_EQ(http.get("/api/v1/status", h).status, 403) << host;
    EXPECT_EQ(http.get("/", h).status, 403) << host;
    EXPECT_EQ(http.get("/api/v1/no/such/path", h).status, 403) << host;
    EXPECT_EQ(http.get("/login?code=x", {{"Host", host}}).status, 403) << host;
  }
  EXPECT_FALSE(b.latched());
  // The daemon's own names pass.
  for (const std::string& host : std::vector<std::string>{"127.0.0.1:" + port, "localhost:" + port}) {
    EXPECT_EQ(http.get("/api/v1/status", {{"Host", host}, {"Authorization", b.bearer}}).status, 200) << host;
  }
}

TEST(Dashboard, ALoginCodeOpensOneSessionWhosePostsNeedTheCsrfToken) {
  Bench b("dash-login", "simulated");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Http http(b.daemon->port());
  // `metabench dashboard` asks with the token and prints the link.
  auto cli = b.daemon->cli("dashboard --no-open --json");
  ASSERT_EQ(cli.exit_code, 0) << cli.out;
  const json link = json::parse(cli.out);
  const std::string url = link["url"];
  const std::string base = "http://127.0.0.1:" + std::to_string(b.daemon->port());
  ASSERT_EQ(url.rfind(base + "/login?code=", 0), 0u) << url;
  const std::string path = url.substr(base.size());

  auto login = http.get(path);
  EXPECT_EQ(login.status, 303);
  EXPECT_EQ(login.headers.find("Location")->second, "/");
  std::string set_cookie;
  for (const auto& [name, value] : login.headers)
    if (name == "Set-Cookie") set_cookie = value;
  EXPECT_NE(set_cookie.find("HttpOnly"), std::string::npos) << set_cookie;
  EXPECT_NE(set_cookie.find("SameSite=Strict"), std::string::npos) << set_cookie;
  const std::string cookie = sessionCookie(login);
  ASSERT_FALSE(cookie.empty());

  // The code worked once: used again, it opens nothing.
  auto again = http.get(path);
  EXPECT_EQ(again.status, 401);
  EXPECT_TRUE(sessionCookie(again).empty());

  // The session reads pages and the API; the page carries its CSRF token.
  auto page = http.get("/", {{"Cookie", cookie}});
  ASSERT_EQ(page.status, 200);
  const std::string csrf = csrfOf(page.text);
  ASSERT_EQ(csrf.size(), 32u) << page.text.substr(0, 400);
  EXPECT_EQ(http.get("/api/v1/status", {{"Cookie", cookie}}).status, 200);
  EXPECT_EQ(http.get("/dashboard.js", {{"Cookie", cookie}}).status, 200);

  // A POST on the cookie alone, with a wrong token, or from another site changes nothing.
  auto bare = http.post("/api/v1/estop", {{"Cookie", cookie}});
  EXPECT_EQ(bare.status, 403);
  EXPECT_EQ(bare.body["error"]["code"], "csrf");
  EXPECT_EQ(http.post("/api/v1/estop", {{"Cookie", cookie}, {"X-CSRF-Token", std::string(32, '0')}}).status,
            403);
  EXPECT_EQ(http.post("/api/v1/estop",
                      {{"Cookie", cookie}, {"X-CSRF-Token", csrf}, {"Origin", "http://evil.example"}})
                .status,
            403);
  EXPECT_EQ(http.post("/api/v1/estop",
                      {{"Cookie", cookie}, {"X-CSRF-Token", csrf}, {"Sec-Fetch-Site", "cross-site"}})
                .status,
            403);
  EXPECT_EQ(http.post("/api/v1/specimens", {{"Cookie", cookie}}, R"({"type": "bistable_spring"})").status,
            403);
  EXPECT_FALSE(b.latched());
  EXPECT_EQ(http.get("/api/v1/specimens", b.auth()).body.size(), 0u);
  // A session cannot mint login codes: that takes the token.
  EXPECT_EQ(http.post("/api/v1/dashboard/login-code", {{"Cookie", cookie}, {"X-CSRF-Token", csrf}}).status,
            403);

  // With its token, the session's e-stop latches and its reset clears it.
  httplib::Headers browser{
      {"Cookie", cookie}, {"X-CSRF-Token", csrf}, {"Origin", base}, {"Sec-Fetch-Site", "same-origin"}};
  EXPECT_EQ(http.post("/api/v1/estop", browser).status, 200);
  EXPECT_TRUE(b.latched());
  EXPECT_EQ(http.post("/api/v1/estop/reset", browser).status, 200);
  EXPECT_FALSE(b.latched());
}

TEST(Dashboard, ARunPageShowsTheReportPicture) {
  Bench b("dash-report", "simulated");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  auto add = b.daemon->cli("specimen add --type bistable_spring --label R-1 --json");
  ASSERT_EQ(add.exit_code, 0) << add.out;
  auto run = b.daemon->cli("run spring --specimen " + std::to_string(json::parse(add.out)["id"].get<int>()) +
                           " --wait --json");
  ASSERT_EQ(run.exit_code, 0) << run.out;
  const std::string id = std::to_string(json::parse(run.out)["id"].get<int>());
  Http http(b.daemon->port());
  auto svg = http.get("/api/v1/runs/" + id + "/report.svg", b.auth());
  ASSERT_EQ(svg.status, 200) << svg.text.substr(0, 300);
  EXPECT_NE(svg.text.find("<svg"), std::string::npos);
  EXPECT_NE(svg.text.find("R-1"), std::string::npos);  // the report's title names the specimen
  // The same picture as `metabench report` draws.
  auto report = b.daemon->cli("report " + id + " -o " + (b.dir / "r.svg").string());
  ASSERT_EQ(report.exit_code, 0);
  EXPECT_EQ(metabench::testing::readFile(b.dir / "r.svg"), svg.text);
  // The stored curve, decimated.
  auto curve = http.get("/api/v1/dashboard/curve/" + id + "?max_points=300", b.auth());
  ASSERT_EQ(curve.status, 200);
  EXPECT_LE(curve.body["samples"].size(), 300u);
  EXPECT_GT(curve.body["samples"].size(), 100u);
  EXPECT_GT(curve.body["sample_count"].get<int>(), 1000);
  EXPECT_EQ(http.get("/api/v1/runs/999/report.svg", b.auth()).status, 404);
}

// The dashboard in a real browser: login through the link, the bench status, a run's live curve growing, the
// e-stop pressed on the page stopping the run and showing its latch, and a browser without the session
// refused. Saves a screenshot of the live run as dashboard.png in the test's folder (kept when the test fails
// or with METABENCH_KEEP_TEST_DIRS=1).
TEST(Dashboard, InHeadlessChromium) {
  if (!std::filesystem::exists(metabench::testing::kChromiumPath))
    GTEST_SKIP() << metabench::testing::kChromiumPath << " is missing (Debian package chromium)";
  Bench b("dash-browser", "real");
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  Http http(b.daemon->port());
  auto add = http.post("/api/v1/specimens", b.auth(), R"({"type": "bistable_spring", "label": "DB-1"})");
  ASSERT_EQ(add.status, 201) << add.text;
  const int specimen = add.body["id"];
  // A finished run first, so that the list of runs has one.
  auto first = b.daemon->cli("run spring --specimen " + std::to_string(specimen) + " --wait --json");
  ASSERT_EQ(first.exit_code, 0) << first.out;

  Chromium browser(b.dir / "profile", b.dir / "chromium.log");
  const std::string page = browser.openPage();
  browser.send("Emulation.setDeviceMetricsOverride",
               {{"width", 1400}, {"height", 800}, {"deviceScaleFactor", 1}, {"mobile", false}}, page);
  auto link = b.daemon->cli("dashboard --no-open --json");
  ASSERT_EQ(link.exit_code, 0) << link.out;
  browser.send("Page.navigate", {{"url", json::parse(link.out)["url"]}}, page);
  ASSERT_TRUE(
      browser.waitFor(page, "location.pathname === '/' && document.body.dataset.estop === 'clear'", 20))
      << browser.evaluate(page, "document.documentElement.outerHTML").dump().substr(0, 2000);
  EXPECT_TRUE(
      browser.waitFor(page, "document.getElementById('bench-name').textContent.includes('simulated')", 10));
  EXPECT_TRUE(browser.waitFor(page, "document.querySelectorAll('#devices tbody tr').length >= 2", 10));
  EXPECT_TRUE(browser.waitFor(page, "document.querySelector('#runs tbody a[href=\"/runs/1\"]')", 10));

  // A slow run, started through the API: the page follows it and its curve grows.
  auto run =
      http.post("/api/v1/runs", b.auth(),
                json{{"method", "spring"}, {"specimen", specimen}, {"params", {{"speed_mm_s", 0.4}}}}.dump());
  ASSERT_EQ(run.status, 201) << run.text;
  const std::string id = std::to_string(run.body["id"].get<int>());
  const std::string points = "+document.getElementById('live-plot').dataset.points";
  ASSERT_TRUE(browser.waitFor(
      page, "document.getElementById('active').dataset.run === '" + id + "' && " + points + " > 20", 30));
  const int early = browser.evaluate(page, points).get<int>();
  ASSERT_TRUE(browser.waitFor(page, points + " > " + std::to_string(early + 100), 30)) << early;
  const int later = browser.evaluate(page, points).get<int>();
  EXPECT_GT(later, early);
  EXPECT_EQ(http.get("/api/v1/runs/" + id, b.auth()).body["state"], "running");

  // The screenshot once the spring has been pushed past its snap.
  EXPECT_TRUE(browser.waitFor(page, "Math.max(...live.points.map(p => p[0])) > 8.5", 45));
  screenshot(browser, page, b.dir / "dashboard.png");
  // The force axis's title stays left of its tick labels, with samples and while waiting for them.
  const std::string title_clear =
      "+c.dataset.yTitleRight > 0 && +c.dataset.yTitleRight < +c.dataset.yTicksLeft";
  EXPECT_EQ(browser.evaluate(page, "(c => " + title_clear + ")(document.getElementById('live-plot'))"), true)
      << browser.evaluate(page, "JSON.stringify(document.getElementById('live-plot').dataset)").dump();
  EXPECT_EQ(
      browser.evaluate(page,
                       "(() => { const c = document.createElement('canvas'); c.style.width = '600px';"
                       " c.style.height = '300px'; document.body.append(c); new CurvePlot(c).setPoints([]);"
                       " const clear = " +
                           title_clear + "; c.remove(); return clear; })()"),
      true);

  // The e-stop on the page: the run stops, the latch shows, and its reset clears it.
  const std::string latch_shown =
      "getComputedStyle(document.getElementById('estop-latched')).display !== 'none'";
  EXPECT_EQ(browser.evaluate(page, latch_shown), false);
  browser.evaluate(page, "document.getElementById('estop').click()");
  EXPECT_TRUE(browser.waitFor(page, "document.body.dataset.estop === 'latched' && " + latch_shown, 10));
  screenshot(browser, page, b.dir / "dashboard-latched.png");
  EXPECT_TRUE(b.latched());
  bool stopped = false;
  for (int i = 0; i < 100 && !stopped; ++i) {
    stopped = http.get("/api/v1/runs/" + id, b.auth()).body["state"] != "running";
    if (!stopped) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(stopped);
  EXPECT_EQ(http.get("/api/v1/runs/" + id, b.auth()).body["state"], "aborted");
  EXPECT_EQ(http.get("/api/v1/status", b.auth()).body["estop"]["reason"],
            "estop: emergency stop from the dashboard");
  EXPECT_TRUE(
      browser.waitFor(page, "document.getElementById('estop-reason').textContent.includes('dashboard')", 5));
  EXPECT_TRUE(browser.waitFor(page, "document.getElementById('active').dataset.state === 'aborted'", 10));
  browser.evaluate(page, "document.getElementById('estop-reset').click()");
  EXPECT_TRUE(browser.waitFor(page, "document.body.dataset.estop === 'clear' && !(" + latch_shown + ")", 10));
  EXPECT_FALSE(b.latched());

  // The run's page: its results and its report picture.
  browser.send("Page.navigate", {{"url", b.daemon->url() + "/runs/1"}}, page);
  EXPECT_TRUE(browser.waitFor(page, "document.querySelectorAll('#results tbody tr').length >= 6", 15));
  EXPECT_TRUE(browser.waitFor(page, "document.getElementById('report').naturalWidth > 100", 15));
  screenshot(browser, page, b.dir / "run-page.png");

  // Another browser profile's context holds no session: the page and the API refuse it.
  const std::string context = browser.send("Target.createBrowserContext")["browserContextId"];
  const std::string stranger = browser.openPage(context);
  browser.send("Page.navigate", {{"url", b.daemon->url() + "/"}}, stranger);
  EXPECT_TRUE(browser.waitFor(stranger, "document.title.includes('Not logged in')", 15));
  EXPECT_EQ(browser.evaluate(stranger, "fetch('/api/v1/status').then(r => r.status)"), 401);
  EXPECT_EQ(browser.evaluate(stranger, "fetch('/api/v1/estop', {method: 'POST'}).then(r => r.status)"), 401);
  EXPECT_FALSE(b.latched());
}

// The lab view: with [lab] the home page lists the lab's benches and what each runs, read by the daemon from
// the lab database (GET /api/v1/lab/benches); "lab unreachable" once the lab server is gone, while the rest
// of the page works on. Saves dashboard-lab.png and dashboard-lab-unreachable.png in the test's folder (kept
// when the test fails or with METABENCH_KEEP_TEST_DIRS=1).
TEST(Dashboard, LabViewShowsTheBenchesOfTheLabAndWhenItIsUnreachable) {
  if (!std::filesystem::exists(metabench::testing::kChromiumPath))
    GTEST_SKIP() << metabench::testing::kChromiumPath << " is missing (Debian package chromium)";
  std::unique_ptr<PostgresServer> pg;
  try {
    pg = std::make_unique<PostgresServer>("dashboard", &metabench::testing::testFailed);
  } catch (const std::exception& e) {
    GTEST_SKIP() << "no PostgreSQL 15 server for the lab view: " << e.what();
  }
  const std::string url = pg->createDatabase("lab");
  auto init = runCommand(std::string(METABENCH_CLI_PATH) + " lab init --url '" + url + "' 2>&1");
  ASSERT_EQ(init.exit_code, 0) << init.out;
  // Without [lab] there is nothing to show.
  Bench plain("dash-nolab", "simulated");
  ASSERT_TRUE(plain.daemon->running()) << plain.daemon->stderrText();
  EXPECT_EQ(Http(plain.daemon->port()).get("/api/v1/lab/benches", plain.auth()).body,
            json({{"configured", false}}));

  auto labBench = [&url](const std::string& name, const std::string& time, const std::string& id) {
    auto b = std::make_unique<Bench>(name, time);
    std::string config = simConfig(time);
    const std::string bench_name = "name = \"simulated bench\"";
    config.replace(config.find(bench_name), bench_name.size(),
                   "name = \"simulated bench " + id + "\"\nid = \"" + id + "\"");
    config.replace(config.find("[api]"), 5, "[lab]\nurl = \"" + url + "\"\npush_interval_s = 0.2\n\n[api]");
    writeFile(b->dir / "bench.toml", config);
    b->daemon->stop(SIGTERM);
    b->daemon = std::make_unique<DaemonProcess>(b->dir, (b->dir / "bench.toml").string(),
                                                (b->dir / "bench.db").string());
    b->bearer = "Bearer " + readToken(b->dir / "bench.db.token");
    return b;
  };
  auto a = labBench("dash-lab-a", "real", "bench-a");
  auto other = labBench("dash-lab-b", "simulated", "bench-b");
  ASSERT_TRUE(a->daemon->running()) << a->daemon->stderrText();
  ASSERT_TRUE(other->daemon->running()) << other->daemon->stderrText();
  Http http(a->daemon->port());
  // bench-b has done a run and is idle; bench-a runs a slow one.
  auto add_b = other->daemon->cli("specimen add --type bistable_spring --label LB-1 --batch B3 --json");
  ASSERT_EQ(add_b.exit_code, 0) << add_b.out;
  ASSERT_EQ(other->daemon
                ->cli("run spring --specimen " + std::to_string(json::parse(add_b.out)["id"].get<int>()) +
                      " --wait")
                .exit_code,
            0);
  ASSERT_EQ(other->daemon->cli("lab push --timeout 60").exit_code, 0) << other->daemon->stderrText();
  auto add = http.post("/api/v1/specimens", a->auth(),
                       R"({"type": "bistable_spring", "label": "LA-1", "batch": "B3"})");
  ASSERT_EQ(add.status, 201) << add.text;
  auto run = http.post(
      "/api/v1/runs", a->auth(),
      json{{"method", "spring"}, {"specimen", add.body["id"]}, {"params", {{"speed_mm_s", 0.2}}}}.dump());
  ASSERT_EQ(run.status, 201) << run.text;
  const int run_id = run.body["id"];
  ASSERT_EQ(a->daemon->cli("lab push --timeout 60").exit_code, 0) << a->daemon->stderrText();

  json lab;
  for (int i = 0; i < 100; ++i) {
    lab = http.get("/api/v1/lab/benches", a->auth()).body;
    if (lab["reachable"] == true && lab["benches"].size() == 2 && lab["benches"][0]["runs"].size() == 1 &&
        lab["benches"][0]["runs"][0]["state"] == "running")
      break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_EQ(lab["configured"], true) << lab.dump();
  ASSERT_EQ(lab["reachable"], true) << lab.dump();
  ASSERT_EQ(lab["benches"].size(), 2u) << lab.dump();
  EXPECT_EQ(lab["benches"][0]["bench"], "bench-a");
  ASSERT_EQ(lab["benches"][0]["runs"].size(), 1u) << lab.dump();
  EXPECT_EQ(lab["benches"][0]["runs"][0]["local_id"], run_id);
  EXPECT_EQ(lab["benches"][0]["runs"][0]["state"], "running");
  EXPECT_EQ(lab["benches"][0]["runs"][0]["label"], "LA-1");
  EXPECT_EQ(lab["benches"][1]["bench"], "bench-b");
  EXPECT_TRUE(lab["benches"][1]["runs"].empty()) << lab.dump();  // idle
  EXPECT_TRUE(lab["benches"][1]["last_seen"].is_string());

  Chromium browser(a->dir / "profile", a->dir / "chromium.log");
  const std::string page = browser.openPage();
  browser.send("Emulation.setDeviceMetricsOverride",
               {{"width", 1400}, {"height", 1000}, {"deviceScaleFactor", 1}, {"mobile", false}}, page);
  auto link = a->daemon->cli("dashboard --no-open --json");
  ASSERT_EQ(link.exit_code, 0) << link.out;
  browser.send("Page.navigate", {{"url", json::parse(link.out)["url"]}}, page);
  const std::string rows = "document.querySelectorAll('#lab-benches tbody tr')";
  ASSERT_TRUE(browser.waitFor(page,
                              "!document.getElementById('lab-card').hidden && " + rows + ".length === 2 && " +
                                  rows + "[0].textContent.includes('running') && " + rows +
                                  "[0].textContent.includes('LA-1') && " + rows +
                                  "[1].textContent.includes('idle')",
                              20))
      << browser.evaluate(page, "document.getElementById('lab-card').outerHTML").dump();
  screenshot(browser, page, a->dir / "dashboard-lab.png");

  // The lab server goes away: the endpoint answers within its timeout, the page says so, the run goes on.
  pg->stop("fast");
  const auto t0 = std::chrono::steady_clock::now();
  auto down = http.get("/api/v1/lab/benches", a->auth());
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 10);
  EXPECT_EQ(down.status, 200);
  EXPECT_EQ(down.body["reachable"], false) << down.text;
  EXPECT_TRUE(down.body["error"].is_string()) << down.text;
  EXPECT_TRUE(browser.waitFor(page,
                              "document.getElementById('lab-card').dataset.reachable === 'false' && "
                              "document.getElementById('lab-note').textContent === 'lab unreachable'",
                              20));
  screenshot(browser, page, a->dir / "dashboard-lab-unreachable.png");
  EXPECT_EQ(http.get("/api/v1/runs/" + std::to_string(run_id), a->auth()).body["state"], "running");
  std::printf("lab view screenshots in %s\n", a->dir.path().c_str());
}
