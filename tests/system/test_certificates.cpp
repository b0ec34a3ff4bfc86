// Instrument certificates on the simulated bench (README "Instrument certificates"): add and list through the
// CLI, bad input refused with the field named and nothing stored, a run refused before anything moves on an
// expired certificate or, where the bench requires one, on none, and an override stored with the run and
// shown.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "tests/system/daemon_process.h"

using namespace metabench::testing;
using nlohmann::json;

namespace {

struct Cli {
  int code;
  std::string out, err;
};

struct CertBench {
  metabench::testing::TestDir dir;  // declared first: it goes last, after the daemon
  std::string db;
  std::unique_ptr<DaemonProcess> daemon;

  Cli cli(const std::string& args) const {
    auto err_file = dir / "cli.err";
    CommandResult r = runCommand("METABENCH_SERVER=" + daemon->url() + " " + METABENCH_CLI_PATH + " " + args +
                                 " 2>" + err_file.string() + " </dev/null");
    return {r.exit_code, r.out, readFile(err_file)};
  }
};

// The simulated bench with its gauge's serial number configured, and a certificate required or not.
CertBench startBench(const std::string& name, bool require_certificate) {
  CertBench b;
  b.dir = tempDir(name);
  b.db = (b.dir / "bench.db").string();
  std::string config = simConfig("simulated");
  auto replace = [&](const std::string& from, const std::string& to) {
    auto at = config.find(from);
    if (at == std::string::npos) throw std::runtime_error("no '" + from + "' in the config");
    config.replace(at, from.size(), to);
  };
  replace("driver = \"sim-gauge\"\n", "driver = \"sim-gauge\"\nserial = \"SIM-G-1\"\n");
  if (require_certificate) replace("[safety]\n", "[safety]\nrequire_certificate = true\n");
  writeFile(b.dir / "bench.toml", config);
  b.daemon = std::make_unique<DaemonProcess>(b.dir, (b.dir / "bench.toml").string(), b.db);
  return b;
}

const std::string kGood =
    "instrument cert add --device gauge --id CAL-1 --issued 2026-01-15 --due 2099-12-31 --standard iso7500-1 "
    "--class 1 --range-n 0.5:50 --lab \"Lab A\"";

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

}  // namespace

TEST(Certificates, AddListAndBadInputNamingTheField) {
  auto b = startBench("cert-add", false);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  auto empty = b.cli("instrument cert list --json");
  ASSERT_EQ(empty.code, 0) << empty.err;
  EXPECT_TRUE(json::parse(empty.out)["certificates"].empty());

  const std::string base = "instrument cert add --id BAD-1 --standard iso7500-1 --class 1 ";
  struct Case {
    std::string args, names;
  };
  const Case bad[] = {
      {base + "--device gauge --issued 2026-02-30 --due 2027-01-01 --range-n 0.5:50", "issued:"},
      {base + "--device gauge --issued 2026-01-01 --due 2025-01-01 --range-n 0.5:50", "due:"},
      {base + "--device gauge --issued 2026-01-01 --due 2027-01-01 --range-n 50:0.5", "range_n:"},
      {base + "--device gauge --issued 2026-01-01 --due 2027-01-01 --range-n=-1:50", "range_n:"},
      {base + "--device gauge --issued 2026-01-01 --due 2027-01-01 --range-n 0.5-50", "--range-n"},
      {"instrument cert add --id BAD-1 --standard iso9999 --class 1 --device gauge --issued 2026-01-01 --due "
       "2027-01-01 --range-n 0.5:50",
       "standard:"},
      {"instrument cert add --id BAD-1 --standard iso7500-1 --class 7 --device gauge --issued 2026-01-01 "
       "--due "
       "2027-01-01 --range-n 0.5:50",
       "class:"},
      {base + "--device stage --issued 2026-01-01 --due 2027-01-01 --range-n 0.5:50", "no serial number"},
      {base + "--device nosuch --issued 2026-01-01 --due 2027-01-01 --range-n 0.5:50", "device:"},
  };
  for (const auto& c : bad) {
    SCOPED_TRACE(c.args);
    auto r = b.cli(c.args);
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_TRUE(contains(r.err, c.names)) << r.err;
  }
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM instrument_certificates"), 0);

  auto added = b.cli(kGood + " --json");
  ASSERT_EQ(added.code, 0) << added.err;
  EXPECT_EQ(json::parse(added.out)["serial"], "SIM-G-1");  // keyed to the gauge's serial number
  EXPECT_EQ(
      scalar(b.db,
             "SELECT count(*) FROM instrument_certificates WHERE serial='SIM-G-1' AND certificate='CAL-1' "
             "AND due='2099-12-31' AND standard='iso7500-1' AND class='1' AND range_min_n=0.5 AND "
             "range_max_n=50 AND lab='Lab A'"),
      1);
  auto again = b.cli(kGood);
  EXPECT_EQ(again.code, 1) << "the same certificate twice: " << again.err;
  auto listed = b.cli("instrument cert list --json");
  ASSERT_EQ(listed.code, 0);
  auto certs = json::parse(listed.out)["certificates"];
  ASSERT_EQ(certs.size(), 1u);
  EXPECT_EQ(certs[0]["id"], "CAL-1");
  EXPECT_EQ(certs[0]["expired"], false);
  auto table = b.cli("instrument cert list");
  EXPECT_TRUE(contains(table.out, "CAL-1") && contains(table.out, "SIM-G-1")) << table.out;
}

TEST(Certificates, ExpiredCertificateRefusesTheRunUnlessOverriddenAndTheOverrideIsShown) {
  auto b = startBench("cert-expired", false);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  ASSERT_EQ(b.cli("specimen add --label EX-1").code, 0);
  auto added = b.cli(
      "instrument cert add --device gauge --id EXP-1 --issued 2020-01-01 --due 2021-01-01 --standard "
      "iso7500-1 "
      "--class 1 --range-n 0.5:50");
  ASSERT_EQ(added.code, 0) << added.err;
  EXPECT_TRUE(contains(added.out, "expired")) << added.out;

  auto refused = b.cli("run spring --specimen 1");
  EXPECT_EQ(refused.code, 1);
  for (const char* part : {"'gauge'", "EXP-1", "2021-01-01", "--override-cert"})
    EXPECT_TRUE(contains(refused.err, part)) << part << " in: " << refused.err;
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM runs"), 0) << "nothing queued";

  auto blank = b.cli("run spring --specimen 1 --override-cert \" \"");
  EXPECT_EQ(blank.code, 2) << "an override needs a reason: " << blank.err;
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM runs"), 0);

  auto run = b.cli("run spring --specimen 1 --override-cert \"recalibration booked\" --wait --json");
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(text(b.db, "SELECT cert_override FROM runs WHERE id=1"), "recalibration booked");
  EXPECT_TRUE(contains(text(b.db, "SELECT certificates FROM runs WHERE id=1"), "EXP-1"));
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM events WHERE run_id=1 AND kind='certificate-override'"), 1);
  EXPECT_EQ(text(b.db, "SELECT state FROM runs WHERE id=1"), "completed");

  auto show = b.cli("show 1");
  ASSERT_EQ(show.code, 0) << show.err;
  EXPECT_TRUE(contains(show.out, "certificate override: recalibration booked")) << show.out;
  EXPECT_TRUE(contains(show.out,
                       "certificate EXP-1 (gauge, serial SIM-G-1, iso7500-1 class 1, due 2021-01-01, "
                       "expired)"))
      << show.out;
  auto svg = (b.dir / "report.svg").string();
  auto report = b.cli("report 1 -o " + svg);
  ASSERT_EQ(report.code, 0) << report.err;
  std::string picture = readFile(svg);
  EXPECT_TRUE(contains(picture, "certificate EXP-1")) << "the footer names the certificate";
  EXPECT_TRUE(contains(picture, "certificate override: recalibration booked"));
}

TEST(Certificates, RequiredCertificateMissingRefusesAndAValidOneLetsTheRunGo) {
  auto b = startBench("cert-required", true);
  ASSERT_TRUE(b.daemon->running()) << b.daemon->stderrText();
  ASSERT_EQ(b.cli("specimen add --label RQ-1").code, 0);
  auto refused = b.cli("run spring --specimen 1");
  EXPECT_EQ(refused.code, 1);
  for (const char* part : {"'gauge'", "SIM-G-1", "no calibration certificate", "require_certificate"})
    EXPECT_TRUE(contains(refused.err, part)) << part << " in: " << refused.err;
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM runs"), 0);

  // A certificate whose range ends below the run's force limit: the run goes, with a warning recorded.
  ASSERT_EQ(b.cli("instrument cert add --device gauge --id CAL-9 --issued 2026-01-01 --due 2099-12-31 "
                  "--standard iso376 --class 00 --range-n 0.5:10")
                .code,
            0);
  auto run = b.cli("run spring --specimen 1 --set max_force_n=20 --json");
  ASSERT_EQ(run.code, 0) << run.err;
  auto record = json::parse(run.out);
  EXPECT_TRUE(record["cert_override"].is_null());
  ASSERT_EQ(record["certificates"].size(), 1u);
  EXPECT_EQ(record["certificates"][0]["id"], "CAL-9");
  EXPECT_EQ(record["certificates"][0]["serial"], "SIM-G-1");
  EXPECT_EQ(scalar(b.db, "SELECT count(*) FROM runs WHERE cert_override IS NULL"), 1);
  EXPECT_EQ(scalar(b.db,
                   "SELECT count(*) FROM events WHERE run_id=1 AND kind='certificate-range' AND detail "
                   "LIKE '%20 N%CAL-9%'"),
            1);
}
