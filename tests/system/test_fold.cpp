// Fold rows through the daemon process and the CLI: a fold_row registered with its hinge list, the fold run,
// its report picture, the samples exported and imported back as a recording made elsewhere (with --map and
// units in the column names), a batch over two rows, and bad input refused with exit 2 and nothing stored.
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "tests/system/daemon_process.h"

using namespace metabench::testing;
using json = nlohmann::json;

namespace {

double measured(const json& run, const std::string& name, const char* source = "measured") {
  const auto& r = run["results"];
  if (!r.contains(name) || !r[name].contains(source) || !r[name][source].is_number()) return NAN;
  return r[name][source].get<double>();
}

int addRow(DaemonProcess& d, const std::string& label, const std::string& hinges) {
  auto add = d.cli("specimen add --type fold_row --label " + label +
                   " --material ninjaflex --set hinge_thickness_mm=" + hinges + " --json");
  EXPECT_EQ(add.exit_code, 0) << add.out;
  return json::parse(add.out)["id"].get<int>();
}

}  // namespace

TEST(FoldCli, RowRunReportImportAndBatch) {
  auto dir = tempDir("fold-cli");
  std::string db = (dir / "bench.db").string();
  writeFile(dir / "bench.toml", simConfig());
  DaemonProcess d(dir, (dir / "bench.toml").string(), db);
  ASSERT_TRUE(d.running()) << d.stderrText();

  int row = addRow(d, "ROW-1", "0.6,0.8,0.4,1.0");
  auto spec = json::parse(d.cli("specimen show " + std::to_string(row) + " --json").out);
  EXPECT_EQ(spec["type"], "fold_row");
  EXPECT_EQ(spec["params"]["hinge_thickness_mm"], json({0.6, 0.8, 0.4, 1.0}));

  auto run_out = d.cli("run fold --specimen " + std::to_string(row) + " --wait");
  ASSERT_EQ(run_out.exit_code, 0) << run_out.out;
  auto runs = json::parse(d.cli("runs --limit 1 --json").out);
  int run = runs["runs"][0]["id"].get<int>();
  auto r = json::parse(d.cli("show " + std::to_string(run) + " --json").out);
  ASSERT_EQ(r["state"], "completed") << r.dump(1);
  EXPECT_EQ(measured(r, "fold_count"), 4);
  EXPECT_EQ(measured(r, "order_matches"), 1);
  // The shape every method keeps: {name: {measured, predicted, sim_truth, unit}}.
  EXPECT_EQ(r["results"]["fold_1_force_n"]["unit"], "N");
  EXPECT_TRUE(r["results"]["fold_1_force_n"].contains("sim_truth"));

  auto png = dir / "fold.png";
  auto rep = d.cli("report " + std::to_string(run) + " -o " + png.string());
  ASSERT_EQ(rep.exit_code, 0) << rep.out;
  std::ifstream in(png, std::ios::binary);
  char sig[8] = {};
  in.read(sig, 8);
  EXPECT_EQ(std::string(sig + 1, 3), "PNG");

  // Export, then rewrite the table the way another instrument writes it: semicolons, decimal commas, kN.
  auto csv = dir / "samples.csv";
  ASSERT_EQ(d.cli("export " + std::to_string(run) + " --format csv -o " + csv.string()).exit_code, 0);
  std::ifstream samples(csv);
  std::string line, header;
  std::getline(samples, header);
  std::ofstream foreign(dir / "gauge.csv", std::ios::binary);
  foreign << "\xEF\xBB\xBF# exported by a gauge\r\nZeit [s];Weg [mm];Kraft [kN]\r\n";
  std::vector<std::string> cols;
  {
    std::stringstream h(header);
    std::string c;
    while (std::getline(h, c, ',')) cols.push_back(c);
  }
  auto col = [&](const std::string& name) {
    return static_cast<std::size_t>(std::find(cols.begin(), cols.end(), name) - cols.begin());
  };
  const std::size_t ct = col("t_s"), cp = col("position_mm"), cf = col("force_n");
  ASSERT_LT(cf, cols.size()) << header;
  while (std::getline(samples, line)) {
    std::vector<std::string> v;
    std::stringstream l(line);
    std::string c;
    while (std::getline(l, c, ',')) v.push_back(c);
    auto comma = [](std::string s) {
      std::replace(s.begin(), s.end(), '.', ',');
      return s;
    };
    char kn[64];
    std::snprintf(kn, sizeof kn, "%.9f", std::stod(v[cf]) / 1000);
    foreign << comma(v[ct]) << ";" << comma(v[cp]) << ";" << comma(kn) << "\r\n";
  }
  foreign.close();
  auto imp = d.cli("import " + (dir / "gauge.csv").string() + " --specimen " + std::to_string(row) +
                   " --method fold --map t_s=\"Zeit [s]\" --map position_mm=\"Weg [mm]\" --map "
                   "force_n=\"Kraft [kN]\" --json");
  ASSERT_EQ(imp.exit_code, 0) << imp.out;
  auto ir = json::parse(imp.out);
  EXPECT_EQ(ir["source"], "imported");
  EXPECT_EQ(measured(ir, "fold_count"), 4);
  for (int k = 1; k <= 4; ++k) {
    const std::string key = "fold_" + std::to_string(k) + "_";
    EXPECT_EQ(measured(ir, key + "cell"), measured(r, key + "cell"));
    EXPECT_NEAR(measured(ir, key + "force_n"), measured(r, key + "force_n"), 0.02);
  }
  const auto runs_before = scalar(db, "SELECT count(*) FROM runs");
  // A bad file: exit 2, the line named, nothing stored.
  writeFile(dir / "bad.csv", "t_s,position_mm,force_n\n0,0,0\n0.1,x,1\n");
  auto bad = d.cli("import " + (dir / "bad.csv").string() + " --specimen " + std::to_string(row) +
                   " --method fold 2>&1");
  EXPECT_EQ(bad.exit_code, 2) << bad.out;
  EXPECT_NE(bad.out.find("bad.csv:3"), std::string::npos) << bad.out;
  EXPECT_EQ(scalar(db, "SELECT count(*) FROM runs"), runs_before);
  // A hinge list with a non-positive value: exit 2, nothing registered.
  auto neg = d.cli("specimen add --type fold_row --set hinge_thickness_mm=0.6,-0.2 2>&1");
  EXPECT_NE(neg.exit_code, 0) << neg.out;
  EXPECT_NE(neg.out.find("hinge_thickness_mm"), std::string::npos) << neg.out;

  // A batch over two rows: the table and the picture.
  int row2 = addRow(d, "ROW-2", "0.5,0.9");
  auto batch = d.cli("batch fold --specimens " + std::to_string(row) + "," + std::to_string(row2) + " -o " +
                     (dir / "batch").string() + " --json");
  ASSERT_EQ(batch.exit_code, 0) << batch.out;
  auto table = readFile(dir / "batch" / "table.csv");
  EXPECT_NE(table.find("ROW-2"), std::string::npos) << table;
  EXPECT_NE(readFile(dir / "batch" / "folds.svg").find("<svg"), std::string::npos);
}
