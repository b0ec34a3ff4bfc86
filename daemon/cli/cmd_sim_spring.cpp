// `metabench sim spring` and `metabench sim spring-sweep`: offline spring predictions, reports and the thesis
// sweep.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "analysis/report/spring_report.h"
#include "analysis/spring/spring_features.h"
#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"
#include "sim/spring/spring_cell.h"
#include "sim/spring/spring_model.h"
#include "sim/spring/virtual_spring.h"

namespace metabench::cli {

namespace {

struct SpringOptions {
  std::string model = sim::kDefaultSpringModel;
  std::vector<std::string> sets;
  std::string output;
  double travel_mm = 0;
  int points = 400;
  bool json = false;
  long virtual_seed = -1;   // >= 0: also run a virtual specimen with this seed
  double noise_n = 0.003;   // gauge noise for the virtual run
  std::string calibration;  // a stored calibration id to predict with (read from the daemon)
};

nlohmann::json number(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

nlohmann::json quantitiesJson(const analysis::SpringQuantities& q) {
  return {{"charge_force_n", number(q.charge_force_n)},
          {"trigger_force_n", number(q.trigger_force_n)},
          {"stroke_mm", number(q.stroke_mm)},
          {"charge_energy_mj", number(q.charge_energy_mj)},
          {"trigger_energy_mj", number(q.trigger_energy_mj)},
          {"output_energy_mj", number(q.output_energy_mj)},
          {"bistable", q.bistable}};
}

std::string fmt(const char* f, double v) {
  if (!std::isfinite(v)) return "-";
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

void printHuman(const std::string& model, const sim::ParamValues& params,
                const analysis::SpringPrediction& p) {
  std::cout << "spring model " << model << "\n\nparameters\n";
  for (const auto& [k, v] : params) std::printf("  %-26s %12.6g\n", k.c_str(), v);
  const auto& q = p.quantities;
  std::cout << "\npredicted quantities\n";
  std::printf("  %-26s %12s\n", "bistable", q.bistable ? "yes" : "no");
  std::printf("  %-26s %12s N\n", "charge force", fmt("%.4g", q.charge_force_n).c_str());
  std::printf("  %-26s %12s N\n", "trigger force", fmt("%.4g", q.trigger_force_n).c_str());
  std::printf("  %-26s %12s mm\n", "stroke", fmt("%.4g", q.stroke_mm).c_str());
  std::printf("  %-26s %12s mJ\n", "charge energy", fmt("%.4g", q.charge_energy_mj).c_str());
  std::printf("  %-26s %12s mJ\n", "trigger energy", fmt("%.4g", q.trigger_energy_mj).c_str());
  std::printf("  %-26s %12s mJ\n", "output energy", fmt("%.4g", q.output_energy_mj).c_str());
  std::printf("  %-26s %12s mm\n", "travel", fmt("%.4g", p.forward.back().d_mm).c_str());
  if (!q.bistable) std::cout << "\n(not bistable: trigger force, stroke and trigger energy are 0)\n";
}

int runSpring(const SpringOptions& o, const Context& ctx) {
  sim::ParamValues given;
  std::unique_ptr<sim::SpringModel> model;
  try {
    for (const auto& s : o.sets) {
      auto [k, v] = sim::parseAssignment(s);
      given[k] = v;
    }
    model = sim::makeSpringModel(o.model, given);
  } catch (const sim::ParamError& e) {
    std::cerr << "metabench sim spring: " << e.what() << "\n";
    return 2;
  }
  // A stored calibration, from the daemon: its model must be this one.
  sim::ParamValues calibration;
  std::int64_t calibration_id = 0;
  if (!o.calibration.empty() && o.calibration != "none") {
    std::size_t used = 0;
    long long id = 0;
    try {
      id = std::stoll(o.calibration, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != o.calibration.size() || id <= 0) {
      std::cerr << "metabench sim spring: --calibration expects a calibration id or none, got '"
                << o.calibration << "'\n";
      return 2;
    }
    nlohmann::json c;
    try {
      c = Client(ctx).get("/calibrations/" + std::to_string(id));
    } catch (const CliError& e) {
      std::cerr << "metabench sim spring: " << e.what() << "\n";
      return e.exitCode();
    }
    if (c.value("model", "") != o.model) {
      std::cerr << "metabench sim spring: calibration " << id << " is of the " << c.value("model", "?")
                << " model, not " << o.model << "\n";
      return 2;
    }
    for (const auto& [name, v] : c["params"].items())
      if (v.is_object() && v["value"].is_number()) calibration[name] = v["value"].get<double>();
    calibration_id = id;
  }
  sim::CellSpec spec{"bistable_spring", o.model, "", given, {}, "", calibration};
  const auto prediction = analysis::virtualSpringTruth(*sim::springPredictorOf(spec), o.travel_mm, o.points);
  std::optional<analysis::SpringPrediction> measured;
  if (o.virtual_seed >= 0) {
    // A virtual specimen (hidden as-printed deviation and hysteresis) read through a gauge with Gaussian
    // noise and 0.001 N quantisation: what the simulated bench would measure.
    sim::VirtualSpring spring(o.model, given, sim::springDeviationFromSeed(o.virtual_seed));
    auto truth = analysis::virtualSpringTruth(spring, prediction.forward.back().d_mm, 10 * o.points);
    std::mt19937_64 rng(o.virtual_seed);
    std::normal_distribution<double> noise(0, o.noise_n > 0 ? o.noise_n : 1);
    for (auto* curve : {&truth.forward, &truth.back}) {
      for (auto& p : *curve) {
        if (o.noise_n > 0) p.f_n += noise(rng);
        p.f_n = 0.001 * std::round(p.f_n / 0.001);
      }
    }
    auto a = analysis::analyzeSpring(truth.forward, truth.back);
    truth.quantities = a.quantities;
    truth.points = a.points;
    measured = std::move(truth);
  }
  if (!o.output.empty()) {
    try {
      const std::string title = measured ? "Virtual " + o.model + " spring (seed " +
                                               std::to_string(o.virtual_seed) + ") vs prediction"
                                         : "Predicted " + o.model + " spring";
      auto report =
          analysis::springReport(title, "metabench sim spring", measured ? &*measured : nullptr, &prediction);
      std::string setting;
      for (const auto& [k, v] : model->params()) setting += k + "=" + fmt("%g", v) + "  ";
      report.note = setting;
      analysis::writeForceDisplacementReport(report, o.output);
    } catch (const std::invalid_argument& e) {
      std::cerr << "metabench sim spring: " << e.what() << "\n";
      return 2;
    } catch (const std::exception& e) {
      std::cerr << "metabench sim spring: " << e.what() << "\n";
      return 1;
    }
  }
  if (ctx.json) {
    nlohmann::json curve = nlohmann::json::array();
    for (const auto& p : prediction.forward) curve.push_back({p.d_mm, p.f_n});
    for (const auto& p : prediction.back) curve.push_back({p.d_mm, p.f_n});
    nlohmann::json out = {
        {"model", o.model},
        {"parameters", model->params()},
        {"results", quantitiesJson(prediction.quantities)},
        {"calibration_id", calibration_id > 0 ? nlohmann::json(calibration_id) : nlohmann::json()},
        {"curve", curve}};
    if (measured) out["virtual_results"] = quantitiesJson(measured->quantities);
    std::cout << out.dump() << "\n";
  } else {
    printHuman(o.model, model->params(), prediction);
    std::cout << "\npredicted with "
              << (calibration_id > 0 ? "calibration " + std::to_string(calibration_id)
                                     : std::string("the nominal model (no calibration)"))
              << "\n";
    if (measured) {
      const auto& m = measured->quantities;
      std::cout << "\nvirtual specimen (seed " << o.virtual_seed << ", noise " << o.noise_n << " N)\n";
      std::printf("  %-26s %12s\n", "bistable", m.bistable ? "yes" : "no");
      std::printf("  %-26s %12s N\n", "charge force", fmt("%.4g", m.charge_force_n).c_str());
      std::printf("  %-26s %12s N\n", "trigger force", fmt("%.4g", m.trigger_force_n).c_str());
      std::printf("  %-26s %12s mm\n", "stroke", fmt("%.4g", m.stroke_mm).c_str());
      std::printf("  %-26s %12s mJ\n", "charge energy", fmt("%.4g", m.charge_energy_mj).c_str());
      std::printf("  %-26s %12s mJ\n", "trigger energy", fmt("%.4g", m.trigger_energy_mj).c_str());
      std::printf("  %-26s %12s mJ\n", "output energy", fmt("%.4g", m.output_energy_mj).c_str());
    }
    if (!o.output.empty()) std::cout << "\nreport written to " << o.output << "\n";
  }
  return 0;
}

int runSweep(const std::string& dir, const Context& ctx) {
  std::vector<analysis::SweepResult> results;
  for (const auto& params : sim::thesisSpringSweep()) {
    auto model = sim::makeSpringModel("bit-cell", params);
    analysis::SweepResult r;
    r.params = model->params();
    r.predicted = analysis::predictSpring(*model, 0, 400).quantities;
    results.push_back(std::move(r));
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  auto write = [&](const std::string& name, const std::string& text) {
    const std::string path = (std::filesystem::path(dir) / name).string();
    std::ofstream out(path, std::ios::binary);
    out << text;
    if (!out) throw std::runtime_error("cannot write '" + path + "'");
    return path;
  };
  std::vector<std::string> files;
  try {
    files.push_back(write("spring_sweep.md", analysis::sweepTableMarkdown(results)));
    files.push_back(write("spring_sweep.csv", analysis::sweepTableCsv(results)));
    const std::string title = "Bit-cell spring sweep (thesis 5.4.3), predicted";
    files.push_back(write("spring_sweep.svg", analysis::sweepGridSvg(results, false, title)));
    const auto png = analysis::sweepGridPng(results, false, title);
    files.push_back(write("spring_sweep.png", std::string(png.begin(), png.end())));
  } catch (const std::exception& e) {
    std::cerr << "metabench sim spring-sweep: " << e.what() << "\n";
    return 1;
  }
  int bistable[3] = {0, 0, 0};
  for (std::size_t i = 0; i < results.size(); ++i) bistable[i / 25] += results[i].predicted->bistable;
  if (ctx.json) {
    nlohmann::json out = {{"files", files},
                          {"bistable", {{"20", bistable[0]}, {"30", bistable[1]}, {"40", bistable[2]}}}};
    std::cout << out.dump() << "\n";
  } else {
    std::printf("75 springs predicted; bistable: %d of 25 at 20 deg, %d at 30 deg, %d at 40 deg\n",
                bistable[0], bistable[1], bistable[2]);
    for (const auto& f : files) std::cout << "wrote " << f << "\n";
  }
  return 0;
}

}  // namespace

void registerSimSpringCommands(CLI::App& sim, Context& ctx) {
  auto opts = std::make_shared<SpringOptions>();
  auto* spring =
      sim.add_subcommand("spring", "predict a bistable spring's force-displacement curve and quantities");
  spring->add_option("--model", opts->model, "spring model: bit-cell (default) or curved-beam");
  spring->add_option("--set", opts->sets, "model parameter key=value (repeatable); see --list-params");
  spring->add_option("-o,--output", opts->output, "write a report picture (.svg or .png)");
  spring->add_option("--travel-mm", opts->travel_mm,
                     "push stroke in mm (default: past the second stable state)");
  spring->add_option("--points", opts->points, "samples each way")->check(CLI::Range(3, 200000));
  spring->add_flag("--json", opts->json, "machine-readable JSON on stdout");
  spring
      ->add_option("--virtual", opts->virtual_seed,
                   "also measure a virtual specimen (hidden as-printed deviation from this seed, hysteresis)")
      ->check(CLI::NonNegativeNumber);
  spring
      ->add_option("--noise-n", opts->noise_n, "gauge noise of the virtual measurement in N (default 0.003)")
      ->check(CLI::NonNegativeNumber);
  spring->add_option(
      "--calibration", opts->calibration,
      "predict with this stored calibration (its parameters read from the daemon), or none (the "
      "default: the nominal model)");
  auto list = std::make_shared<bool>(false);
  spring->add_flag("--list-params", *list, "print the model's parameters with defaults and ranges");
  spring->callback([opts, &ctx, list]() {
    if (opts->json) ctx.json = true;
    if (*list) {
      const std::vector<sim::ParamSpec>* specs = nullptr;
      try {
        specs = &sim::springParamSpecs(opts->model);
      } catch (const sim::ParamError& e) {
        std::cerr << "metabench sim spring: " << e.what() << "\n";
        ctx.exit_code = 2;
        return;
      }
      for (const auto& s : *specs) {
        std::printf("  %-26s default %-10g range [%g, %g]  %s\n", s.name.c_str(), s.fallback, s.min, s.max,
                    s.help.c_str());
      }
      ctx.exit_code = 0;
      return;
    }
    ctx.exit_code = runSpring(*opts, ctx);
  });

  auto dir = std::make_shared<std::string>(".");
  auto json = std::make_shared<bool>(false);
  auto* sweep =
      sim.add_subcommand("spring-sweep", "predict the thesis's 75-spring sweep; write table and picture");
  sweep->add_option("-o,--output", *dir, "output folder (default: current folder)");
  sweep->add_flag("--json", *json, "machine-readable JSON on stdout");
  sweep->callback([dir, json, &ctx]() {
    if (*json) ctx.json = true;
    ctx.exit_code = runSweep(*dir, ctx);
  });
}

}  // namespace metabench::cli
