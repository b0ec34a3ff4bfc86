// The `metabench sim spring` command line: JSON interface, parameter errors, report files and the sweep.
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "tests/fixtures/test_dir.h"

namespace {

struct Run {
  int status;
  std::string out;
};

// Runs the CLI with `args` (shell words), capturing stdout; stderr goes to /dev/null.
Run run(const std::string& args) {
  const std::string cmd = std::string(METABENCH_CLI) + " " + args + " 2>/dev/null";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return {-1, ""};
  std::string out;
  std::array<char, 4096> buf;
  while (std::size_t n = fread(buf.data(), 1, buf.size(), pipe)) out.append(buf.data(), n);
  const int rc = pclose(pipe);
  return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, out};
}

}  // namespace

TEST(SimSpringCli, CurvedBeamJsonHasResultsAndCurve) {
  const auto r =
      run("sim spring --model curved-beam --set span_mm=40 --set apex_mm=1.8 --set thickness_mm=0.3 "
          "--set width_mm=5 --set youngs_modulus_mpa=2400 --set twin=true --json");
  ASSERT_EQ(r.status, 0);
  const auto j = nlohmann::json::parse(r.out);
  const auto& res = j.at("results");
  for (const char* k : {"charge_force_n", "trigger_force_n", "stroke_mm", "charge_energy_mj",
                        "trigger_energy_mj", "output_energy_mj"}) {
    EXPECT_TRUE(res.at(k).is_number()) << k;
  }
  EXPECT_TRUE(res.at("bistable").get<bool>());
  // Q = 6: peak ≈ 734 E I h / l³ with E I h / l³ = 2400 · (5 · 0.3³ / 12) · 1.8 / 40³ N.
  const double unit = 2400 * (5 * 0.027 / 12) * 1.8 / (40.0 * 40 * 40);
  EXPECT_NEAR(res.at("charge_force_n").get<double>() / unit, 734, 0.03 * 734);
  const auto& curve = j.at("curve");
  ASSERT_GT(curve.size(), 100u);
  EXPECT_EQ(curve[0].size(), 2u);
  EXPECT_DOUBLE_EQ(curve[0][0].get<double>(), 0);
}

TEST(SimSpringCli, GlobalJsonFlagAndDefaultModel) {
  const auto r = run("--json sim spring");
  ASSERT_EQ(r.status, 0);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("model"), "bit-cell");
  EXPECT_TRUE(j.at("results").at("bistable").get<bool>());
}

TEST(SimSpringCli, BadParametersExitWithTwo) {
  EXPECT_EQ(run("sim spring --set arm_angle_deg=95").status, 2);
  EXPECT_EQ(run("sim spring --set nonsense_mm=1").status, 2);
  EXPECT_EQ(run("sim spring --set thickness_mm=thin").status, 2);
  EXPECT_EQ(run("sim spring -o report.pdf").status, 2);
  EXPECT_EQ(run("sim spring --model leaf-spring").status, 2);
  EXPECT_EQ(run("sim spring --model leaf-spring --list-params").status, 2);
}

TEST(SimSpringCli, HumanOutputHasUnits) {
  const auto r = run("sim spring");
  ASSERT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("charge force"), std::string::npos);
  EXPECT_NE(r.out.find(" N\n"), std::string::npos);
  EXPECT_NE(r.out.find(" mm\n"), std::string::npos);
  EXPECT_NE(r.out.find(" mJ\n"), std::string::npos);
}

TEST(SimSpringCli, ReportAndSweepFiles) {
  const metabench::testing::TestDir dir("cli-spring");
  ASSERT_EQ(run("sim spring --virtual 2 -o " + (dir / "r.png").string()).status, 0);
  EXPECT_GT(std::filesystem::file_size(dir / "r.png"), 10000u);
  ASSERT_EQ(run("sim spring-sweep -o " + (dir / "sweep").string()).status, 0);
  for (const char* f : {"spring_sweep.md", "spring_sweep.csv", "spring_sweep.svg", "spring_sweep.png"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / "sweep" / f)) << f;
  }
}
