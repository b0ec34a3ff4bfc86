// `metabench sim mechanism FILE` (motion along the handle path, or with --calibration the slot drive of the
// bench) and `metabench sim mechanisms` (counts).
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include <nlohmann/json.hpp>

#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"
#include "sim/mechanism/constraint_graph.h"
#include "sim/mechanism/enumeration.h"
#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/mechanism_cell.h"
#include "sim/mechanism/motion.h"
#include "sim/mechanism/size_bound.h"

namespace metabench::cli {

namespace {

namespace mech = metabench::sim::mechanism;

nlohmann::ordered_json vec(const Eigen::Vector2d& v) {
  return nlohmann::ordered_json::array({v.x(), v.y()});
}

// A frame's outcome: the target reached, not reachable (the handle held at the closest reachable point,
// thesis 4.5.1), or the solver failed (the result is neither).
const char* frameStatus(const mech::Frame& f) {
  if (!f.converged) return "solver_failed";
  return f.reached ? "reached" : "unreachable";
}

void runMechanism(const std::string& file, bool direct, int max_iterations, Context& ctx) {
  mech::MechanismSpec spec;
  mech::MotionResult result;
  try {
    spec = mech::loadMechanism(file);
    mech::MotionOptions options;
    options.nlp.max_iterations = max_iterations;
    mech::requireWithinSizeBound(spec, file, direct);
    result = mech::simulate(spec, direct ? mech::FormulationKind::kDirect : mech::FormulationKind::kReduced,
                            options);
  } catch (const mech::MechanismError& e) {
    std::cerr << "metabench: " << e.what() << "\n";
    ctx.exit_code = 2;
    return;
  }
  const std::vector<mech::GridVertex> locked = mech::ConstraintGraph(spec).lockedShearCells();
  if (ctx.json) {
    nlohmann::ordered_json out;
    out["dof"] = result.dof;
    out["dof_anchored"] = result.dof_anchored;
    out["locked_shear_cells"] = nlohmann::ordered_json::array();  // S cells that cannot shear (thesis 4.4)
    for (const auto& c : locked) out["locked_shear_cells"].push_back({c.i, c.j});
    out["formulation"] = direct ? "direct" : "reduced";
    out["solver_failed_frames"] = result.solver_failures;
    out["frames"] = nlohmann::ordered_json::array();
    for (const auto& f : result.frames) {
      nlohmann::ordered_json jf;
      jf["target"] = vec(f.target);
      jf["handle"] = vec(f.handle);
      jf["status"] = frameStatus(f);
      jf["reached"] = f.reached;
      jf["fallback"] = f.fallback;
      jf["converged"] = f.converged;
      jf["energy"] = f.energy;
      jf["force"] = vec(f.force);
      jf["mobile_directions"] = f.mobile_directions;
      nlohmann::ordered_json verts = nlohmann::ordered_json::object();
      for (size_t k = 0; k < result.track.size(); ++k)
        verts[mech::vertexKey(result.track[k])] = vec(f.tracked[k]);
      jf["vertices"] = verts;
      out["frames"].push_back(jf);
    }
    std::cout << out.dump() << "\n";
  } else {
    std::printf("%s: %d x %d cells, %d DoF (%d after anchoring), %zu frames (%s formulation)\n",
                spec.name.c_str(), spec.cols, spec.rows, result.dof, result.dof_anchored,
                result.frames.size(), direct ? "direct" : "reduced");
    if (!locked.empty()) {
      std::printf("shear cells that cannot shear:");
      for (const auto& c : locked) std::printf(" (%d,%d)", c.i, c.j);
      std::printf("\n");
    }
    std::printf("%5s  %21s  %21s  %7s  %12s  %23s\n", "frame", "target", "handle", "reached", "energy",
                "force");
    int missed = 0;
    for (size_t k = 0; k < result.frames.size(); ++k) {
      const auto& f = result.frames[k];
      const char* reached = !f.converged ? "FAILED" : f.reached ? "yes" : (f.fallback ? "no*" : "no");
      missed += f.converged && !f.reached ? 1 : 0;
      std::printf("%5zu  (%9.5f,%9.5f)  (%9.5f,%9.5f)  %7s  %12.6g  (%10.5g,%10.5g)\n", k, f.target.x(),
                  f.target.y(), f.handle.x(), f.handle.y(), reached, f.energy, f.force.x(), f.force.y());
    }
    if (missed > 0)
      std::printf(
          "%d frame(s) not reachable: the handle was held at the closest reachable point (thesis 4.5.1)\n",
          missed);
  }
  if (result.solver_failures > 0) {
    std::cerr << "metabench: " << file << ": the solver failed on " << result.solver_failures << " of "
              << result.frames.size()
              << " frame(s) (marked FAILED, status \"solver_failed\"): their results are not solutions\n";
    ctx.exit_code = 1;
  }
}

// The slot drive of the bench (the motion method's prediction) with a stored calibration, or the nominal one
// ("none"): the handle force over the stage deflection each way and the tracked vertices.
void runSlotDrive(const std::string& file, const std::vector<std::string>& sets, const std::string& which,
                  int points, Context& ctx) {
  const char* who = "metabench sim mechanism";
  sim::CellSpec given{"mechanism", "slot-drive", "", {}, {}, "", {}};
  {
    std::ifstream in(file, std::ios::binary);
    if (!in) {
      std::cerr << who << ": cannot read " << file << "\n";
      ctx.exit_code = 2;
      return;
    }
    std::ostringstream text;
    text << in.rdbuf();
    given.design = text.str();
  }
  std::int64_t calibration_id = 0;
  if (which != "none") {
    std::size_t used = 0;
    long long id = 0;
    try {
      id = std::stoll(which, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != which.size() || id <= 0) {
      std::cerr << who << ": --calibration expects a calibration id or 'none', got '" << which << "'\n";
      ctx.exit_code = 2;
      return;
    }
    nlohmann::json c;
    try {
      c = Client(ctx).get("/calibrations/" + std::to_string(id));
    } catch (const CliError& e) {
      std::cerr << who << ": " << e.what() << "\n";
      ctx.exit_code = e.exitCode();
      return;
    }
    if (c.value("model", "") != "slot-drive") {
      std::cerr << who << ": calibration " << id << " is of the " << c.value("model", "?")
                << " model, not slot-drive (the mechanism's)\n";
      ctx.exit_code = 2;
      return;
    }
    for (const auto& [name, v] : c["params"].items())
      if (v.is_object() && v["value"].is_number()) given.calibration[name] = v["value"].get<double>();
    calibration_id = id;
  }
  const sim::MechanismType type;
  sim::CellSpec spec;
  double stroke = 0;
  std::vector<std::string> keys;
  std::vector<double> d, s, push, back;
  std::vector<std::vector<Eigen::Vector2d>> tracked;
  try {
    for (const auto& a : sets) {
      auto [k, v] = sim::parseAssignment(a);
      given.params[k] = v;
    }
    const sim::ParamValues calibration = given.calibration;
    given.calibration.clear();
    spec = type.resolve(given);
    spec.calibration = sim::resolveCalibration(type, "slot-drive", calibration);
    stroke = type.strokeMm(spec);
    const auto drive = sim::calibratedSlotOf(spec, stroke);
    for (const auto& v : sim::mechanismOf(spec).track) keys.push_back(mech::vertexKey(v));
    for (int k = 0; k < points; ++k) {
      const double at = stroke * k / (points - 1);
      d.push_back(at);
      s.push_back(drive.handleAt(at));
      push.push_back(drive.gaugeForce(at, +1));
      back.push_back(drive.gaugeForce(at, -1));
      tracked.push_back(drive.trackedAt(at));
    }
  } catch (const std::invalid_argument& e) {  // sim::ParamError and MechanismError
    std::cerr << who << ": " << e.what() << "\n";
    ctx.exit_code = 2;
    return;
  }
  if (ctx.json) {
    nlohmann::ordered_json out;
    out["model"] = "slot-drive";
    out["calibration_id"] = calibration_id > 0 ? nlohmann::ordered_json(calibration_id) : nullptr;
    out["calibration"] = spec.calibration;
    out["stroke_mm"] = stroke;
    out["samples"] = nlohmann::ordered_json::array();
    for (std::size_t k = 0; k < d.size(); ++k) {
      nlohmann::ordered_json verts = nlohmann::ordered_json::object();
      for (std::size_t m = 0; m < keys.size(); ++m) verts[keys[m]] = vec(tracked[k][m]);
      out["samples"].push_back({{"d_mm", d[k]},
                                {"handle_mm", s[k]},
                                {"push_force_n", push[k]},
                                {"return_force_n", back[k]},
                                {"vertices", verts}});
    }
    std::cout << out.dump() << "\n";
    return;
  }
  std::printf("%s: slot drive over a %.4g mm stroke, predicted with %s\n", file.c_str(), stroke,
              calibration_id > 0 ? ("calibration " + std::to_string(calibration_id)).c_str()
                                 : "the nominal model (no calibration)");
  for (const auto& [k, v] : spec.calibration) std::printf("  %-24s %10.5g\n", k.c_str(), v);
  std::printf("%9s  %9s  %10s  %10s", "d_mm", "handle_mm", "push_n", "return_n");
  for (const auto& k : keys) std::printf("  %19s", ("vertex " + k).c_str());
  std::printf("\n");
  for (std::size_t k = 0; k < d.size(); ++k) {
    std::printf("%9.4f  %9.4f  %10.5f  %10.5f", d[k], s[k], push[k], back[k]);
    for (const auto& p : tracked[k]) std::printf("  (%8.3f,%8.3f)", p.x(), p.y());
    std::printf("\n");
  }
}

void runCount(int cols, int rows, const std::string& method, Context& ctx) {
  mech::MechanismCount count;
  try {
    if (method == "brute") {
      count = mech::enumerateBruteForce(cols, rows);
    } else {
      count = mech::countByFormula(cols, rows);
      if (method == "both") {
        const mech::MechanismCount brute = mech::enumerateBruteForce(cols, rows);
        if (brute.unique != count.unique || brute.by_dof != count.by_dof) {
          std::cerr << "metabench: brute force and formula disagree on " << cols << " x " << rows << "\n";
          ctx.exit_code = 1;
          return;
        }
      }
    }
  } catch (const std::exception& e) {
    std::cerr << "metabench: " << e.what() << "\n";
    ctx.exit_code = 2;
    return;
  }
  if (ctx.json) {
    nlohmann::ordered_json out;
    out["cols"] = count.cols;
    out["rows"] = count.rows;
    out["unique"] = count.unique;
    nlohmann::ordered_json by = nlohmann::ordered_json::object();
    for (const auto& [k, v] : count.by_dof) by[std::to_string(k)] = v;
    out["by_dof"] = by;
    out["method"] = method;
    std::cout << out.dump() << "\n";
  } else {
    std::printf("%d x %d grid: %llu unique mechanisms (%s)\n", count.cols, count.rows,
                static_cast<unsigned long long>(count.unique), method.c_str());
    for (const auto& [k, v] : count.by_dof)
      std::printf("  %2d DoF: %llu\n", k, static_cast<unsigned long long>(v));
  }
}

}  // namespace

void registerSimMechanismCommands(CLI::App& sim, Context& ctx) {
  auto* one = sim.add_subcommand("mechanism", "simulate a cell-grid mechanism along its handle path");
  auto file = std::make_shared<std::string>();
  auto direct = std::make_shared<bool>(false);
  auto max_iterations = std::make_shared<int>(mech::NlpOptions{}.max_iterations);
  one->add_option("FILE", *file, "mechanism description (JSON, see sim/mechanism/README.md)")->required();
  one->add_flag("--direct", *direct, "use the direct full-vertex formulation (reference; slower)");
  one->add_option("--max-iterations", *max_iterations, "Ipopt iteration limit per solve")
      ->check(CLI::Range(1, 100000));
  auto calibration = std::make_shared<std::string>();
  auto sets = std::make_shared<std::vector<std::string>>();
  auto points = std::make_shared<int>(21);
  one->add_option(
      "--calibration", *calibration,
      "the bench's slot drive instead (the motion method's prediction: handle force each way and "
      "the tracked vertices over the stage deflection) with this stored calibration (read from the "
      "daemon), or 'none' for the nominal model");
  one->add_option("--set", *sets,
                  "with --calibration: a mechanism specimen parameter key=value (cell_size_mm, "
                  "hinge_stiffness_nmm, stroke_mm, direction_deg; repeatable)");
  one->add_option("--points", *points, "with --calibration: samples over the stroke")
      ->check(CLI::Range(2, 100000));
  one->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  one->callback([file, direct, max_iterations, calibration, sets, points, &ctx] {
    if (!calibration->empty()) {
      runSlotDrive(*file, *sets, *calibration, *points, ctx);
    } else if (!sets->empty()) {
      std::cerr << "metabench sim mechanism: --set applies to the slot drive: give --calibration ID|none\n";
      ctx.exit_code = 2;
    } else {
      runMechanism(*file, *direct, *max_iterations, ctx);
    }
  });

  auto* many =
      sim.add_subcommand("mechanisms", "count the distinct mechanisms on a cols x rows grid, by DoF");
  auto cols = std::make_shared<int>(0);
  auto rows = std::make_shared<int>(0);
  auto method = std::make_shared<std::string>("formula");
  many->add_option("--cols", *cols, "grid columns")->required()->check(CLI::Range(1, 20));
  many->add_option("--rows", *rows, "grid rows")->required()->check(CLI::Range(1, 20));
  many->add_option("--method", *method, "formula (seed 4.10), brute (all 2^(cols*rows) typings) or both")
      ->check(CLI::IsMember({"formula", "brute", "both"}));
  many->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  many->callback([cols, rows, method, &ctx] { runCount(*cols, *rows, *method, ctx); });
}

}  // namespace metabench::cli
