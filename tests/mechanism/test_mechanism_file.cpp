// Mechanism file parsing: the documented format, defaults, and a clear error for each kind of invalid input.
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/size_bound.h"

namespace metabench::sim::mechanism {
namespace {

const char* kValid = R"({"cells": ["SRS", "SS."], "anchors": [[0,0],[1,0]], "handle": [0,2],
  "path": [[0,2],[0.1,2.0]], "track": [[3,2],[1,1]], "stiffness": {"default": 2.0, "cells": {"1,1": 5.0}}})";

TEST(MechanismFile, ParsesRowsTopToBottomWithOriginBottomLeft) {
  const MechanismSpec s = parseMechanism(kValid, "t.json");
  EXPECT_EQ(s.cols, 3);
  EXPECT_EQ(s.rows, 2);
  EXPECT_EQ(s.cell(0, 1), CellType::kShear);  // top row "SRS"
  EXPECT_EQ(s.cell(1, 1), CellType::kRigid);
  EXPECT_EQ(s.cell(2, 0), CellType::kVoid);  // bottom row "SS."
  EXPECT_EQ(s.handle, (GridVertex{0, 2}));
  ASSERT_EQ(s.path.size(), 2u);
  EXPECT_DOUBLE_EQ(s.path[1].x(), 0.1);
  ASSERT_EQ(s.track.size(), 2u);
  EXPECT_EQ(s.track[0], (GridVertex{3, 2}));
  EXPECT_DOUBLE_EQ(s.stiffness[1 * 3 + 1], 5.0);
  EXPECT_DOUBLE_EQ(s.stiffness[0], 2.0);
  // Vertex (3, 0) touches only the void cell (2, 0): not part of the grid.
  EXPECT_FALSE(s.hasVertex({3, 0}));
  EXPECT_TRUE(s.hasVertex({3, 1}));
}

TEST(MechanismFile, TrackDefaultsToAllVerticesAndStiffnessToOne) {
  const MechanismSpec s =
      parseMechanism(R"({"cells": ["S."], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]]})", "t");
  EXPECT_EQ(s.track.size(), 4u);
  EXPECT_DOUBLE_EQ(s.stiffness[0], 1.0);
}

struct BadCase {
  const char* name;
  const char* json;
  const char* expect;  // part of the message
};

class MechanismFileErrors : public ::testing::TestWithParam<BadCase> {};

TEST_P(MechanismFileErrors, NamesTheProblem) {
  const BadCase& c = GetParam();
  try {
    parseMechanism(c.json, "bad.json");
    FAIL() << "accepted: " << c.json;
  } catch (const MechanismError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(c.expect), std::string::npos) << msg;
    EXPECT_NE(msg.find("bad.json"), std::string::npos) << msg;
  }
}

INSTANTIATE_TEST_SUITE_P(
    All, MechanismFileErrors,
    ::testing::Values(
        BadCase{"ragged", R"({"cells": ["SS","S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]]})",
                "ragged"},
        BadCase{"letter", R"({"cells": ["SX"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]]})",
                "unknown cell letter 'X'"},
        BadCase{"no_anchors", R"({"cells": ["S"], "anchors": [], "handle": [1,1], "path": [[1,1]]})",
                "no anchors"},
        BadCase{"anchor_off", R"({"cells": ["S"], "anchors": [[2,0]], "handle": [1,1], "path": [[1,1]]})",
                "anchor [2, 0] is not a corner"},
        BadCase{"anchor_in_void",
                R"({"cells": ["S.."], "anchors": [[3,0]], "handle": [1,1], "path": [[1,1]]})",
                "anchor [3, 0]"},
        BadCase{"handle_off", R"({"cells": ["S"], "anchors": [[0,0]], "handle": [0,5], "path": [[1,1]]})",
                "handle [0, 5]"},
        BadCase{"handle_missing", R"({"cells": ["S"], "anchors": [[0,0]], "path": [[1,1]]})",
                "missing \"handle\""},
        BadCase{"path_shape", R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1,1]]})",
                "\"path\" point 0"},
        BadCase{"path_empty", R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": []})",
                "\"path\""},
        BadCase{"path_not_numbers",
                R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [["a",1]]})",
                "\"path\" point 0"},
        BadCase{"anchor_shape", R"({"cells": ["S"], "anchors": [[0.5,0]], "handle": [1,1], "path": [[1,1]]})",
                "anchor must be an [i, j] pair of integers"},
        BadCase{"track_off",
                R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "track": [[9,9]]})",
                "tracked vertex [9, 9]"},
        BadCase{"unknown_key",
                R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "hndle": 1})",
                "unknown key \"hndle\""},
        BadCase{
            "negative_k",
            R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "stiffness": {"default": -1}})",
            "stiffness.default"},
        BadCase{
            "k_void_cell",
            R"({"cells": ["S."], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "stiffness": {"cells": {"1,0": 2}}})",
            "not a non-void cell"},
        BadCase{"all_void", R"({"cells": [".."], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]]})",
                "only void"},
        BadCase{"not_json", R"({"cells": ["S"],)", "not valid JSON"},
        // Found by fuzz_mechanism: a number beyond double escaped as nlohmann's out_of_range (CLI abort).
        BadCase{"number_beyond_double",
                R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1e708]]})",
                "number overflow parsing '1e708'"},
        // Absurd values: an index beyond int must not wrap onto the grid (4294967296 -> 0).
        BadCase{"anchor_beyond_int",
                R"({"cells": ["S"], "anchors": [[4294967296,0]], "handle": [1,1], "path": [[1,1]]})",
                "anchor [4294967296,0] is far off the grid"},
        BadCase{
            "handle_beyond_int",
            R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,-9223372036854775808], "path": [[1,1]]})",
            "far off the grid"},
        BadCase{"anchor_negative",
                R"({"cells": ["S"], "anchors": [[-1,0]], "handle": [1,1], "path": [[1,1]]})",
                "anchor [-1, 0] is not a corner"},
        BadCase{
            "huge_k",
            R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "stiffness": {"default": 1e300}})",
            "stiffness.default must be a number from 0 to 1e6"},
        BadCase{"huge_path", R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1e300]]})",
                "\"path\" point 0 [1,1e+300] is not within"},
        BadCase{
            "cover_on_shear_cell",
            R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "covers": [{"cell": [0,0], "polygon": [[0,0],[1,0],[1,1]]}]})",
            "\"covers\" entry 0: cell [0,0] is not a rigid cell"},
        BadCase{
            "cover_two_points",
            R"({"cells": ["R"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "covers": [{"cell": [0,0], "polygon": [[0,0],[1,0]]}]})",
            "\"polygon\" must be 3 to 64"},
        BadCase{
            "cover_far_away",
            R"({"cells": ["R"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "covers": [{"cell": [0,0], "polygon": [[0,0],[1,0],[99,1]]}]})",
            "more than 10 cell lengths"},
        BadCase{
            "cover_unknown_key",
            R"({"cells": ["R"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "covers": [{"cel": [0,0]}]})",
            "unknown key \"cel\""},
        BadCase{
            "non_integer_key",
            R"({"cells": ["S"], "anchors": [[0,0]], "handle": [1,1], "path": [[1,1]], "stiffness": {"cells": {"0.5,0": 2}}})",
            "is not \"i,j\""}),
    [](const ::testing::TestParamInfo<BadCase>& i) { return std::string(i.param.name); });

std::string grid(int cols, int rows, char cell, std::size_t frames = 1) {
  std::string cells;
  for (int r = 0; r < rows; ++r) cells += std::string(r ? "," : "") + "\"" + std::string(cols, cell) + "\"";
  std::string path;
  for (std::size_t k = 0; k < frames; ++k) path += std::string(k ? "," : "") + "[1,1]";
  return R"({"cells": [)" + cells + R"(], "anchors": [[0,0]], "handle": [1,1], "path": [)" + path + "]}";
}

void expectTooLarge(const std::string& json, const std::string& what) {
  try {
    parseMechanism(json, "big.json");
    FAIL() << "accepted";
  } catch (const MechanismError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("big.json: too large for the solver: ", 0), 0u) << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << msg;
  }
}

// The size bound (README "Size bound"): refused at load, before anything of the grid's size is allocated.
TEST(MechanismFile, GridsBeyondTheSizeBoundAreRefused) {
  expectTooLarge(grid(101, 100, 'R'), "101 x 100 = 10100 cells, the bound is 10000");
  expectTooLarge(grid(300, 300, 'S'), "300 x 300");
  // 100 x 100 shear cells: few cells but a dense NLP of 200 components and 10,000 area rows.
  expectTooLarge(grid(100, 100, 'S'), "200 constraint-graph components and 10000 shearing cells");
  expectTooLarge(grid(23, 23, 'S'), "53084 constraint-Jacobian entries, the bound is 50000");
  expectTooLarge(grid(2, 2, 'S', kMaxPathFrames + 1), "10001 path samples");
}

TEST(MechanismFile, GridsAtTheSizeBoundAreAccepted) {
  EXPECT_NO_THROW(parseMechanism(grid(100, 100, 'R'), "t"));  // one component: small NLP
  EXPECT_NO_THROW(parseMechanism(grid(22, 22, 'S'), "t"));    // 46,640 Jacobian entries
  EXPECT_NO_THROW(parseMechanism(grid(2, 2, 'S', kMaxPathFrames), "t"));
  const ProblemSize s = problemSize(parseMechanism(grid(22, 22, 'S'), "t"));
  EXPECT_EQ(s.components, 44);
  EXPECT_EQ(s.shear_cells, 484);
  EXPECT_EQ(s.nlp_entries, (44 + 484 + 2) * 88);
  EXPECT_LE(s.nlp_entries, kMaxNlpEntries);
}

TEST(MechanismFile, CoversRideOnRigidCells) {
  const MechanismSpec s = loadMechanism("config/mechanisms/four_bar_flap.json");
  ASSERT_EQ(s.covers.size(), 1u);
  EXPECT_EQ(s.covers[0].cell, (GridVertex{3, 2}));
  ASSERT_EQ(s.covers[0].polygon.size(), 6u);
  EXPECT_DOUBLE_EQ(s.covers[0].polygon[1].x(), 4.85);
  EXPECT_TRUE(loadMechanism("config/mechanisms/four_bar.json").covers.empty());
}

TEST(MechanismFile, MissingFileIsAnError) {
  EXPECT_THROW(loadMechanism("/nonexistent/mechanism.json"), MechanismError);
}

TEST(MechanismFile, ShippedExamplesLoad) {
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator("config/mechanisms")) {
    if (entry.path().extension() != ".json") continue;
    SCOPED_TRACE(entry.path().string());
    const MechanismSpec s = loadMechanism(entry.path());
    EXPECT_FALSE(s.path.empty());
    EXPECT_FALSE(s.anchors.empty());
    ++count;
  }
  EXPECT_GE(count, 8);
}

}  // namespace
}  // namespace metabench::sim::mechanism
