// `metabench import FILE.csv --specimen N --method fold|spring`: a recording made on another instrument,
// stored as a run of the method and analysed exactly as a live run (the daemon parses and checks the file);
// `metabench import --dataset FILE.json`: published results stored as an imported run of their specimen.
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
  std::string dataset;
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

// The file's text and its name without the folder (what the daemon names it by).
std::pair<std::string, std::string> readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw CliError("cannot open '" + path + "'", 2);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in && !in.eof()) throw CliError("cannot read '" + path + "'", 2);
  std::string name = path;
  if (auto slash = name.rfind('/'); slash != std::string::npos) name = name.substr(slash + 1);
  return {text.str(), name};
}

// Posts and treats a refusal as bad input (exit 2): nothing was stored.
nlohmann::json postRefusedIsBadInput(Context& ctx, const std::string& path, const std::string& body,
                                     const char* media) {
  try {
    return Client(ctx).postText(path, body, media);
  } catch (const CliError& e) {
    if (e.exitCode() == 1) throw CliError(e.what(), 2);
    throw;
  }
}

void importRecording(Context& ctx, const ImportOptions& o) {
  if (o.file.empty()) throw CliError("import: give a CSV FILE, or --dataset FILE.json", 2);
  if (o.specimen == 0) throw CliError("import FILE.csv: --specimen is required", 2);
  if (o.method.empty()) throw CliError("import FILE.csv: --method is required (fold, spring)", 2);
  auto [text, name] = readFile(o.file);
  std::string path = "/runs/import?specimen=" + std::to_string(o.specimen) +
                     "&method=" + urlEncode(o.method) + "&file=" + urlEncode(name);
  for (const auto& m : o.maps) {
    auto [key, header] = parseMap(m);
    path += "&map_" + key + "=" + urlEncode(header);
  }
  if (o.rate_hz > 0) {
    std::ostringstream rate;
    rate << std::setprecision(17) << o.rate_hz;
    path += "&rate_hz=" + rate.str();
  }
  if (o.invert_force) path += "&invert_force=1";
  const nlohmann::json run = postRefusedIsBadInput(ctx, path, text, "text/csv");
  if (ctx.json) {
    std::cout << run.dump(2) << std::endl;
  } else {
    printRun(run);
  }
}

void importDataset(Context& ctx, const ImportOptions& o) {
  if (!o.file.empty()) throw CliError("import --dataset takes no CSV FILE as well", 2);
  if (!o.method.empty() || !o.maps.empty() || o.rate_hz > 0 || o.invert_force)
    throw CliError(
        "import --dataset: --method, --map, --rate-hz and --invert-force are for CSV recordings (the dataset "
        "names its method)",
        2);
  auto [text, name] = readFile(o.dataset);
  std::string path = "/runs/import-dataset?file=" + urlEncode(name);
  if (o.specimen > 0) path += "&specimen=" + std::to_string(o.specimen);
  const nlohmann::json run = postRefusedIsBadInput(ctx, path, text, "application/json");
  if (ctx.json) {
    std::cout << run.dump(2) << std::endl;
    return;
  }
  const auto& source = run["source_file"];
  if (run.value("specimen_registered", false))
    std::cout << "registered specimen " << run["specimen"] << " (" << run.value("specimen_label", "")
              << ")\n";
  printRun(run);
  std::cout << "  from " << source["source"].value("citation", "") << ", "
            << source["source"].value("where", "") << "\n";
}

}  // namespace

void registerImportCommands(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<ImportOptions>();
  auto* import = app.add_subcommand(
      "import",
      "store a force-displacement recording made elsewhere (CSV) as a run, analysed like a live one; or a "
      "dataset of published results (--dataset)");
  import->add_option("FILE", o->file,
                     "CSV export: header row, then rows (see README \"Importing recordings\")");
  import->add_option("--dataset", o->dataset,
                     "a dataset file of published results (config/datasets/*.json): stored as an imported "
                     "run of its specimen, registered if needed");
  import
      ->add_option("--specimen", o->specimen,
                   "specimen id the recording is of (with --dataset: use this one, not the dataset's own)")
      ->check(CLI::PositiveNumber);
  import->add_option("--method", o->method, "method to analyse it as (fold, spring)");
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
      if (o->dataset.empty()) {
        importRecording(ctx, *o);
}
else {
  importDataset(ctx, *o);
}
}  // namespace metabench::cli
);
});
}

}  // namespace metabench::cli
