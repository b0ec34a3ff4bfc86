// Specimen imports checked whole (CSV and JSON rows), and the bench config checked against its devices.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "config/bench_config.h"
#include "daemon/bench.h"
#include "daemon/service.h"
#include "daemon/specimen_import.h"
#include "drivers/registry.h"
#include "sim/clock.h"
#include "sim/world.h"

namespace metabench::daemon {
namespace {

std::string errorOf(std::string_view csv, const std::string& file = "s.csv") {
  try {
    parseSpecimenCsv(csv, file);
  } catch (const ApiError& e) {
    return std::to_string(e.status()) + " " + e.code() + ": " + e.what();
  }
  return "";
}

TEST(SpecimenImport, ReadsFieldsParametersAndDefaults) {
  auto rows = parseSpecimenCsv(
      "label,type,model,material,arm_angle_deg,notes\n"
      "A-1,bistable_spring,bit-cell,PLA,30,\"first, with a comma\"\n"
      "A-2,,,PETG,,\"two\nlines\"\n"
      ",bistable_spring,curved-beam,,,\n",
      "s.csv");
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0].label, "A-1");
  EXPECT_EQ(rows[0].material, "PLA");
  EXPECT_EQ(rows[0].notes, "first, with a comma");
  EXPECT_DOUBLE_EQ(rows[0].params.at("arm_angle_deg"), 30);
  EXPECT_EQ(rows[0].line, 2);
  EXPECT_EQ(rows[1].type, "bistable_spring");  // empty cells take the defaults
  EXPECT_EQ(rows[1].model, "bit-cell");
  EXPECT_EQ(rows[1].notes, "two\nlines");
  EXPECT_GT(rows[1].params.at("arm_angle_deg"), 0);
  EXPECT_EQ(rows[2].line, 5);  // the quoted line break counted
  EXPECT_EQ(rows[2].model, "curved-beam");
  EXPECT_TRUE(rows[2].label.empty());  // S-NNNN once stored
}

TEST(SpecimenImport, AcceptsAByteOrderMarkAndCrlf) {
  auto rows = parseSpecimenCsv("\xEF\xBB\xBFlabel,arm_angle_deg\r\nB-1,35\r\nB-2,40\r\n", "excel.csv");
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].label, "B-1");  // not "\xEF\xBB\xBFlabel" as a parameter column
  EXPECT_DOUBLE_EQ(rows[1].params.at("arm_angle_deg"), 40);
}

TEST(SpecimenImport, InvalidUtf8IsNamedByFileLineAndCharacter) {
  std::string e = errorOf("label,material\nC-1,PLA\nC-2,M\xE9tal\n", "latin1.csv");
  EXPECT_NE(e.find("400 bad-encoding"), std::string::npos) << e;
  EXPECT_NE(e.find("latin1.csv:3:"), std::string::npos) << e;
  EXPECT_NE(e.find("0xE9 at character 6"), std::string::npos) << e;
  // Overlong forms and surrogates are not UTF-8 either.
  EXPECT_NE(errorOf("label\n\xC0\xAF\n").find("s.csv:2:"), std::string::npos);
  EXPECT_NE(errorOf("label\n\xED\xA0\x80\n").find("s.csv:2:"), std::string::npos);
  EXPECT_EQ(errorOf("label\nK\xC3\xA4se-\xE2\x82\xAC\n"), "");  // "Käse-€" is fine
}

TEST(SpecimenImport, EveryProblemIsReportedWithLineAndColumnAndNothingPasses) {
  std::string e = errorOf(
      "label,type,arm_angle_deg\n"
      "A-1,bistable_spring,30\n"
      "A-2,bistable_spring,steep\n"
      "A-3,fold_cell,30\n"
      "A-4,bistable_spring\n"
      "A-1,bistable_spring,31\n"
      "A-5,bistable_spring,1000\n");
  EXPECT_NE(e.find("422 bad-input: 5 problems, nothing was imported"), std::string::npos) << e;
  EXPECT_NE(e.find("s.csv:3: column 'arm_angle_deg': 'steep' is not a number"), std::string::npos) << e;
  EXPECT_NE(e.find("s.csv:4: cell type 'fold_cell' is not supported"), std::string::npos) << e;
  EXPECT_NE(e.find("s.csv:5: 2 cells, the header has 3"), std::string::npos) << e;
  EXPECT_NE(e.find("s.csv:6: label 'A-1' repeats s.csv:2"), std::string::npos) << e;
  EXPECT_NE(e.find("s.csv:7: "), std::string::npos) << e;
  EXPECT_NE(e.find("arm_angle_deg"), std::string::npos) << e;
  // Non-finite numbers are not numbers.
  EXPECT_NE(errorOf("label,arm_angle_deg\nX,nan\n").find("'nan' is not a number"), std::string::npos);
  EXPECT_NE(errorOf("label,arm_angle_deg\nX,inf\n").find("'inf' is not a number"), std::string::npos);
}

TEST(SpecimenImport, ListsAtMostTheFirstProblemsAndCountsTheRest) {
  std::string csv = "label,arm_angle_deg\n";
  for (int i = 0; i < 100; ++i) csv += "L" + std::to_string(i) + ",x\n";
  std::string e = errorOf(csv);
  EXPECT_NE(e.find("100 problems"), std::string::npos) << e;
  EXPECT_NE(e.find("... and 80 more"), std::string::npos) << e;
}

TEST(SpecimenImport, MalformedFilesAreBadInput) {
  EXPECT_NE(errorOf("").find("400 bad-input: s.csv: empty file"), std::string::npos);
  EXPECT_NE(errorOf("label,,x\nA,1,2\n").find("s.csv:1: empty column name"), std::string::npos);
  EXPECT_NE(errorOf("label,label\nA,B\n").find("column 'label' appears twice"), std::string::npos);
  EXPECT_NE(errorOf("label,notes\nA,\"open\n").find("s.csv:2: a quoted cell is not closed"),
            std::string::npos);
  EXPECT_NE(errorOf("label\n\n").find("no specimen rows"), std::string::npos);
}

TEST(SpecimenImport, JsonRowsAreCheckedLikeSingleBodies) {
  auto body = nlohmann::json::parse(R"({"specimens": [{"label": "J-1"}, {"label": "J-2", "colour": "red"},
                                      {"label": "J-1", "params": {"arm_angle_deg": 30}}]})");
  try {
    checkSpecimenRows(body);
    FAIL() << "accepted";
  } catch (const ApiError& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("specimens[1]: unknown key 'colour'"), std::string::npos) << m;
    EXPECT_NE(m.find("specimens[2]: label 'J-1' repeats specimens[0]"), std::string::npos) << m;
  }
  EXPECT_THROW(checkSpecimenRows(nlohmann::json::parse(R"({"specimens": [], "x": 1})")), ApiError);
  EXPECT_EQ(checkSpecimenRows(nlohmann::json::parse(R"({"specimens": [{}, {}]})")).size(), 2u);
}

TEST(SpecimenImport, SingleBodiesRefuseUnknownKeys) {
  try {
    checkSpecimen(nlohmann::json::parse(R"({"label": "X", "lable": "Y"})"));
    FAIL() << "accepted";
  } catch (const ApiError& e) {
    EXPECT_EQ(e.status(), 400);
    EXPECT_EQ(e.code(), "unknown-key");
    EXPECT_NE(std::string(e.what()).find("'lable'"), std::string::npos);
  }
}

// The bench config against its devices (created, not opened).
struct Built {
  config::BenchConfig cfg;
  sim::RealClock clock;
  sim::World world{clock, sim::WorldConfig{0.002, 42}};
  std::map<std::string, std::unique_ptr<drivers::Device>> devices;
  drivers::ForceGauge* gauge = nullptr;
  drivers::LinearStage* stage = nullptr;
  std::string gauge_role, stage_role;
};

std::unique_ptr<Built> build(const std::string& text) {
  auto b = std::make_unique<Built>();
  b->cfg = config::parseBenchConfig(config::Section::parse(text, "bench.toml"));
  for (const auto& [role, spec] : b->cfg.devices) {
    if (!drivers::findDriver(spec.driver)) return nullptr;  // a backend left out of this build
    auto d = drivers::createDevice(spec, {b->clock, &b->world});
    if (auto* g = dynamic_cast<drivers::ForceGauge*>(d.get())) b->gauge = g, b->gauge_role = role;
    if (auto* s = dynamic_cast<drivers::LinearStage*>(d.get())) b->stage = s, b->stage_role = role;
    b->devices.emplace(role, std::move(d));
  }
  return b;
}

std::string checkError(const std::string& text) {
  auto b = build(text);
  try {
    checkBenchAgainstDevices(b->cfg, *b->gauge, b->gauge_role, *b->stage, b->stage_role);
  } catch (const config::ConfigError& e) {
    return e.what();
  }
  return "";
}

const char* kSim = R"([bench]
sample_rate_hz = 1000
[safety]
max_force_n = 45
travel_margin_mm = 0.5
[devices.gauge]
driver = "sim-gauge"
capacity_n = 50
max_rate_hz = 20000
[devices.stage]
driver = "sim-stage"
min_mm = 0
max_mm = 50
)";

std::string with(std::string text, const std::string& from, const std::string& to) {
  text.replace(text.find(from), from.size(), to);
  return text;
}

TEST(BenchChecks, TravelMarginMustLeaveTravel) {
  EXPECT_EQ(checkError(kSim), "");
  std::string e = checkError(with(kSim, "travel_margin_mm = 0.5", "travel_margin_mm = 25"));
  EXPECT_NE(e.find("bench.toml:5: key 'safety.travel_margin_mm'"), std::string::npos) << e;
  EXPECT_NE(e.find("leaves no travel of stage 'stage' (0..50 mm)"), std::string::npos) << e;
  EXPECT_EQ(checkError(with(kSim, "travel_margin_mm = 0.5", "travel_margin_mm = 24.9")), "");
}

TEST(BenchChecks, SampleRateMustNotExceedTheGaugeRate) {
  std::string e = checkError(with(kSim, "max_rate_hz = 20000", "max_rate_hz = 500"));
  EXPECT_NE(e.find("bench.toml:2: key 'bench.sample_rate_hz': 1000 Hz is faster than gauge 'gauge'"),
            std::string::npos)
      << e;
  // The default rate (1000 Hz) is checked too, and said to be the default.
  e = checkError(with(with(kSim, "sample_rate_hz = 1000\n", ""), "max_rate_hz = 20000", "max_rate_hz = 50"));
  EXPECT_NE(e.find("bench.sample_rate_hz"), std::string::npos) << e;
  EXPECT_NE(e.find("(the default value)"), std::string::npos) << e;
}

TEST(BenchChecks, ForceLimitMustNotExceedTheGaugeCapacity) {
  std::string e = checkError(with(kSim, "max_force_n = 45", "max_force_n = 60"));
  EXPECT_NE(
      e.find("bench.toml:4: key 'safety.max_force_n': 60 N exceeds the capacity of gauge 'gauge' (50 N)"),
      std::string::npos)
      << e;
  EXPECT_EQ(checkError(with(kSim, "max_force_n = 45", "max_force_n = 50")), "");
  EXPECT_EQ(checkError(with(kSim, "max_force_n = 45", "max_force_n = 0")), "");  // 0 = the capacity
}

TEST(BenchChecks, ListenIsCheckedWithFileAndLine) {
  for (const char* bad : {"\"127.0.0.1\"", "\"127.0.0.1:99999\"", "\":80\"", "\"::1:80\"", "\"h:8o\""}) {
    try {
      config::parseBenchConfig(
          config::Section::parse(std::string(kSim) + "[api]\nlisten = " + bad + "\n", "b.toml"));
      ADD_FAILURE() << bad << " accepted";
    } catch (const config::ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("b.toml:15: key 'api.listen'"), std::string::npos) << e.what();
    }
  }
  auto cfg = config::parseBenchConfig(
      config::Section::parse(std::string(kSim) + "[api]\nlisten = \"[::1]:0\"\n", "b.toml"));
  EXPECT_EQ(cfg.api.host, "::1");
  EXPECT_EQ(cfg.api.port, 0);
}

TEST(BenchChecks, TheExampleHardwareBenchesPass) {
  int checked = 0;
  for (const auto& entry : std::filesystem::directory_iterator("tests/hil")) {
    if (entry.path().extension() != ".toml") continue;
    SCOPED_TRACE(entry.path().string());
    std::ifstream in(entry.path());
    std::stringstream text;
    text << in.rdbuf();
    auto b = build(text.str());
    if (!b) continue;
    EXPECT_NO_THROW(checkBenchAgainstDevices(b->cfg, *b->gauge, b->gauge_role, *b->stage, b->stage_role));
    ++checked;
  }
  EXPECT_GE(checked, 1);
}

}  // namespace
}  // namespace metabench::daemon
