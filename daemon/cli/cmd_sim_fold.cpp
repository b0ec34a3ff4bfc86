// `metabench sim fold`: the offline prediction of a fold row (folds in order, the force–compression curve,
// the cell geometry) and its picture.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "analysis/report/fold_report.h"
#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"
#include "daemon/cli/output.h"
#include "sim/fold/fold_cell.h"
#include "sim/fold/fold_model.h"

namespace metabench::cli {

namespace {

struct FoldOptions {
  std::string material = sim::kDefaultFoldMaterial;
  std::vector<std::string> sets;
  std::string output;
  double step_mm = 0.05;
  bool json = false;
  bool list_params = false;
  // A stored fold-row calibration to predict with (read from the daemon); "" or "none": the nominal model.
  std::string calibration;
};

// The values of stored calibration `text` (an id, or "none" for none) for a fold row, read from the daemon;
// sets `id`. Throws CliError: exit 2 for a bad id, a calibration of another model, a retired one or one
// fitted for another version of the model; the daemon's exit code when it cannot be read.
sim::ParamValues storedFoldCalibration(const std::string& text, const Context& ctx, std::int64_t& id) {
  id = 0;
  if (text.empty()) return {};
  const nlohmann::json which = calibrationArgument(text);
  if (which == "none") return {};
  id = which.get<std::int64_t>();
  nlohmann::json c;
  try {
    c = Client(ctx).get("/calibrations/" + std::to_string(id));
  } catch (const CliError& e) {
    if (e.exitCode() == 1) throw CliError(e.what(), 2);  // no such calibration: bad input
    throw;
  }
  const sim::CellType& type = sim::cellType("fold_row");
  const std::string model = c.value("model", "");
  if (c.value("cell_type", "") != type.name() || model != "fold-row")
    throw CliError("calibration " + std::to_string(id) + " is of the " + model + " model (" +
                       c.value("cell_type", "?") + "), not of the fold-row model",
                   2);
  if (c.value("state", "") == "retired")
    throw CliError("calibration " + std::to_string(id) + " is retired; `metabench calibration activate " +
                       std::to_string(id) + "` first if it should be used",
                   2);
  if (c.value("model_version", 0) != type.modelVersion(model))
    throw CliError("calibration " + std::to_string(id) + " was fitted for version " +
                       std::to_string(c.value("model_version", 0)) +
                       " of the fold-row model; this metabench has version " +
                       std::to_string(type.modelVersion(model)),
                   2);
  sim::ParamValues values;
  if (c.contains("params") && c["params"].is_object())
    for (const auto& [name, v] : c["params"].items())
      if (v.is_object() && v.contains("value") && v["value"].is_number())
        values[name] = v["value"].get<double>();
  return values;
}

// `--set` values: a list parameter takes comma-separated numbers, every other key one number.
void parseSets(const std::vector<std::string>& sets, sim::ParamValues& scalars, sim::ParamLists& lists) {
  const auto& list_names = sim::foldListParamNames();
  for (const auto& s : sets) {
    const std::string key = s.substr(0, s.find('='));
    if (std::find(list_names.begin(), list_names.end(), key) != list_names.end()) {
      auto [k, v] = sim::parseListAssignment(s);
      lists[k] = v;
    } else {
      auto [k, v] = sim::parseAssignment(s);
      scalars[k] = v;
    }
  }
}

std::string hingeList(const std::vector<double>& hinges) {
  std::string out;
  for (double t : hinges) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", t);
    out += (out.empty() ? "" : ", ") + std::string(buf);
  }
  return out;
}

void printHuman(const sim::FoldRowModel& m, const sim::FoldRowPrediction& p) {
  std::printf("fold row of %zu cells, material %s (E %g MPa)\n", m.cellCount(), m.material().c_str(),
              m.params().at("youngs_modulus_mpa"));
  std::printf("  hinge thickness (left to right)  %s mm\n", hingeList(m.hingeThicknessMm()).c_str());
  std::printf("  maximum amplitude                %.4g mm\n", m.amplitudeMaxMm());
  std::printf("  compression ratio per cell       %.4g\n", m.compressionRatio());
  std::printf("  row compressed to                %.4g mm\n", p.max_compression_mm);
  std::printf("\n  %-5s %-5s %12s %12s %18s %14s\n", "fold", "cell", "hinge [mm]", "force [N]",
              "compression [mm]", "after [N]");
  for (std::size_t k = 0; k < p.events.size(); ++k) {
    const auto& e = p.events[k];
    std::printf("  %-5zu %-5zu %12.3g %12.4g %18.4g %14.4g\n", k + 1, e.cell, m.hingeThicknessMm()[e.cell],
                e.force_n, e.position_mm, e.force_after_n);
  }
}

int runFold(const FoldOptions& o, const Context& ctx) {
  std::optional<sim::FoldRowModel> model;
  std::int64_t calibration_id = 0;
  try {
    sim::ParamValues scalars;
    sim::ParamLists lists;
    parseSets(o.sets, scalars, lists);
    // Checked as a fold_row specimen is (the cell-type registry), then the row model of that spec with the
    // calibration, as a run of such a specimen pinned to it predicts.
    sim::CellSpec spec =
        sim::cellType("fold_row").resolve({"fold_row", "", o.material, scalars, lists, "", {}});
    const sim::ParamValues calibration = storedFoldCalibration(o.calibration, ctx, calibration_id);
    if (calibration_id > 0)
      spec.calibration = sim::resolveCalibration(sim::cellType("fold_row"), spec.model, calibration);
    model.emplace(sim::foldRowModelOf(spec));
  } catch (const sim::ParamError& e) {
    std::cerr << "metabench sim fold: " << e.what() << "\n";
    return 2;
  } catch (const CliError& e) {
    std::cerr << "metabench sim fold: " << e.what() << "\n";
    return e.exitCode();
  }
  const std::string predicted_with = calibration_id > 0 ? "calibration " + std::to_string(calibration_id)
                                                        : std::string("the nominal model (no calibration)");
  const auto p = model->predict(o.step_mm);
  if (!o.output.empty()) {
    analysis::FoldReportData report;
    report.title = "Predicted fold row: " + std::to_string(model->cellCount()) + " cells, " + o.material;
    report.subtitle = "hinge thickness left to right: " + hingeList(model->hingeThicknessMm()) +
                      " mm  (cells numbered from 0 at the left)";
    for (const auto& pt : p.curve) report.curve.push_back({pt.position_mm, pt.force_n});
    for (const auto& e : p.events) report.folds.push_back({e.cell, e.force_n, e.position_mm});
    report.hinge_thickness_mm = model->hingeThicknessMm();
    report.note =
        "metabench sim fold: cells in series under displacement control; fold force F0 + beta t^3 "
        "fitted to the thesis row (seed 6.4.3); predicted with " +
        predicted_with;
    try {
      analysis::writeFoldReport(report, o.output);
    } catch (const std::invalid_argument& e) {
      std::cerr << "metabench sim fold: " << e.what() << "\n";
      return 2;
    } catch (const std::exception& e) {
      std::cerr << "metabench sim fold: " << e.what() << "\n";
      return 1;
    }
  }
  if (ctx.json) {
    nlohmann::json events = nlohmann::json::array();
    for (const auto& e : p.events) {
      events.push_back({{"cell", e.cell},
                        {"force_n", e.force_n},
                        {"position_mm", e.position_mm},
                        {"force_after_n", e.force_after_n}});
    }
    nlohmann::json curve = nlohmann::json::array();
    for (const auto& pt : p.curve) curve.push_back({pt.position_mm, pt.force_n});
    nlohmann::json params = model->params();
    params[sim::kHingeThicknessKey] = model->hingeThicknessMm();
    const nlohmann::json out = {
        {"material", o.material},
        {"parameters", params},
        {"events", events},
        {"amplitude_max_mm", model->amplitudeMaxMm()},
        {"compression_ratio", model->compressionRatio()},
        {"max_compression_mm", p.max_compression_mm},
        {"calibration_id", calibration_id > 0 ? nlohmann::json(calibration_id) : nlohmann::json()},
        {"curve", curve}};
    std::cout << out.dump() << "\n";
  } else {
    printHuman(*model, p);
    std::cout << "\npredicted with " << predicted_with << "\n";
    if (!o.output.empty()) std::cout << "\npicture written to " << o.output << "\n";
  }
  return 0;
}

}  // namespace

void registerSimFoldCommands(CLI::App& sim, Context& ctx) {
  auto opts = std::make_shared<FoldOptions>();
  auto* fold =
      sim.add_subcommand("fold", "predict a fold row: folds in order and the force-compression curve");
  fold->add_option("--material", opts->material, "material: ninjaflex (default) or pla");
  fold->add_option("--set", opts->sets,
                   "parameter key=value (repeatable); hinge_thickness_mm=0.6,0.8,... one value per cell, "
                   "left to right; see --list-params");
  fold->add_option("-o,--output", opts->output, "write a picture (.svg or .png)");
  fold->add_option("--step-mm", opts->step_mm, "curve point spacing in mm (default 0.05)")
      ->check(CLI::Range(1e-4, 10.0));
  fold->add_option("--calibration", opts->calibration,
                   "predict with this stored fold-row calibration (its parameters read from the daemon), or "
                   "none (the default: the nominal model)");
  fold->add_flag("--json", opts->json, "machine-readable JSON on stdout");
  fold->add_flag("--list-params", opts->list_params, "print the parameters and materials");
  fold->callback([opts, &ctx]() {
    if (opts->json) ctx.json = true;
    if (opts->list_params) {
      std::vector<sim::ParamSpec> specs;
      try {
        specs = sim::foldParamSpecs(opts->material);
      } catch (const sim::ParamError& e) {
        std::cerr << "metabench sim fold: " << e.what() << "\n";
        ctx.exit_code = 2;
        return;
      }
      std::printf("  %-30s list, one value per cell (required)  hinge thickness, left to right\n",
                  sim::kHingeThicknessKey);
      for (const auto& s : specs) {
        std::printf("  %-30s default %-10g range [%g, %g]  %s\n", s.name.c_str(), s.fallback, s.min, s.max,
                    s.help.c_str());
      }
      std::printf("\nmaterials\n");
      for (const auto& m : sim::foldMaterials()) {
        std::printf("  %-12s E %g MPa  %s\n", m.name.c_str(), m.youngs_modulus_mpa, m.note.c_str());
      }
      ctx.exit_code = 0;
      return;
    }
    ctx.exit_code = runFold(*opts, ctx);
  });
}

}  // namespace metabench::cli
