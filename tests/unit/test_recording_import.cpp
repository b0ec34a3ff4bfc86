// Recordings made elsewhere through the service: a spring run's samples, exported and imported back, give the
// live run's results; bad files are refused naming line and column with nothing stored; specimen CSV rows
// carry list parameters.
#include <gtest/gtest.h>

#include <sqlite3.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <sstream>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/service.h"
#include "daemon/specimen_import.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using daemon::ApiError;

namespace {

const char* kConfig =
    "[bench]\ntime = \"simulated\"\nsample_rate_hz = 500\nframe_compliance_mm_per_n = 0.002\n"
    "[safety]\nwatchdog_ms = 5000\nmax_force_n = 45\n[devices.gauge]\ndriver = \"sim-gauge\"\n"
    "capacity_n = 50\nnoise_n = 0.003\nmax_rate_hz = 20000\n[devices.stage]\ndriver = \"sim-stage\"\n"
    "max_mm = 50\nmax_speed_mm_s = 20\naccel_mm_s2 = 200\nstop_decel_mm_s2 = 2000\n[world]\ncontact_mm = 5\n";

std::unique_ptr<daemon::Service> service(const std::string& name) {
  static const metabench::testing::TestDir dir("recimport");
  std::string db = (dir / (name + ".db")).string();
  for (const char* ext : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(db + ext);
  auto bench = std::make_unique<daemon::Bench>(
      config::parseBenchConfig(config::Section::parse(kConfig, "bench")), kConfig);
  return std::make_unique<daemon::Service>(std::move(bench), db);
}

double result(const nlohmann::json& run, const std::string& name, const char* source) {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

std::int64_t count(daemon::Service& s, const std::string& sql) {
  return s.storage().read([&](sqlite3* db) {
    daemon::Statement q(db, sql.c_str());
    return q.step() ? q.integer(0) : std::int64_t{-1};
  });
}

}  // namespace

TEST(RecordingImport, SpringRecordingGivesTheLiveRunsResults) {
  auto s = service("spring");
  std::int64_t id = s->addSpecimen({{"type", "bistable_spring"}, {"label", "SP-1"}})["id"];
  auto live = s->waitRun(s->submitRun({{"method", "spring"}, {"specimen", id}})["id"], 60);
  ASSERT_EQ(live["state"], "completed") << live.dump(1);
  // As a tester would write it: tab separated, position in inches, force in gram-force, time in ms.
  auto samples = s->runSamples(live["id"], -1, 10000000)["samples"];
  std::ostringstream text;
  text.precision(12);
  text << "Operator\tnobody\n\nTime (ms)\tExtension (in)\tLoad (gf)\n";
  for (const auto& r : samples) {
    // Only the stroke itself: the recording starts at contact, as the other instrument zeroed it.
    const std::string phase = r[5];
    if (phase != "push" && phase != "return") continue;
    text << 1000 * r[1].get<double>() << "\t" << r[4].get<double>() / 25.4 << "\t"
         << r[3].get<double>() / 0.00980665 << "\n";
  }
  daemon::RecordingImport req;
  req.specimen = id;
  req.method = "spring";
  req.file = "tester.txt";
  req.text = text.str();
  auto imported = s->importRecording(req);
  EXPECT_EQ(imported["source"], "imported");
  EXPECT_EQ(imported["source_file"]["units"]["force"], "gf");
  EXPECT_EQ(imported["source_file"]["separator"], "\t");
  for (const char* name : {"charge_force_n", "trigger_force_n", "stroke_mm"}) {
    const double m = result(live, name, "measured");
    EXPECT_NEAR(result(imported, name, "measured"), m, 0.02 * std::abs(m)) << name;
    EXPECT_TRUE(std::isfinite(result(imported, name, "predicted"))) << name;
  }
  EXPECT_EQ(result(imported, "bistable", "measured"), 1);
  EXPECT_EQ(imported["sample_count"].get<std::int64_t>(),
            count(*s, "SELECT count(*) FROM samples WHERE run_id=" + imported["id"].dump()));
}

TEST(RecordingImport, BadRecordingsAreRefusedAndNothingIsStored) {
  auto s = service("bad");
  std::int64_t id =
      s->addSpecimen({{"type", "fold_row"}, {"params", {{"hinge_thickness_mm", {0.6, 0.8}}}}})["id"];
  auto refused = [&](const std::string& text, const std::string& expect, const std::string& method = "fold") {
    daemon::RecordingImport r;
    r.specimen = id;
    r.method = method;
    r.file = "bad.csv";
    r.text = text;
    try {
      s->importRecording(r);
      ADD_FAILURE() << "accepted: " << text.substr(0, 60);
    } catch (const ApiError& e) {
      EXPECT_EQ(e.status(), 422) << e.what();
      EXPECT_NE(std::string(e.what()).find(expect), std::string::npos) << e.what();
    }
  };
  refused("t_s,position_mm\n0,0\n0.1,0.1\n", "force");                             // a missing column
  refused("t_s,position_mm,Force (daN)\n0,0,0\n0.1,0.1,1\n", "daN");               // an unknown unit
  refused("t_s,position_mm,force_n\n0,0,0\n0.1,abc,1\n", "bad.csv:3");             // not a number, line named
  refused("t_s,position_mm,force_n\n0,0,0\n0.2,0.1,1\n0.1,0.2,2\n", "bad.csv:4");  // time going back
  refused("t_s,position_mm,force_n\n0,0,0\n0.1,0.1,0\n", "no force");              // nothing loaded it
  refused("t_s,position_mm,force_n\n0,0,0\n0.1,0.1,1\n", "does not test", "spring");  // wrong method
  refused("t_s,position_mm,force_n\n0,0,0\n0.1,0.1,1\n", "unknown method", "bend");
  EXPECT_EQ(count(*s, "SELECT count(*) FROM runs"), 0);
  EXPECT_EQ(count(*s, "SELECT count(*) FROM samples"), 0);
  daemon::RecordingImport r;
  r.specimen = 99;
  r.method = "fold";
  r.text = "t_s,position_mm,force_n\n0,0,0\n0.1,0.1,1\n";
  EXPECT_THROW(s->importRecording(r), ApiError);  // no such specimen
}

TEST(RecordingImport, SpecimenCsvRowsCarryListParameters) {
  auto rows = daemon::parseSpecimenCsv(
      "label,type,material,hinge_thickness_mm,cell_width_mm\nR1,fold_row,ninjaflex,\"0.6,0.8,0.4,1.0\",16\n"
      "R2,fold_row,,0.5;0.7,\n",
      "rows.csv");
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].lists.at("hinge_thickness_mm"), (std::vector<double>{0.6, 0.8, 0.4, 1.0}));
  EXPECT_EQ(rows[0].params.at("cell_width_mm"), 16);
  EXPECT_EQ(rows[1].lists.at("hinge_thickness_mm"), (std::vector<double>{0.5, 0.7}));
  EXPECT_EQ(rows[1].material, "ninjaflex");  // the type's default material
  try {
    daemon::parseSpecimenCsv("label,type,thickness_mm\nS1,bistable_spring,\"0.4,0.5\"\n", "springs.csv");
    FAIL() << "a list for a spring's scalar key was accepted";
  } catch (const ApiError& e) {
    EXPECT_NE(std::string(e.what()).find("springs.csv:2"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("not a list"), std::string::npos) << e.what();
  }
}
