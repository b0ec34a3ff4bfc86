// The `metabench sim fold` command line: JSON interface, list parameters, refused input and the picture.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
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

TEST(SimFoldCli, ThesisRowJson) {
  const auto r = run("sim fold --set hinge_thickness_mm=0.6,0.8,0.4,1.0 --json");
  ASSERT_EQ(r.status, 0);
  const auto j = nlohmann::json::parse(r.out);
  const auto& events = j.at("events");
  ASSERT_EQ(events.size(), 4u);
  const int order[] = {2, 0, 1, 3};
  const double thesis_n[] = {3.0, 3.65, 6.4, 8.15};  // seed 6.4.3, in fold order
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(events[k].at("cell").get<int>(), order[k]);
    EXPECT_NEAR(events[k].at("force_n").get<double>(), thesis_n[k], 0.15 * thesis_n[k]);
    EXPECT_GT(events[k].at("position_mm").get<double>(), 0);
  }
  // Default geometry: a = 7.5 − 1 − 1 = 5.5 mm, t = 1.5 mm.
  EXPECT_NEAR(j.at("amplitude_max_mm").get<double>(), std::sqrt(5.5 * 5.5 - 1.5 * 1.5), 1e-9);
  EXPECT_NEAR(j.at("compression_ratio").get<double>(), (2 + 3 + 1) / 15.0, 1e-12);
  const auto& curve = j.at("curve");
  ASSERT_GT(curve.size(), 100u);
  EXPECT_EQ(curve[0].size(), 2u);
  EXPECT_EQ(j.at("parameters").at("hinge_thickness_mm").size(), 4u);
}

TEST(SimFoldCli, MaterialAndScalarSetsApply) {
  const auto soft = nlohmann::json::parse(run("sim fold --set hinge_thickness_mm=0.5 --json").out);
  const auto pla = run("sim fold --material pla --set hinge_thickness_mm=0.5 --set cell_depth_mm=15 --json");
  ASSERT_EQ(pla.status, 0);
  const auto j = nlohmann::json::parse(pla.out);
  EXPECT_NEAR(j.at("events")[0].at("force_n").get<double>(),
              2 * 200 * soft.at("events")[0].at("force_n").get<double>(), 1e-6);
}

TEST(SimFoldCli, BadInputExitsWithTwo) {
  EXPECT_EQ(run("sim fold").status, 2);
  EXPECT_EQ(run("sim fold --set hinge_thickness_mm=").status, 2);
  EXPECT_EQ(run("sim fold --set hinge_thickness_mm=0.6,-0.4").status, 2);
  EXPECT_EQ(run("sim fold --set hinge_thickness_mm=0.6,abc").status, 2);
  EXPECT_EQ(run("sim fold --material rubber --set hinge_thickness_mm=0.5").status, 2);
  EXPECT_EQ(run("sim fold --set hinge_thickness_mm=0.5 --set cell_width_mm=15,16").status, 2);
  EXPECT_EQ(run("sim fold --set hinge_thickness_mm=0.5 --set nonsense_mm=1").status, 2);
  EXPECT_EQ(run("sim fold --set hinge_thickness_mm=0.5 --set wall_thickness_mm=5").status, 2);
  EXPECT_EQ(run("sim fold --set hinge_thickness_mm=0.5 -o row.pdf").status, 2);
}

TEST(SimFoldCli, TableAndPicture) {
  const metabench::testing::TestDir dir("cli-fold");
  const auto r = run("sim fold --set hinge_thickness_mm=0.6,0.8,0.4,1.0 -o " + (dir / "row.png").string());
  ASSERT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("force [N]"), std::string::npos);
  EXPECT_GT(std::filesystem::file_size(dir / "row.png"), 10000u);
  ASSERT_EQ(run("sim fold --set hinge_thickness_mm=0.6,0.8 -o " + (dir / "row.svg").string()).status, 0);
  EXPECT_GT(std::filesystem::file_size(dir / "row.svg"), 1000u);
}
