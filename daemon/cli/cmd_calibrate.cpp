// `metabench calibrate`, `metabench calibration list|show|activate|retire`, `metabench repredict`: fits of a
// predictor's parameters to stored runs and their versioned records (the daemon fits and stores; README
// "Calibration").
#include <chrono>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <thread>

#include "daemon/cli/calibration_list.h"
#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"
#include "daemon/cli/output.h"
#include "sim/params.h"

namespace metabench::cli {

std::vector<std::int64_t> parseRunList(const std::string& text, const std::string& option) {
  std::vector<std::int64_t> out;
  std::stringstream in(text);
  std::string part;
  auto number = [&](const std::string& s) -> std::int64_t {
    std::size_t used = 0;
    long long v = 0;
    try {
      v = std::stoll(s, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != s.size() || s.empty() || v <= 0)
      throw CliError(option + ": '" + s + "' is not a run id (a positive whole number)", 2);
    return v;
  };
  while (std::getline(in, part, ',')) {
    if (part.empty()) throw CliError(option + ": empty entry in '" + text + "'", 2);
    const auto dash = part.find('-');
    if (dash == std::string::npos) {
      out.push_back(number(part));
      continue;
    }
    const std::int64_t from = number(part.substr(0, dash)), to = number(part.substr(dash + 1));
    if (to < from) throw CliError(option + ": range '" + part + "' runs backwards", 2);
    if (to - from > 100000) throw CliError(option + ": range '" + part + "' is too long", 2);
    for (std::int64_t i = from; i <= to; ++i) out.push_back(i);
  }
  if (out.empty()) throw CliError(option + ": no run ids in '" + text + "'", 2);
  return out;
}

nlohmann::json calibrationArgument(const std::string& text) {
  if (text == "none") return "none";
  std::size_t used = 0;
  long long v = 0;
  try {
    v = std::stoll(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || v <= 0)
    throw CliError("--calibration: expected a calibration id or `none`, got '" + text + "'", 2);
  return v;
}

namespace {

std::string num(const nlohmann::json& v, int precision = 4) {
  if (!v.is_number()) return "-";
  std::ostringstream out;
  out << std::setprecision(precision) << v.get<double>();
  return out.str();
}

std::string pct(const nlohmann::json& v) {
  if (!v.is_number()) return "-";
  std::ostringstream out;
  out << std::fixed << std::setprecision(2) << v.get<double>() << " %";
  return out.str();
}

void printErrorTable(const nlohmann::json& errors, const std::string& title) {
  if (!errors.is_object() || !errors.contains("summary")) return;
  std::cout << title << "\n";
  std::cout << "  " << std::left << std::setw(20) << "quantity" << std::right << std::setw(14)
            << "before mean" << std::setw(13) << "before max" << std::setw(13) << "after mean"
            << std::setw(13) << "after max"
            << "\n";
  for (const auto& [name, s] : errors["summary"].items()) {
    // A result's error in % of the measured value; a data error (a mechanism's path RMS) in its unit.
    auto cell = [&](const char* when, const char* what) {
      if (!s[when].is_object()) return std::string("-");
      if (s[when].contains("unit")) {
        const auto& v = s[when][std::string(what).rfind("mean", 0) == 0 ? "mean" : "max"];
        if (!v.is_number()) return std::string("-");
        std::ostringstream out;
        out << std::setprecision(3) << v.get<double>() << " " << s[when]["unit"].get<std::string>();
        return out.str();
      }
      return pct(s[when][what]);
    };
    std::cout << "  " << std::left << std::setw(20) << name << std::right << std::setw(14)
              << cell("before", "mean_abs_pct") << std::setw(13) << cell("before", "max_abs_pct")
              << std::setw(13) << cell("after", "mean_abs_pct") << std::setw(13)
              << cell("after", "max_abs_pct") << "\n";
  }
}

// Where the fitted runs come from, for those not measured on this bench: an imported recording's file, a
// dataset's file and the publication it cites. At most kMaxProvenanceRuns runs are looked up.
constexpr std::size_t kMaxProvenanceRuns = 50;

void printProvenance(const nlohmann::json& c, Client& client) {
  if (!c["runs"].is_array()) return;
  std::size_t looked = 0;
  for (const auto& id : c["runs"]) {
    if (looked++ == kMaxProvenanceRuns) {
      std::cout << "  (the other runs' sources: `metabench show RUN`)\n";
      break;
    }
    nlohmann::json run;
    try {
      run = client.get("/runs/" + id.dump());
    } catch (const CliError&) {
      continue;
    }
    if (run.value("source", "") != "imported" || !run["source_file"].is_object()) continue;
    const auto& f = run["source_file"];
    std::cout << "  run " << id << " (specimen " << run["specimen"] << "): imported from "
              << f.value("file", std::string("a file"));
    if (f.value("kind", "") == "dataset" && f["source"].is_object()) {
      std::cout << ", dataset '" << f.value("title", "") << "'\n    from "
                << f["source"].value("citation", "") << ", " << f["source"].value("where", "") << "\n";
    } else {
      std::cout << " (a recording, " << f.value("rows", 0) << " rows)\n";
    }
  }
}

void printCalibration(const nlohmann::json& c, bool full, Client* client = nullptr) {
  std::cout << "calibration " << c["id"] << "  " << c["model"].get<std::string>() << " ("
            << c["cell_type"].get<std::string>() << ", model version " << c["model_version"] << ")  scope "
            << scopeText(c["scope"]) << "  " << c["state"].get<std::string>() << "\n";
  std::cout << "  created " << c["created_at"].get<std::string>() << "  from runs " << c["runs"].dump();
  if (c["supersedes"].is_number()) std::cout << "  supersedes " << c["supersedes"];
  std::cout << "\n";
  if (!c.value("note", "").empty()) std::cout << "  note: " << c["note"].get<std::string>() << "\n";
  if (c.value("origin", nlohmann::json()).is_object())
    std::cout << "  pulled from the lab: calibration " << c["origin"]["local_id"] << " of bench '"
              << c["origin"]["bench"].get<std::string>() << "' (lab id " << c["origin"]["global_id"] << ")\n";
  if (c.value("lab_state", nlohmann::json()).is_string())
    std::cout << "  lab-wide: " << c["lab_state"].get<std::string>() << "\n";
  if (full && client && !c.value("origin", nlohmann::json()).is_object()) printProvenance(c, *client);
  std::cout << "  " << std::left << std::setw(20) << "parameter" << std::right << std::setw(12) << "value"
            << std::setw(12) << "± sigma"
            << "  " << std::left << std::setw(24) << "status"
            << "unit\n";
  for (const auto& [name, p] : c["params"].items()) {
    std::cout << "  " << std::left << std::setw(20) << name << std::right << std::setw(12)
              << num(p["value"], 5) << std::setw(12) << num(p["sigma"], 2) << "  " << std::left
              << std::setw(24) << p.value("status", "") << p.value("unit", "") << "\n";
  }
  const auto& r = c["residual"];
  std::cout << "  residual RMS " << num(r["before"]) << " -> " << num(r["after"]) << " "
            << r.value("unit", "") << "\n";
  if (!full || !c.contains("fit") || !c["fit"].is_object()) return;
  const auto& fit = c["fit"];
  for (const auto& u : fit.value("unidentified", nlohmann::json::array())) {
    std::cout << "  NOT IDENTIFIED by these runs: ";
    bool first = true;
    for (const auto& [n, w] : u["direction"].items()) {
      const double x = w.get<double>();
      if (std::abs(x) < 0.05) continue;  // the direction's main parts only
      std::cout << (first ? (x < 0 ? "-" : "") : (x < 0 ? " - " : " + ")) << num(std::abs(x), 2) << "·" << n;
      first = false;
    }
    std::cout << "  (held " << u["held"].get<std::string>() << " at its default instead of fitting it)\n";
  }
  if (fit.contains("correlation")) {
    const auto& names = fit["correlation"]["names"];
    const auto& m = fit["correlation"]["matrix"];
    if (names.size() > 1) {
      std::cout << "  correlations:";
      for (std::size_t a = 0; a < names.size(); ++a)
        for (std::size_t b = a + 1; b < names.size(); ++b)
          std::cout << "  " << names[a].get<std::string>() << "/" << names[b].get<std::string>() << " "
                    << num(m[a][b], 2);
      std::cout << "\n";
    }
  }
  if (fit.contains("clusters") && fit["clusters"].is_object())
    std::cout << "  clusters of the standard errors: " << fit["clusters"].value("are", std::string("-"))
              << "\n";
  for (const auto& e : fit.value("excluded", nlohmann::json::array()))
    std::cout << "  excluded run " << e["run"] << ": " << e["why"].get<std::string>() << "\n";
  std::cout << "  per run (residual RMS before -> after, " << c["residual"].value("unit", "") << "):";
  int n = 0;
  for (const auto& r : fit.value("per_run", nlohmann::json::array())) {
    std::cout << (n++ % 4 == 0 ? "\n    " : "   ") << "run " << r["run"] << " " << num(r["rms_before"], 3)
              << " -> " << num(r["rms_after"], 3);
  }
  std::cout << "\n  fit: " << fit.value("iterations", 0) << " iterations, " << fit.value("evaluations", 0)
            << " residual evaluations of " << fit.value("residuals", 0) << " residuals, "
            << num(fit["seconds_per_evaluation"].get<double>() * 1000, 3) << " ms each, "
            << num(fit["seconds"], 3) << " s in all\n";
  printErrorTable(fit["quantities"], "  errors on the fitted runs:");
  if (c["validation"].is_object()) {
    if (c["validation"].contains("held_out"))
      printErrorTable(c["validation"]["held_out"], "  validation on runs not fitted:");
    if (c["validation"].contains("kfold")) {
      const auto& k = c["validation"]["kfold"];
      std::cout << "  " << k["k"] << "-fold cross-validation:\n";
      for (const auto& f : k["folds"]) printErrorTable(f["errors"], "   fold " + f["fold"].dump() + ":");
    }
  }
}

}  // namespace

void registerCalibrationCommands(CLI::App& app, Context& ctx) {
  {
    struct Options {
      std::string model, runs, params, scope, validate, note;
      int kfold = 0;
      bool inactive = false;
    };
    auto o = std::make_shared<Options>();
    auto* cmd =
        app.add_subcommand("calibrate", "fit a model's parameters to stored runs; store it as a calibration");
    cmd->add_option("--model", o->model, "predictor model to calibrate (e.g. bit-cell)")->required();
    cmd->add_option("--runs", o->runs, "runs to fit, e.g. 3,5-9")->required();
    cmd->add_option("--params", o->params, "parameters to fit, comma-separated (default: all the model's)");
    cmd->add_option("--scope", o->scope,
                    "material=M,printer=P,batch=B (default: what the runs' specimens share)");
    cmd->add_option("--validate-runs", o->validate, "runs not fitted that the calibration is checked on");
    cmd->add_option("--kfold", o->kfold, "also cross-validate: K folds over the fitted runs")
        ->check(CLI::Range(2, 100));
    cmd->add_option("--note", o->note, "provenance in words, stored with it");
    cmd->add_flag("--inactive", o->inactive,
                  "store it without making it the active calibration of its scope");
    cmd->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    cmd->callback([&ctx, o] {
      guarded(ctx, [&] {
        nlohmann::json body{{"model", o->model}, {"runs", parseRunList(o->runs, "--runs")}};
        if (!o->params.empty()) {
          nlohmann::json names = nlohmann::json::array();
          std::stringstream in(o->params);
          std::string p;
          while (std::getline(in, p, ','))
            if (!p.empty()) names.push_back(p);
          body["params"] = names;
        }
        if (!o->scope.empty()) {
          nlohmann::json scope = nlohmann::json::object();
          std::stringstream in(o->scope);
          std::string kv;
          while (std::getline(in, kv, ',')) {
            const auto eq = kv.find('=');
            if (eq == std::string::npos || eq == 0)
              throw CliError("--scope: expected key=value pairs (material, printer, batch), got '" + kv + "'",
                             2);
            scope[kv.substr(0, eq)] = kv.substr(eq + 1);
          }
          body["scope"] = scope;
        }
        if (!o->validate.empty()) body["validate_runs"] = parseRunList(o->validate, "--validate-runs");
        if (o->kfold > 0) body["kfold"] = o->kfold;
        if (!o->note.empty()) body["note"] = o->note;
        if (o->inactive) body["activate"] = false;
        nlohmann::json c;
        Client client(ctx);
        try {
          c = client.post("/calibrations", body, 600);
        } catch (const CliError& e) {
          if (e.exitCode() == 1) throw CliError(e.what(), 2);  // refused input: nothing was stored
          throw;
        }
        if (ctx.json) {
          std::cout << c.dump(2) << std::endl;
        } else {
          printCalibration(c, true, &client);
        }
      });
    });
  }
  {
    auto* cal = app.add_subcommand("calibration", "stored calibrations: list, show, activate, retire");
    cal->require_subcommand(1);
    auto* list = cal->add_subcommand("list", "every calibration, oldest first");
    auto list_lab = std::make_shared<bool>(false);
    list->add_flag("--lab", *list_lab, "every bench's calibrations from the lab database, with their bench");
    list->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    list->callback([&ctx, list_lab] {
      guarded(ctx, [&] {
        if (*list_lab) {
          auto all = Client(ctx).get("/lab/calibrations");
          if (ctx.json) {
            std::cout << nlohmann::json{{"calibrations", all}}.dump(2) << std::endl;
            return;
          }
          std::cout << labCalibrationListText(all);
          return;
        }
        auto all = Client(ctx).get("/calibrations");
        if (ctx.json) {
          std::cout << nlohmann::json{{"calibrations", all}}.dump(2) << std::endl;
          return;
        }
        std::cout << calibrationListText(all);
      });
    });
    for (const char* what : {"show", "activate", "retire"}) {
      const std::string verb = what;
      const char* help = verb == "show" ? "one calibration with its fit, correlations and validation"
                         : verb == "activate"
                             ? "make it the active calibration of its scope (the one it replaces "
                               "becomes inactive)"
                             : "never apply it again (kept, with its provenance)";
      auto* sub = cal->add_subcommand(what, help);
      auto id = std::make_shared<std::int64_t>(0);
      auto lab = std::make_shared<bool>(false);
      sub->add_option("ID", *id, "calibration id")->required()->check(CLI::PositiveNumber);
      if (verb != "show")
        sub->add_flag("--lab", *lab,
                      verb == "activate"
                          ? "lab-wide, in the lab database: every bench applies it (the lab-active "
                            "one of its model and scope becomes inactive)"
                          : "lab-wide, in the lab database: no bench applies it through the lab "
                            "again");
      sub->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
      sub->callback([&ctx, id, verb, lab] {
        guarded(ctx, [&] {
          Client client(ctx);
          if (*lab) {
            auto r = client.post("/lab/calibrations/" + std::to_string(*id) + "/" + verb,
                                 nlohmann::json::object(), 60);
            if (ctx.json) {
              std::cout << r.dump(2) << std::endl;
              return;
            }
            std::cout << "calibration " << *id << " (lab id " << r["global_id"] << ") is "
                      << r["lab_state"].get<std::string>() << " lab-wide";
            if (r["superseded"].is_number())
              std::cout << "; lab calibration " << r["superseded"] << " is inactive";
            std::cout << "\n";
            if (!r.value("pulled", false))
              std::cout << "this bench has not pulled the change yet; it applies it at its next pull\n";
            return;
          }
          const std::string path = "/calibrations/" + std::to_string(*id);
          auto c =
              verb == "show" ? client.get(path) : client.post(path + "/" + verb, nlohmann::json::object());
          if (ctx.json) {
            std::cout << c.dump(2) << std::endl;
          } else {
            printCalibration(c, verb == "show", &client);
          }
        });
      });
    }
  }
  {
    auto sets = std::make_shared<std::vector<std::string>>();
    auto stiffness = std::make_shared<double>(0);
    auto note = std::make_shared<std::string>();
    auto* cmd = app.add_subcommand(
        "calibrate-frame",
        "push a rigid stop to a low force and back; store the load frame's compliance for every later run");
    cmd->add_option("--set", *sets, "frame method parameter key=value (max_force_n, speed_mm_s, ...)");
    cmd->add_option("--stiffness", *stiffness,
                    "stiffness of the rigid stop in N/mm when it is first registered")
        ->check(CLI::PositiveNumber);
    cmd->add_option("--note", *note, "provenance in words, stored with the calibration");
    cmd->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    cmd->callback([&ctx, sets, stiffness, note] {
      guarded(ctx, [&] {
        nlohmann::json params = nlohmann::json::object();
        for (const auto& text : *sets) {
          try {
            auto [k, v] = sim::parseAssignment(text);
            params[k] = v;
          } catch (const std::exception& e) {
            throw CliError(e.what(), 2);
          }
        }
        nlohmann::json body{{"params", params}};
        if (*stiffness > 0) body["stiffness_n_per_mm"] = *stiffness;
        if (!note->empty()) body["note"] = *note;
        // Accepted once the run is queued (202); the run is followed like `run --wait`, then the fit.
        Client client(ctx);
        auto out = client.post("/calibrations/frame", body);
        const std::int64_t run = out["run"]["id"];
        const std::string path = "/calibrations/frame/" + std::to_string(run);
        if (!ctx.json)
          std::cout << "pushing the rigid stop (load-frame-stop): run " << run << " queued" << std::endl;
        if (!followRun(ctx, client, run)) return;  // Ctrl-C: the run goes on, or was aborted
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
        for (out = client.get(path); out["state"] != "completed" && out["state"] != "failed";
             out = client.get(path)) {
          if (std::chrono::steady_clock::now() > deadline)
            throw CliError("run " + std::to_string(run) + " has ended but its frame calibration is still " +
                           out["state"].get<std::string>() + " after 60 s; see `metabench calibration list`");
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        if (out["state"] == "failed") throw CliError(out["error"].get<std::string>());
        if (ctx.json) {
          std::cout << out.dump(2) << std::endl;
          return;
        }
        const auto& results = out["run"]["results"];
        auto measured = [&](const char* name) {
          return results.contains(name) ? results[name].value("measured", nlohmann::json())
                                        : nlohmann::json();
        };
        std::cout << "run " << out["run"]["id"] << ": push " << num(measured("frame_compliance_mm_per_n"))
                  << " mm/N, return " << num(measured("frame_compliance_return_mm_per_n"))
                  << " mm/N, linearity R² " << num(measured("linearity_r2"), 6) << "\n";
        if (results.contains("frame_compliance_mm_per_n") &&
            results["frame_compliance_mm_per_n"].contains("predicted"))
          std::cout << "  compliance in use before: "
                    << num(results["frame_compliance_mm_per_n"]["predicted"]) << " mm/N\n";
        printCalibration(out["calibration"], false);
        std::cout << "  every later run subtracts "
                  << num(out["calibration"]["params"]["frame_compliance_mm_per_n"]["value"])
                  << " mm/N × force from the stage travel\n";
      });
    });
  }
  {
    auto runs = std::make_shared<std::vector<std::string>>();
    auto calibration = std::make_shared<std::string>();
    auto* cmd = app.add_subcommand(
        "repredict", "predict stored runs again under a calibration (measurements untouched; stored beside)");
    cmd->add_option("RUN", *runs, "run ids or ranges (3 5-9)")->required();
    cmd->add_option("--calibration", *calibration, "calibration id, or `none` for the nominal model")
        ->required();
    cmd->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    cmd->callback([&ctx, runs, calibration] {
      guarded(ctx, [&] {
        nlohmann::json ids = nlohmann::json::array();
        for (const auto& r : *runs)
          for (auto id : parseRunList(r, "RUN")) ids.push_back(id);
        auto out = Client(ctx).post("/repredict",
                                    {{"runs", ids}, {"calibration", calibrationArgument(*calibration)}}, 300);
        if (ctx.json) {
          std::cout << nlohmann::json{{"repredictions", out}}.dump(2) << std::endl;
          return;
        }
        for (const auto& r : out) {
          std::cout << "run " << r["run"] << " under "
                    << (r["calibration_id"] == 0 ? std::string("the nominal model")
                                                 : "calibration " + r["calibration_id"].dump())
                    << ":\n";
          for (const auto& [name, v] : r["predicted"].items())
            std::cout << "  " << std::left << std::setw(22) << name << num(v["value"]) << " "
                      << v["unit"].get<std::string>() << "\n";
        }
      });
    });
  }
}

}  // namespace metabench::cli
