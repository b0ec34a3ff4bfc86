// `metabench import FILE.csv --specimen N --method fold|spring`: a recording made on another instrument,
// stored as a run of the method and analysed exactly as a live run (the daemon parses and checks the file).
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"

namespace metabench::cli {

namespace {

struct ImportOptions {
  std::string file;
  std::int64_t specimen = 0;
  std::string method;
  std::vector<std::string> maps;
  double rate_hz = 0;
  bool invert_force = false;
};

// --map force_n="Load (N)": the target column and the header text it is read from.
std::pair<std::string, std::string> parseMap(const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == text.size())
    throw CliError("--map expects COLUMN=\"header text\", got '" + text + "'", 2);
  std::string key = text.substr(0, eq);
  if (key != "force_n" && key != "position_mm" && key != "t_s")
    throw CliError("--map: unknown column '" + key + "' (known: force_n, position_mm, t_s)", 2);
  return {key, text.substr(eq + 1)};
}

void printRun(const nlohmann::json& run) {
  std::cout << "imported run " << run["id"] << " (" << run["method"].get<std::string>() << ", specimen "
            << run["specimen"] << ", " << run["sample_count"] << " samples)\n";
  for (const auto& [name, r] : run["results"].items()) {
    auto show = [&](const char* source) {
      const auto& v = r.contains(source) ? r[source] : nlohmann::json();
      std::ostringstream out;
      if (v.is_number()) {
        out << std::setprecision(4) << v.get<double>();
      } else {
        out << "-";
      }
      return out.str();
    };
    std::cout << "  " << std::left << std::setw(22) << name << std::setw(10) << show("measured")
              << " predicted " << std::setw(10) << show("predicted") << r.value("unit", "") << "\n";
  }
}

}  // namespace

void registerImportCommands(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<ImportOptions>();
  auto* import = app.add_subcommand(
      "import",
      "store a force-displacement recording made elsewhere (CSV) as a run, analysed like a live one");
  import
      ->add_option("FILE", o->file, "CSV export: header row, then rows (see README \"Importing recordings\")")
      ->required();
  import->add_option("--specimen", o->specimen, "specimen id the recording is of")
      ->required()
      ->check(CLI::PositiveNumber);
  import->add_option("--method", o->method, "method to analyse it as (fold, spring)")->required();
  import->add_option(
      "--map", o->maps,
      "COLUMN=\"header text\": read force_n, position_mm or t_s from that column (its unit from "
      "the header, e.g. \"Load (kN)\"); without it standard column names are recognised");
  import->add_option("--rate-hz", o->rate_hz, "sample rate of a file without a time column")
      ->check(CLI::PositiveNumber);
  import->add_flag("--invert-force", o->invert_force, "the file counts compression negative");
  import->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  import->callback([&ctx, o] {
    guarded(ctx, [&] {
      std::ifstream in(o->file, std::ios::binary);
  if (!in) throw CliError("cannot open '" + o->file + "'", 2);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in && !in.eof()) throw CliError("cannot read '" + o->file + "'", 2);
  std::string name = o->file;
  if (auto slash = name.rfind('/'); slash != std::string::npos) name = name.substr(slash + 1);
  std::string path = "/runs/import?specimen=" + std::to_string(o->specimen) +
                     "&method=" + urlEncode(o->method) + "&file=" + urlEncode(name);
  for (const auto& m : o->maps) {
    auto [key, header] = parseMap(m);
    path += "&map_" + key + "=" + urlEncode(header);
  }
  if (o->rate_hz > 0) {
    std::ostringstream rate;
    rate << std::setprecision(17) << o->rate_hz;
    path += "&rate_hz=" + rate.str();
  }
  if (o->invert_force) path += "&invert_force=1";
  // A refused file is bad input (exit 2): nothing was stored.
  nlohmann::json run;
  try {
    run = Client(ctx).postText(path, text.str(), "text/csv");
  } catch (const CliError& e) {
    if (e.exitCode() == 1) throw CliError(e.what(), 2);
    throw;
  }
  if (ctx.json) {
    std::cout << run.dump(2) << std::endl;
  } else {
    printRun(run);
  }
});
}  // namespace metabench::cli
);
}

}  // namespace metabench::cli
