// The `metabench sim mechanism(s)` commands: JSON shape, both --json positions, and errors for bad files.
#include <array>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/fixtures/test_dir.h"

#ifndef METABENCH_CLI
#error "METABENCH_CLI must name the metabench executable"
#endif

namespace {

struct RunResult {
  int status;
  std::string out;
};

RunResult run(const std::string& args, const std::string& stderr_to = "&1") {
  const std::string cmd = std::string(METABENCH_CLI) + " " + args + " 2>" + stderr_to;
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(cmd.c_str(), "r"), pclose);
  std::string out;
  std::array<char, 4096> buf{};
  while (size_t n = fread(buf.data(), 1, buf.size(), pipe.get())) out.append(buf.data(), n);
  const int status = pclose(pipe.release());
  return {WEXITSTATUS(status), out};
}

TEST(MechanismCli, MechanismJsonBothFlagPositions) {
  for (const std::string args : {"--json sim mechanism config/mechanisms/fig4_8_2x2.json",
                                 "sim mechanism config/mechanisms/fig4_8_2x2.json --json"}) {
    SCOPED_TRACE(args);
    const RunResult r = run(args);
    ASSERT_EQ(r.status, 0) << r.out;
    const nlohmann::json j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["dof"], 3);
    EXPECT_EQ(j["dof_anchored"], 2);
    EXPECT_TRUE(j["locked_shear_cells"].empty());
    ASSERT_EQ(j["frames"].size(), 11u);
    const auto& f = j["frames"][10];
    EXPECT_TRUE(f["reached"].get<bool>());
    EXPECT_NEAR(f["handle"][0].get<double>(), 1.7, 1e-9);
    EXPECT_NEAR(f["handle"][1].get<double>(), 2.2, 1e-9);
    EXPECT_TRUE(f["energy"].is_number());
    EXPECT_EQ(f["force"].size(), 2u);
    EXPECT_EQ(f["vertices"].size(), 9u);  // default track: all vertices
    EXPECT_NEAR(f["vertices"]["2,2"][0].get<double>(), 1.7, 1e-9);
  }
}

TEST(MechanismCli, DirectFormulationFlag) {
  const RunResult r = run("sim mechanism config/mechanisms/single_shear_cell.json --direct --json");
  ASSERT_EQ(r.status, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["formulation"], "direct");
  EXPECT_NEAR(j["frames"][12]["energy"].get<double>(), 0.36, 1e-9);
}

TEST(MechanismCli, HumanSummary) {
  const RunResult r = run("sim mechanism config/mechanisms/door_latch.json");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("2 DoF (1 after anchoring)"), std::string::npos) << r.out;
}

TEST(MechanismCli, InvalidFileIsReported) {
  const metabench::testing::TestDir dir("mechanism-cli-invalid");
  const std::string path = (dir / "bad_mechanism.json").string();
  FILE* f = fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  fputs(R"({"cells": ["SS", "S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]]})", f);
  fclose(f);
  const RunResult r = run("sim mechanism " + path + " --json");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.out.find("ragged"), std::string::npos) << r.out;
}

// JSON on stdout only (stderr dropped).
RunResult runJson(const std::string& args) {
  return run(args + " --json", "/dev/null");
}

// A target the solver fails on (Ipopt stopped after one iteration) is a failure: exit 1, status
// "solver_failed", never "unreachable" (the fallback settling wherever the failed stage 1 stopped).
TEST(MechanismCli, SolverFailureIsReportedAsFailureNotAsUnreachable) {
  const RunResult j = runJson("sim mechanism config/mechanisms/four_bar.json --max-iterations 1");
  EXPECT_EQ(j.status, 1) << j.out;
  const nlohmann::json doc = nlohmann::json::parse(j.out);
  EXPECT_EQ(doc["solver_failed_frames"], 10);
  int failed = 0;
  for (const auto& f : doc["frames"]) {
    EXPECT_NE(f["status"], "unreachable") << f.dump();
    failed += f["status"] == "solver_failed" ? 1 : 0;
  }
  EXPECT_EQ(failed, 10);
  EXPECT_EQ(doc["frames"][0]["status"], "reached");  // the start point needs no iteration

  const RunResult t = run("sim mechanism config/mechanisms/four_bar.json --max-iterations 1");
  EXPECT_EQ(t.status, 1);
  EXPECT_NE(t.out.find("FAILED"), std::string::npos) << t.out;
  EXPECT_NE(t.out.find("the solver failed on 10 of 11 frame(s)"), std::string::npos) << t.out;
  EXPECT_EQ(t.out.find("not reachable"), std::string::npos) << t.out;
}

// The same path with the normal iteration limit: every target reached, exit 0.
TEST(MechanismCli, ReachedPathHasNoSolverFailure) {
  const RunResult j = runJson("sim mechanism config/mechanisms/four_bar.json");
  ASSERT_EQ(j.status, 0) << j.out;
  const nlohmann::json doc = nlohmann::json::parse(j.out);
  EXPECT_EQ(doc["solver_failed_frames"], 0);
  for (const auto& f : doc["frames"]) EXPECT_EQ(f["status"], "reached") << f.dump();
}

// A target the mechanism cannot reach is a result, not a failure: status "unreachable", exit 0.
TEST(MechanismCli, UnreachableTargetIsNotAFailure) {
  const RunResult j = runJson("sim mechanism config/mechanisms/walker_leg.json");
  ASSERT_EQ(j.status, 0) << j.out;
  const nlohmann::json doc = nlohmann::json::parse(j.out);
  EXPECT_EQ(doc["solver_failed_frames"], 0);
  int unreachable = 0;
  for (const auto& f : doc["frames"]) unreachable += f["status"] == "unreachable" ? 1 : 0;
  EXPECT_EQ(unreachable, 1);
}

// 100 x 100 shear cells took 22 s and 563 MB and then misreported; 300 x 300 ended in bad_alloc. Both are
// refused at once with exit 2 (bad input) and the bound.
TEST(MechanismCli, GridsBeyondTheSizeBoundAreRefusedAtOnce) {
  const metabench::testing::TestDir dir("mechanism-cli-grids");
  for (int n : {100, 300}) {
    SCOPED_TRACE(n);
    const std::string path = (dir / ("shear_" + std::to_string(n) + ".json")).string();
    {
      std::ofstream f(path);
      f << R"({"cells": [)";
      for (int r = 0; r < n; ++r)
        f << (r ? "," : "") << '"' << std::string(static_cast<size_t>(n), 'S') << '"';
      f << R"(], "anchors": [[0,0],[1,0]], "handle": [1,1], "path": [[1,1],[1.01,1.01]]})";
    }
    const auto t0 = std::chrono::steady_clock::now();
    const RunResult r = run("sim mechanism " + path);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.status, 2) << r.out;
    EXPECT_NE(r.out.find("too large for the solver"), std::string::npos) << r.out;
    EXPECT_LT(s, 10.0);
  }
}

TEST(MechanismCli, MechanismsCount) {
  const RunResult r = run("sim mechanisms --cols 3 --rows 2 --json --method both");
  ASSERT_EQ(r.status, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["cols"], 3);
  EXPECT_EQ(j["rows"], 2);
  std::uint64_t sum = 0;
  for (const auto& [k, v] : j["by_dof"].items()) sum += v.get<std::uint64_t>();
  EXPECT_EQ(sum, j["unique"].get<std::uint64_t>());
  EXPECT_EQ(j["by_dof"]["5"], 1);
}

}  // namespace
