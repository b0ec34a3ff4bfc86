// The durability commands of the `metabench` client (export --what cycles, resume, show, report, the cycle
// progress line of --wait) against a fake daemon that answers the API with fixed JSON.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "tests/fixtures/test_dir.h"

namespace {

using nlohmann::json;

const json kColumns = {"cycle",        "t_s",           "charge_force_n", "trigger_force_n", "stroke_mm",
                       "energy_in_mj", "energy_out_mj", "hysteresis_mj",  "snapped"};

// Cycle rows 0..24; from cycle 20 on the spring no longer snaps back (no trigger force).
json cycleRow(int cycle) {
  const bool snapped = cycle < 20;
  return {cycle,  2.5 * cycle,        2.4 - 0.01 * cycle, snapped ? json(0.9 - 0.005 * cycle) : json(nullptr),
          3.1,    4.0 - 0.02 * cycle, 3.0 - 0.03 * cycle, 1.0 + 0.01 * cycle,
          snapped};
}
constexpr int kCycleRows = 25;
constexpr int kServerPage = 10;  // the fake answers at most this many rows whatever the limit

json runRecord(int id, const std::string& state, json stop_reason, json last_completed, json total,
               bool resumable) {
  return {{"id", id},
          {"specimen", 3},
          {"method", "durability"},
          {"params", json::object()},
          {"state", state},
          {"error", ""},
          {"created_at", "2024-05-02T18:00:00Z"},
          {"started_at", "2024-05-02T18:04:00Z"},
          {"ended_at", nullptr},
          {"sample_count", 1000},
          {"results", json::object()},
          {"events", json::array()},
          {"stop_reason", stop_reason},
          {"cycles", {{"last_completed", last_completed}, {"total", total}}},
          {"resumable", resumable}};
}

// Run 5 was interrupted once and resumed: its resume event comes after cycle 12 ended (t = 30 s).
json run5Record() {
  json run = runRecord(5, "completed", "force_drop", 12344, 100000, false);
  run["events"] = {
      {{"t_s", 30.5}, {"kind", "resume"}, {"detail", "resumed by request; continues at cycle 13"}}};
  return run;
}

void sendJson(httplib::Response& res, const json& body, int status = 200) {
  res.status = status;
  res.set_content(body.dump(), "application/json");
}

void sendError(httplib::Response& res, int status, const std::string& code, const std::string& message) {
  sendJson(res, {{"error", {{"code", code}, {"message", message}}}}, status);
}

// The daemon's side of the contract, with fixed runs (cycle 0 characterises, the test cycles 1..N follow;
// "total" is N):
//   5  completed durability run, stopped on force_drop after cycle 12 344 of 100 000; 25 cycle rows
//   6  report data of a kind this client does not draw
//   7  interrupted and resumable;  8  a run that is not resumable;  9  no such run
//   11 resumed with --wait, 12 started by `run --wait`: their live answers count cycles up to 100 of 100;
//   13 a mechanism's run resumed with --wait: its live answers have a peak handle force and path error;
//   14 report data of a mechanism's durability run.
class FakeDaemon {
 public:
  FakeDaemon() {
    server_.Get("/api/v1/status", [](const httplib::Request&, httplib::Response& res) {
      sendJson(res, {{"bench", "fake"}});
    });
    server_.Get(R"(/api/v1/runs/(\d+))", [this](const httplib::Request& req, httplib::Response& res) {
      const int id = std::stoi(req.matches[1]);
      if (id == 5) return sendJson(res, run5Record());
      if (id == 7) return sendJson(res, runRecord(7, "interrupted", nullptr, 1234, 100000, true));
      if (id == 11 || id == 12 || id == 13)
        return sendJson(res, runRecord(id, "completed", "cycles_done", 100, 100, false));
      sendError(res, 404, "not-found", "no run " + std::to_string(id));
    });
    server_.Get(R"(/api/v1/runs/5/cycles)", [this](const httplib::Request& req, httplib::Response& res) {
      const int after = std::stoi(req.get_param_value("after"));
      const int limit = std::stoi(req.get_param_value("limit"));
      {
        std::lock_guard lock(mutex_);
        afters_.push_back(after);
      }
      json rows = json::array();
      for (int c = after + 1; c < kCycleRows && static_cast<int>(rows.size()) < std::min(limit, kServerPage);
           ++c)
        rows.push_back(cycleRow(c));
      sendJson(res, {{"run", 5}, {"columns", kColumns}, {"rows", rows}});
    });
    server_.Get(R"(/api/v1/runs/5/samples)", [](const httplib::Request& req, httplib::Response& res) {
      if (req.get_param_value("format") == "csv") {
        res.set_content(kSamplesCsv, "text/csv");
      } else {
        sendJson(res, {{"run", 5}, {"samples", json::array()}});
      }
    });
    server_.Get(R"(/api/v1/runs/(\d+)/report-data)", [this](const httplib::Request& req,
                                                            httplib::Response& res) {
      const int id = std::stoi(req.matches[1]);
      if (id == 6)
        return sendJson(res, {{"kind", "mystery"}, {"run", runRecord(6, "completed", nullptr, 0, 1, false)}});
      if (id == 14) {
        // A mechanism's run: every other cycle tracked, the path error growing.
        const json columns = {"cycle",          "t_s",          "charge_force_n", "trigger_force_n",
                              "stroke_mm",      "energy_in_mj", "energy_out_mj",  "hysteresis_mj",
                              "snapped",        "path_rms_mm",  "path_max_mm",    "handle_force_max_n",
                              "markers_tracked"};
        json rows = json::array();
        for (int c = 0; c <= 12; ++c) {
          const bool tracked = c % 2 == 0;
          rows.push_back({c, 3.9 * (c + 1), nullptr, nullptr, nullptr, 5.3, 4.9, 0.4, nullptr,
                          tracked ? json(0.044 + 0.005 * c) : json(nullptr),
                          tracked ? json(0.11 + 0.013 * c) : json(nullptr), 1.16 - 0.017 * c,
                          tracked ? json(4) : json(nullptr)});
        }
        return sendJson(res, {{"kind", "durability"},
                              {"specimen_kind", "mechanism"},
                              {"run", runRecord(14, "completed", "path_error", 12, 300, false)},
                              {"specimen", {{"id", 4}, {"label", "FOUR-BAR"}, {"type", "mechanism"}}},
                              {"cycles", {{"columns", columns}, {"rows", rows}}},
                              {"reference_handle_force_n", 1.08},
                              {"stop_threshold_n", nullptr},
                              {"stop_drop_pct", 0},
                              {"stop_path_rms_mm", 0.1},
                              {"stop_reason", "path_error"},
                              {"raw", json::array()}});
      }
      if (id != 5) return sendError(res, 404, "not-found", "no run");
      json rows = json::array();
      for (int c = 0; c < kCycleRows; ++c) rows.push_back(cycleRow(c));
      json raw = json::array();
      for (auto [cycle, label] : {std::pair{0, "first"}, std::pair{12, "middle"}, std::pair{24, "last"}}) {
        json d = json::array(), f = json::array();
        for (int i = 0; i <= 50; ++i) {
          const double x = 0.1 * i;
          d.push_back(x);
          f.push_back((0.5 - 0.004 * cycle) * x * (x - 2) * (x - 4));
        }
        raw.push_back({{"cycle", cycle}, {"label", label}, {"deflection_mm", d}, {"force_n", f}});
      }
      sendJson(res, {{"kind", "durability"},
                     {"run", run5Record()},
                     {"specimen", {{"id", 3}, {"label", "S-0412"}, {"model", "bit-cell"}}},
                     {"cycles", {{"columns", kColumns}, {"rows", rows}}},
                     {"reference_charge_force_n", 2.4},
                     {"stop_threshold_n", 1.92},
                     {"stop_drop_pct", 20},
                     {"stop_reason", "force_drop"},
                     {"raw", raw}});
    });
    server_.Post(R"(/api/v1/runs/(\d+)/resume)", [this](const httplib::Request& req, httplib::Response& res) {
      if (req.get_header_value("Authorization") != "Bearer fake-token")
        return sendError(res, 401, "unauthorised", "token");
      const int id = std::stoi(req.matches[1]);
      if (id == 7) return sendJson(res, runRecord(7, "queued", nullptr, 1234, 100000, false));
      if (id == 11 || id == 13) {
        polls_ = 0;
        return sendJson(res, runRecord(id, "queued", nullptr, -1, 100, false));
      }
      if (id == 8)
        return sendError(res, 409, "not-resumable",
                         "run 8 is a spring run: only interrupted durability runs resume");
      sendError(res, 404, "not-found", "no run " + std::to_string(id));
    });
    server_.Post("/api/v1/runs", [this](const httplib::Request& req, httplib::Response& res) {
      polls_ = 0;
      sendJson(res, runRecord(12, "queued", nullptr, nullptr, 100, false), 201);
    });
    server_.Get(R"(/api/v1/runs/(\d+)/live)", [this](const httplib::Request& req, httplib::Response& res) {
      const int id = std::stoi(req.matches[1]);
      // Poll 0: cycle 0 runs (no rate, time left or charge force yet); then cycles 25, 50, 75 and 100 are
      // done. The answer after the end, as the live buffer keeps it, still has the last step and cycle.
      const int poll = std::min(polls_++, 5);
      const int done = poll == 0 ? -1 : std::min(25 * poll, 100);
      json cycle = {{"done", done}, {"total", 100}};
      if (poll == 0) {
        cycle.update({{"charge_force_n", nullptr}, {"cycles_per_s", 0}, {"eta_s", nullptr}});
      } else {
        cycle.update({{"charge_force_n", 2.3}, {"cycles_per_s", 4.0}, {"eta_s", (100 - done) / 4.0}});
      }
      if (id == 13) {
        // A mechanism: no charge force; its path error only once a tracked cycle has one.
        cycle["charge_force_n"] = nullptr;
        const int p = std::min(poll, 4);  // the answer after the end repeats the last cycle's
        cycle["handle_force_max_n"] = p == 0 ? json(nullptr) : json(1.161 - 0.001 * p);
        cycle["path_rms_mm"] = p < 2 ? json(nullptr) : json(0.04 + 0.01 * p);
      }
      sendJson(res, {{"run", id},
                     {"active", true},
                     {"state", poll < 5 ? "running" : "completed"},
                     {"step", poll < 5 ? 2 : 3},  // the retract step follows the cycles
                     {"steps", 4},
                     {"progress", 0.25 * poll},
                     {"samples", {{poll + 1, 0.1 * poll, 3.0, 1.5, "push"}}},
                     {"events", json::array()},
                     {"cycle", cycle}});
    });
    port_ = server_.bind_to_any_port("127.0.0.1");
    // The socket listens from the bind on: a client connecting before the thread accepts waits in the
    // backlog.
    thread_ = std::thread([this] { server_.listen_after_bind(); });
  }
  ~FakeDaemon() {
    server_.stop();
    thread_.join();
  }
  int port() const { return port_; }
  std::vector<int> afters() {
    std::lock_guard lock(mutex_);
    return afters_;
  }

  static constexpr const char* kSamplesCsv =
      "seq,t_s,position_mm,force_n,deflection_mm,phase,cycle\n1,0.001,3,0.5,0.1,push,0\n";

 private:
  httplib::Server server_;
  std::thread thread_;
  int port_ = 0;
  std::atomic<int> polls_{0};
  std::mutex mutex_;
  std::vector<int> afters_;
};

struct Result {
  int status;
  std::string out, err;
};

std::string readFile(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class DurabilityCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = metabench::testing::TestDir(metabench::testing::testDirName("durability-cli"));
    std::ofstream(dir_ / "token") << "fake-token\n";
  }

  // Runs the CLI against the fake daemon with `args` (shell words); stdout and stderr captured apart.
  Result run(const std::string& args) {
    const auto err = dir_ / "stderr";
    const std::string cmd =
        std::string(METABENCH_CLI) + " --server http://127.0.0.1:" + std::to_string(daemon_.port()) +
        " --token-file " + (dir_ / "token").string() + " " + args + " 2>" + err.string() + " </dev/null";
    FILE* pipe = popen(cmd.c_str(), "r");
    if (!pipe) return {-1, "", ""};
    std::string out;
    std::array<char, 4096> buf;
    while (std::size_t n = fread(buf.data(), 1, buf.size(), pipe)) out.append(buf.data(), n);
    const int rc = pclose(pipe);
    return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, out, readFile(err)};
  }

  FakeDaemon daemon_;
  metabench::testing::TestDir dir_;  // removed when the test passes
};

std::vector<std::string> lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

std::vector<std::string> fields(const std::string& line) {
  std::vector<std::string> out;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) out.push_back(field);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

}  // namespace

TEST_F(DurabilityCli, ExportCyclesCsvFollowsThePagesAndLeavesNullsEmpty) {
  const auto file = dir_ / "cycles.csv";
  const auto r = run("export 5 --what cycles -o " + file.string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_FALSE(std::filesystem::exists(file.string() + ".part"));
  const auto rows = lines(readFile(file));
  ASSERT_EQ(rows.size(), 1u + kCycleRows);
  EXPECT_EQ(rows[0],
            "cycle,t_s,charge_force_n,trigger_force_n,stroke_mm,energy_in_mj,energy_out_mj,"
            "hysteresis_mj,snapped");
  // Every cycle once, in order, with the daemon's values: a null is an empty field, the flag 1 or 0.
  for (int c = 0; c < kCycleRows; ++c) {
    const auto f = fields(rows[1 + c]);
    ASSERT_EQ(f.size(), kColumns.size()) << rows[1 + c];
    EXPECT_EQ(std::stoi(f[0]), c);
    EXPECT_DOUBLE_EQ(std::stod(f[2]), cycleRow(c)[2].get<double>());
    if (c < 20) {
      EXPECT_DOUBLE_EQ(std::stod(f[3]), cycleRow(c)[3].get<double>());
      EXPECT_EQ(f[8], "1");
    } else {
      EXPECT_EQ(f[3], "");
      EXPECT_EQ(f[8], "0");
    }
  }
  // Pages of at most 10 rows: after -1, 9, 19, then 24 answers no rows and ends the export.
  EXPECT_EQ(daemon_.afters(), (std::vector<int>{-1, 9, 19, 24}));
}

TEST_F(DurabilityCli, ExportCyclesJsonHasTheShapeOfAPage) {
  const auto r = run("export 5 --what cycles --format json");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = json::parse(r.out);
  EXPECT_EQ(j.at("run"), 5);
  EXPECT_EQ(j.at("columns"), kColumns);
  ASSERT_EQ(j.at("rows").size(), static_cast<std::size_t>(kCycleRows));
  for (int c = 0; c < kCycleRows; ++c) EXPECT_EQ(j["rows"][c], cycleRow(c)) << c;
}

TEST_F(DurabilityCli, ExportSamplesStaysTheDefault) {
  const auto r = run("export 5");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, FakeDaemon::kSamplesCsv);
  EXPECT_TRUE(daemon_.afters().empty());
  EXPECT_EQ(run("export 5 --what everything").status, 2);
}

TEST_F(DurabilityCli, ResumeQueuesOrSaysWhyNot) {
  auto r = run("resume 7");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("run 7 queued to resume after cycle 1234 of 100000"), std::string::npos) << r.out;
  r = run("resume 7 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(json::parse(r.out).at("state"), "queued");
  // Refused (409) and unknown (404): exit 1 with the daemon's message.
  r = run("resume 8");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("run 8 is a spring run: only interrupted durability runs resume"), std::string::npos)
      << r.err;
  r = run("resume 9");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("no run 9"), std::string::npos) << r.err;
  EXPECT_EQ(run("resume 0").status, 2);
}

TEST_F(DurabilityCli, ResumeWaitShowsTheCycleProgress) {
  const auto r = run("resume 11 --wait");
  ASSERT_EQ(r.status, 0) << r.err;
  // Not a terminal: one line per whole per cent of the cycles, with rate, time left and charge force; the
  // step that follows the cycles repeats nothing.
  const auto progress = lines(r.err);
  ASSERT_EQ(progress.size(), 5u) << r.err;
  EXPECT_EQ(progress[0], "cycle 0 of 100 (characterising)  - cycles/s  time left -  charge -");
  EXPECT_EQ(progress[1], "cycle 25 of 100 (25.0 %)  4 cycles/s  19 s left  charge 2.300 N");
  EXPECT_EQ(progress[4], "cycle 100 of 100 (100.0 %)  4 cycles/s  0 s left  charge 2.300 N");
  // Then the final record.
  EXPECT_NE(r.out.find("state completed"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("cycles 100 of 100 completed (after the characterisation cycle 0)"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("stop reason: cycles_done (all planned cycles done)"), std::string::npos) << r.out;
}

TEST_F(DurabilityCli, AMechanismsProgressShowsItsPeakForceAndPathError) {
  const auto r = run("resume 13 --wait");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto progress = lines(r.err);
  ASSERT_EQ(progress.size(), 5u) << r.err;
  EXPECT_EQ(progress[0], "cycle 0 of 100 (characterising)  - cycles/s  time left -  charge -");
  EXPECT_EQ(progress[1], "cycle 25 of 100 (25.0 %)  4 cycles/s  19 s left  peak 1.160 N  path -");
  EXPECT_EQ(progress[2], "cycle 50 of 100 (50.0 %)  4 cycles/s  13 s left  peak 1.159 N  path 0.060 mm");
}

TEST_F(DurabilityCli, RunWaitShowsTheCycleProgress) {
  const auto r = run("run durability --specimen 3 --wait");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("run 12 queued"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("cycle 50 of 100 (50.0 %)  4 cycles/s  13 s left  charge 2.300 N\n"),
            std::string::npos)
      << r.err;
}

TEST_F(DurabilityCli, ShowPrintsStopReasonCyclesAndResumability) {
  auto r = run("show 5");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("cycles 12344 of 100000 completed (after the characterisation cycle 0)"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("stop reason: force_drop (charge force fell below the stop threshold)"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("resumable"), std::string::npos);
  r = run("show 7");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("resumable: `metabench resume 7`"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("stop reason"), std::string::npos);  // null: not stopped yet
  r = run("show 5 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(json::parse(r.out), run5Record());
}

TEST_F(DurabilityCli, ReportDrawsDurabilityData) {
  const auto png = dir_ / "run5.png", svg = dir_ / "run5.svg";
  auto r = run("report 5 -o " + png.string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(readFile(png).substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  r = run("report 5 -o " + svg.string());
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string text = readFile(svg);
  // The title names the run, the specimen and the stop; the raw cycles are listed.
  EXPECT_NE(text.find(">Durability   run 5   S-0412<"), std::string::npos);
  EXPECT_NE(text.find(">12 344 of 100 000 cycles completed<"), std::string::npos);
  EXPECT_NE(text.find("(force_drop)<"), std::string::npos);
  EXPECT_NE(text.find(">cycle 12 (middle)<"), std::string::npos);
  EXPECT_NE(text.find(">1.92 N (-20 %)<"), std::string::npos);
  // The resume event lies between cycles 12 and 13 (t = 30 s and 32.5 s): the run continued at cycle 13.
  EXPECT_NE(text.find(">at cycle 13<"), std::string::npos);
  // A kind this client does not know is refused, and nothing is written.
  r = run("report 6 -o " + (dir_ / "run6.svg").string());
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("no report picture for 'mystery' runs"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "run6.svg"));
  // A mechanism's run gets its peak force and path error panels from the new columns.
  const auto mech = dir_ / "run14.svg";
  r = run("report 14 -o " + mech.string());
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string picture = readFile(mech);
  EXPECT_NE(picture.find(">Durability (mechanism)   run 14   FOUR-BAR<"), std::string::npos);
  EXPECT_NE(picture.find(">Path error per tracked cycle<"), std::string::npos);
  EXPECT_NE(picture.find(">0.104 mm  (cycle 12)<"), std::string::npos);  // the last tracked path error
  EXPECT_NE(picture.find(">0.100 mm RMS<"), std::string::npos);
  EXPECT_NE(picture.find(">1.08 N<"), std::string::npos);  // the reference peak force
}
