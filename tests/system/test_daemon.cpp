// System tests: metabenchd on the simulated bench, driven through its HTTP API and the CLI, asserting on the
// database it writes.
#include <gtest/gtest.h>

#include <sqlite3.h>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "analysis/spring/spring_features.h"
#include "tests/system/daemon_process.h"

using metabench::testing::DaemonProcess;
using metabench::testing::readFile;
using metabench::testing::scalar;
using metabench::testing::simConfig;
using metabench::testing::tempDir;
using metabench::testing::text;
using metabench::testing::writeFile;
using nlohmann::json;

namespace {

struct Api {
  httplib::Client http;
  std::string token;
  Api(const DaemonProcess& d, const std::filesystem::path& token_file) : http("127.0.0.1", d.port()) {
    http.set_read_timeout(60, 0);
    token = readFile(token_file);
    token.erase(token.find_last_not_of("\n") + 1);
  }
  std::pair<int, json> get(const std::string& path) {
    auto r = http.Get(("/api/v1" + path).c_str());
    if (!r) return {0, json()};
    return {r->status, json::parse(r->body, nullptr, false)};
  }
  std::pair<int, json> post(const std::string& path, const std::string& body, bool auth = true) {
    httplib::Headers h;
    if (auth) h.emplace("Authorization", "Bearer " + token);
    auto r = http.Post(("/api/v1" + path).c_str(), h, body, "application/json");
    if (!r) return {0, json()};
    return {r->status, json::parse(r->body, nullptr, false)};
  }
};

}  // namespace

TEST(System, SpringRunMeasuresTheHiddenTruthAndStoresEverything) {
  auto dir = tempDir("spring");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running()) << d.stderrText();

  auto add = d.cli("specimen add --type bistable_spring --label T-1 --json");
  ASSERT_EQ(add.exit_code, 0) << add.out;
  auto specimen = json::parse(add.out);
  std::int64_t id = specimen["id"];

  auto run = d.cli("run spring --specimen " + std::to_string(id) + " --wait --json");
  ASSERT_EQ(run.exit_code, 0) << run.out;
  auto r = json::parse(run.out);
  EXPECT_EQ(r["state"], "completed") << r.dump(2);
  EXPECT_EQ(r["method"], "spring");
  EXPECT_EQ(r["specimen"], id);
  const char* names[] = {"charge_force_n",   "trigger_force_n",   "stroke_mm",
                         "charge_energy_mj", "trigger_energy_mj", "output_energy_mj"};
  for (const char* name : names) {
    ASSERT_TRUE(r["results"].contains(name)) << name;
    const auto& q = r["results"][name];
    ASSERT_TRUE(q["measured"].is_number()) << name << " " << q.dump();
    ASSERT_TRUE(q["predicted"].is_number()) << name;
    ASSERT_TRUE(q["sim_truth"].is_number()) << name;
    double m = q["measured"], t = q["sim_truth"], p = q["predicted"];
    // Measured within 2 % of the virtual specimen's hidden truth.
    EXPECT_NEAR(m, t, 0.02 * std::abs(t)) << name;
    EXPECT_GT(p, 0) << name;
  }
  // The nominal prediction misses what the hidden deviation implies: the print is 15 % stiffer (E) and 2 %
  // thicker, and its losses raise the push and pull forces, so forces and charge/trigger energies come out
  // well above the prediction, far beyond the measurement error.
  for (const char* name : {"charge_force_n", "trigger_force_n", "charge_energy_mj", "trigger_energy_mj"}) {
    double t = r["results"][name]["sim_truth"], p = r["results"][name]["predicted"];
    EXPECT_GT(t / p, 1.15) << name;
  }
  // The elastic prediction returns everything it took; the printed part does not.
  EXPECT_NEAR(r["results"]["output_energy_mj"]["predicted"].get<double>(),
              r["results"]["charge_energy_mj"]["predicted"].get<double>(),
              0.02 * r["results"]["charge_energy_mj"]["predicted"].get<double>());
  EXPECT_EQ(r["results"]["bistable"]["measured"], 1.0);
  EXPECT_EQ(r["results"]["charge_force_n"]["unit"], "N");
  // Output energy is 65-75 % of charge energy, as the thesis measured on printed springs.
  double ratio = r["results"]["output_energy_mj"]["measured"].get<double>() /
                 r["results"]["charge_energy_mj"]["measured"].get<double>();
  EXPECT_GT(ratio, 0.65);
  EXPECT_LT(ratio, 0.75);

  // The database: samples without gaps, the frozen method and bench config, the contact event.
  std::string run_id = std::to_string(r["id"].get<std::int64_t>());
  std::int64_t n = scalar(db, "SELECT count(*) FROM samples WHERE run_id=" + run_id);
  EXPECT_GT(n, 1000);
  EXPECT_EQ(scalar(db, "SELECT max(seq) + 1 FROM samples WHERE run_id=" + run_id), n);
  EXPECT_EQ(scalar(db, "SELECT sample_count FROM runs WHERE id=" + run_id), n);
  EXPECT_NE(text(db, "SELECT bench_config FROM runs WHERE id=" + run_id).find("[devices.gauge]"),
            std::string::npos);
  EXPECT_NE(text(db, "SELECT method_params FROM runs WHERE id=" + run_id).find("max_force_n"),
            std::string::npos);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM events WHERE kind='contact' AND run_id=" + run_id), 1);

  // show prints the same record; export writes the samples.
  auto show = d.cli("show " + run_id + " --json");
  ASSERT_EQ(show.exit_code, 0);
  EXPECT_EQ(json::parse(show.out)["results"], r["results"]);
  auto exported = d.cli("export " + run_id + " --format csv -o " + (dir / "s.csv").string());
  ASSERT_EQ(exported.exit_code, 0);
  std::string csv = readFile(dir / "s.csv");
  EXPECT_EQ(csv.rfind("seq,t_s,position_mm,force_n,deflection_mm,phase,cycle,discarded\n", 0), 0u);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), n + 1);
}

TEST(System, ReportDrawsThePredictionStoredWithTheRun) {
  auto dir = tempDir("report");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running()) << d.stderrText();
  Api api(d, dir / "bench.db.token");
  auto add = d.cli("specimen add --type bistable_spring --label R-1 --json");
  ASSERT_EQ(add.exit_code, 0) << add.out;
  std::string specimen = std::to_string(json::parse(add.out)["id"].get<std::int64_t>());
  auto run = d.cli("run spring --specimen " + specimen + " --set speed_mm_s=2 --wait --json");
  ASSERT_EQ(run.exit_code, 0) << run.out;
  std::string id = std::to_string(json::parse(run.out)["id"].get<std::int64_t>());
  auto show = d.cli("show " + id + " --json");
  ASSERT_EQ(show.exit_code, 0);
  const json shown = json::parse(show.out)["results"];

  // The curve was stored once, at submission, in the predictions table (schema version 2 on).
  EXPECT_EQ(text(db, "SELECT value FROM meta WHERE key='schema_version'"), "8");
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM predictions WHERE run_id=" + id), 1);
  auto [status, data] = api.get("/runs/" + id + "/report-data");
  ASSERT_EQ(status, 200);
  ASSERT_TRUE(data["prediction"].is_object()) << "report-data carries no stored prediction";
  const auto& pred = data["prediction"];
  ASSERT_EQ(pred["push"].size(), 800u);
  ASSERT_EQ(pred["return"].size(), 800u);
  // The report's predicted values are show's, exactly, and the stored curve is the one they came from.
  std::vector<metabench::analysis::CurvePoint> push, back;
  for (const auto& p : pred["push"]) push.push_back({p[0].get<double>(), p[1].get<double>()});
  for (const auto& p : pred["return"]) back.push_back({p[0].get<double>(), p[1].get<double>()});
  const auto a = metabench::analysis::analyzeSpring(push, back);
  const std::pair<const char*, double> from_curve[] = {{"charge_force_n", a.quantities.charge_force_n},
                                                       {"trigger_force_n", a.quantities.trigger_force_n},
                                                       {"stroke_mm", a.quantities.stroke_mm},
                                                       {"charge_energy_mj", a.quantities.charge_energy_mj},
                                                       {"trigger_energy_mj", a.quantities.trigger_energy_mj},
                                                       {"output_energy_mj", a.quantities.output_energy_mj}};
  for (const auto& [name, value] : from_curve) {
    ASSERT_TRUE(shown[name]["predicted"].is_number()) << name;
    EXPECT_EQ(data["run"]["results"][name]["predicted"].get<double>(), shown[name]["predicted"].get<double>())
        << name;
    EXPECT_EQ(value, shown[name]["predicted"].get<double>()) << name;
  }
  EXPECT_EQ(pred["key_points"]["charge_peak_n"].get<double>(), a.points.charge_peak_n);
  EXPECT_EQ(pred["key_points"]["stable_mm"].get<double>(), a.points.stable_mm);

  // The picture draws the stored curve (all 800 points of the predicted push) and prints show's numbers.
  auto report = d.cli("report " + id + " -o " + (dir / "r.svg").string());
  ASSERT_EQ(report.exit_code, 0) << report.out;
  const std::string svg = readFile(dir / "r.svg");
  std::size_t longest_pred_push = 0;
  for (auto pos = svg.find("<polyline fill=\"none\" stroke=\"#d84315\""); pos != std::string::npos;
       pos = svg.find("<polyline fill=\"none\" stroke=\"#d84315\"", pos + 1)) {
    auto from = svg.find("points=\"", pos) + 8, to = svg.find('"', from);
    std::string pts = svg.substr(from, to - from);
    longest_pred_push =
        std::max(longest_pred_push, static_cast<std::size_t>(std::count(pts.begin(), pts.end(), ',')));
  }
  EXPECT_EQ(longest_pred_push, 800u);
  // The table's three significant figures.
  const double f = shown["charge_force_n"]["predicted"].get<double>();
  char charge[32];
  std::snprintf(charge, sizeof charge,
                f >= 100  ? ">%.0f<"
                : f >= 10 ? ">%.1f<"
                : f >= 1  ? ">%.2f<"
                          : ">%.3f<",
                f);
  EXPECT_NE(svg.find(charge), std::string::npos) << charge;
  EXPECT_NE(svg.find("the prediction is elastic (no losses)"), std::string::npos);
}

TEST(System, RefusesLimitsBeyondTheBenchBeforeAnythingMoves) {
  auto dir = tempDir("refuse");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running());
  auto add = d.cli("specimen add --type bistable_spring --json");
  std::int64_t id = json::parse(add.out)["id"];
  auto run =
      d.cli("run spring --specimen " + std::to_string(id) + " --set max_force_n=1000000 --wait --json");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_NE(run.out.find("exceeds the bench force limit"), std::string::npos) << run.out;
  auto far = d.cli("run spring --specimen " + std::to_string(id) + " --set travel_mm=200 --json");
  EXPECT_NE(far.exit_code, 0);
  EXPECT_NE(far.out.find("exceeds stage"), std::string::npos) << far.out;
  auto bad = d.cli("run spring --specimen " + std::to_string(id) + " --set speed=3 --json");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.out.find("unknown parameter 'speed'"), std::string::npos) << bad.out;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM runs"), 0);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM samples"), 0);
}

TEST(System, ApiRejectsUnauthorisedAndMalformedRequestsAndStaysUp) {
  auto dir = tempDir("api");
  writeFile(dir / "bench.toml", simConfig());
  DaemonProcess d(dir, (dir / "bench.toml").string(), (dir / "bench.db").string());
  ASSERT_TRUE(d.running());
  Api api(d, dir / "bench.db.token");
  auto [s1, b1] = api.post("/specimens", R"({"type": "bistable_spring"})", false);
  EXPECT_EQ(s1, 401);
  EXPECT_EQ(b1["error"]["code"], "unauthorised");
  api.token = "0000";
  EXPECT_EQ(api.post("/estop", "{}").first, 401);
  api.token = readFile(dir / "bench.db.token");
  api.token.erase(api.token.find_last_not_of("\n") + 1);
  auto [s2, b2] = api.post("/specimens", "{not json", true);
  EXPECT_EQ(s2, 400);
  EXPECT_EQ(b2["error"]["code"], "bad-json");
  auto [s3, b3] =
      api.post("/specimens", R"({"type": "bistable_spring", "params": {"arm_angle_deg": "steep"}})");
  EXPECT_EQ(s3, 400);
  auto [s4, b4] = api.post("/specimens", R"({"type": "bistable_spring", "params": {"no_such_param": 1}})");
  EXPECT_EQ(s4, 422);
  EXPECT_NE(b4["error"]["message"].get<std::string>().find("no_such_param"), std::string::npos);
  EXPECT_EQ(api.get("/runs/abc").first, 400);
  EXPECT_EQ(api.get("/runs/999").first, 404);
  EXPECT_EQ(api.get("/nothing/here").first, 404);
  auto [s5, b5] = api.post("/runs", R"({"method": "spring", "specimen": 42})");
  EXPECT_EQ(s5, 404);
  auto [s6, b6] = api.post("/runs", R"([1, 2, 3])");
  EXPECT_EQ(s6, 400);
  auto [s7, b7] = api.get("/status");
  EXPECT_EQ(s7, 200);
  EXPECT_EQ(b7["estop"]["latched"], false);
  // The token file is readable by its owner only.
  auto perms = std::filesystem::status(dir / "bench.db.token").permissions();
  EXPECT_EQ(perms & (std::filesystem::perms::group_all | std::filesystem::perms::others_all),
            std::filesystem::perms::none);
}

TEST(System, EstopIsLatchedUntilReset) {
  auto dir = tempDir("estop");
  writeFile(dir / "bench.toml", simConfig());
  DaemonProcess d(dir, (dir / "bench.toml").string(), (dir / "bench.db").string());
  ASSERT_TRUE(d.running());
  auto add = d.cli("specimen add --json");
  std::int64_t id = json::parse(add.out)["id"];
  ASSERT_EQ(d.cli("estop --reason test --json").exit_code, 0);
  auto refused = d.cli("run spring --specimen " + std::to_string(id) + " --wait --json");
  EXPECT_NE(refused.exit_code, 0);
  EXPECT_NE(refused.out.find("latched"), std::string::npos) << refused.out;
  ASSERT_EQ(d.cli("estop --reset --json").exit_code, 0);
  auto ok = d.cli("run spring --specimen " + std::to_string(id) + " --wait --json");
  EXPECT_EQ(ok.exit_code, 0) << ok.out;
}

TEST(System, BadConfigsAreRefusedNamingFileLineAndKey) {
  auto dir = tempDir("config");
  struct Case {
    std::string from, to, expected;
  };
  std::vector<Case> cases = {
      {"capacity_n = 50", "capacity_n = 50\ncapacty_n = 3", "key 'devices.gauge.capacty_n': unknown key"},
      {"capacity_n = 50", "capacity_n = \"fifty\"", "key 'devices.gauge.capacity_n': expected a number"},
      {"max_speed_mm_s = 20", "max_speed_mm_s = -4",
       "key 'devices.stage.max_speed_mm_s': value -4 is out of range"},
      {"driver = \"sim-gauge\"", "driver = \"mark-11\"", "unknown driver 'mark-11'"},
      {"sample_rate_hz = 1000", "sample_rate_hz = [1]", "key 'bench.sample_rate_hz': expected a number"},
  };
  for (const auto& c : cases) {
    std::string cfg = simConfig();
    cfg.replace(cfg.find(c.from), c.from.size(), c.to);
    writeFile(dir / "bad.toml", cfg);
    DaemonProcess d(dir, (dir / "bad.toml").string(), (dir / "bad.db").string());
    EXPECT_FALSE(d.running());
    EXPECT_EQ(d.exitCode(), 2);
    std::string err = d.stderrText();
    EXPECT_NE(err.find(c.expected), std::string::npos) << err;
    EXPECT_NE(err.find("bad.toml:"), std::string::npos) << err;
  }
}

TEST(System, SigkillMidRunLeavesAnInterruptedRunWithItsSamples) {
  auto dir = tempDir("kill");
  writeFile(dir / "bench.toml", simConfig("real"));
  std::string db = (dir / "bench.db").string();
  std::int64_t seen = 0;
  std::int64_t run_id = 0;
  {
    DaemonProcess d(dir, (dir / "bench.toml").string(), db);
    ASSERT_TRUE(d.running());
    Api api(d, dir / "bench.db.token");
    auto [s, specimen] = api.post("/specimens", R"({"type": "bistable_spring"})");
    ASSERT_EQ(s, 201);
    auto [s2, run] = api.post(
        "/runs",
        json{{"method", "spring"}, {"specimen", specimen["id"]}, {"params", {{"speed_mm_s", 0.5}}}}.dump());
    ASSERT_EQ(s2, 201) << run.dump();
    run_id = run["id"];
    // Wait (real time) until the daemon has committed a good number of samples, then kill it without warning.
    for (int i = 0; i < 400 && seen < 1500; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
      seen = api.get("/runs/" + std::to_string(run_id)).second.value("sample_count", 0);
    }
    ASSERT_GE(seen, 1500);
    d.stop(SIGKILL);
  }
  // Everything the daemon reported as stored before the kill is there, and the file is sound.
  std::string rid = std::to_string(run_id);
  EXPECT_GE(scalar(db, "SELECT count(*) FROM samples WHERE run_id=" + rid), seen);
  EXPECT_EQ(text(db, "PRAGMA integrity_check"), "ok");
  // The next start marks the run interrupted.
  DaemonProcess again(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(again.running());
  auto show = again.cli("show " + rid + " --json");
  auto r = json::parse(show.out);
  ASSERT_TRUE(r.contains("state")) << show.out << again.stderrText();
  EXPECT_EQ(r["state"], "interrupted");
  EXPECT_GE(r["sample_count"].get<std::int64_t>(), seen);
  EXPECT_EQ(scalar(db, "SELECT max(seq) + 1 FROM samples WHERE run_id=" + rid),
            scalar(db, "SELECT count(*) FROM samples WHERE run_id=" + rid));
}

TEST(System, CsvImportChecksTheWholeFileAndBatchWritesTables) {
  auto dir = tempDir("batch");
  writeFile(dir / "bench.toml", simConfig());
  std::string db = (dir / "bench.db").string();
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running());
  writeFile(dir / "bad.csv", "label,type,arm_angle_deg\nA-1,bistable_spring,30\nA-2,bistable_spring,steep\n");
  auto bad = d.cli("specimen import " + (dir / "bad.csv").string());
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM specimens"), 0);  // nothing registered from a bad file
  writeFile(dir / "good.csv",
            "label,type,material,arm_angle_deg\nA-1,bistable_spring,PLA,30\nA-2,bistable_spring,PLA,40\n");
  auto good = d.cli("specimen import " + (dir / "good.csv").string() + " --json");
  ASSERT_EQ(good.exit_code, 0) << good.out;
  EXPECT_EQ(json::parse(good.out)["specimens"].size(), 2u);
  auto batch = d.cli("batch spring --specimens 1-2 -o " + (dir / "out").string() + " --json");
  ASSERT_EQ(batch.exit_code, 0) << batch.out;
  auto b = json::parse(batch.out);
  EXPECT_EQ(b["runs"], 2);
  EXPECT_EQ(b["failed"], 0);
  std::string table = readFile(dir / "out" / "table.csv");
  // One row per specimen and source (measured, predicted) below the header.
  EXPECT_EQ(std::count(table.begin(), table.end(), '\n'), 5) << table;
  std::size_t measured_rows = 0;
  for (std::size_t pos = 0; (pos = table.find(",measured,", pos)) != std::string::npos; ++pos)
    ++measured_rows;
  EXPECT_EQ(measured_rows, 2u) << table;
  EXPECT_NE(readFile(dir / "out" / "grid.svg").find("<svg"), std::string::npos);
  // The 40-degree spring is stronger than the 30-degree one, measured (thesis 5.4.4).
  auto r1 = json::parse(d.cli("show 1 --json").out), r2 = json::parse(d.cli("show 2 --json").out);
  EXPECT_GT(r2["results"]["charge_force_n"]["measured"].get<double>(),
            r1["results"]["charge_force_n"]["measured"].get<double>());
  auto report = d.cli("report 1 -o " + (dir / "r.svg").string());
  ASSERT_EQ(report.exit_code, 0);
  EXPECT_NE(readFile(dir / "r.svg").find("<svg"), std::string::npos);
  auto png = d.cli("report 1 -o " + (dir / "r.png").string());
  ASSERT_EQ(png.exit_code, 0);
  EXPECT_EQ(readFile(dir / "r.png").substr(1, 3), "PNG");
  EXPECT_NE(d.cli("report 1 -o " + (dir / "r.gif").string()).exit_code, 0);
}
