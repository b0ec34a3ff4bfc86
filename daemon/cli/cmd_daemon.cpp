// CLI commands that talk to metabenchd: status, devices, methods, specimen, run, runs, show, export, report,
// resume, abort, estop, batch.
#include <unistd.h>

#include <csignal>

#include <algorithm>
#include <cctype>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>

#include "analysis/report/durability_report.h"
#include "analysis/report/plot.h"
#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"
#include "daemon/cli/output.h"
#include "sim/cells/cell_type.h"
#include "sim/params.h"

namespace metabench::cli {

namespace {

nlohmann::json assignments(const std::vector<std::string>& sets) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& s : sets) {
    try {
      auto [k, v] = sim::parseAssignment(s);
      out[k] = v;
    } catch (const std::exception& e) {
      // A word (e.g. raw_every=log) goes to the daemon as it is; the method knows its words.
      auto eq = s.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == s.size()) throw CliError(e.what(), 2);
      out[s.substr(0, eq)] = s.substr(eq + 1);
    }
  }
  return out;
}

// Specimen parameters: key=value, or key=v1,v2,... for a list parameter (one value per cell, left to right).
nlohmann::json specimenAssignments(const std::vector<std::string>& sets) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& s : sets) {
    try {
      auto eq = s.find('=');
      if (eq != std::string::npos && s.find(',', eq) != std::string::npos) {
        auto [k, values] = sim::parseListAssignment(s);
        out[k] = values;
      } else {
        auto [k, v] = sim::parseAssignment(s);
        out[k] = v;
      }
    } catch (const std::exception& e) {
      throw CliError(e.what(), 2);
    }
  }
  return out;
}

// A relative error for a table column: two decimals ("-0.00 %", "12.35 %").
std::string percent(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f %%", v);
  return buf;
}

std::string fixed(double v, int digits = 4) {
  std::ostringstream out;
  out << std::setprecision(digits) << v;
  return out.str();
}

// "1234 of 100000" from a run record's "cycles" ({"last_completed": k or null, "total": N}). Cycle 0
// characterises the specimen and the test cycles 1..N follow, so the last completed cycle k is also the
// number of test cycles done.
std::string cyclesDone(const nlohmann::json& cycles) {
  const auto& last = cycles.contains("last_completed") ? cycles["last_completed"] : nlohmann::json();
  std::string out =
      std::to_string(last.is_number_integer() ? std::max<std::int64_t>(0, last.get<std::int64_t>()) : 0);
  if (cycles.contains("total") && cycles["total"].is_number_integer())
    out += " of " + std::to_string(cycles["total"].get<std::int64_t>());
  return out;
}

void printRun(const nlohmann::json& run) {
  std::cout << "run " << run["id"] << "  " << run["method"].get<std::string>() << "  specimen "
            << run["specimen"] << "  state " << run["state"].get<std::string>() << "  samples "
            << run["sample_count"] << "\n";
  if (!run["error"].get<std::string>().empty())
    std::cout << "  error: " << run["error"].get<std::string>() << "\n";
  if (const auto& o = run.value("origin", nlohmann::json()); o.is_object())
    std::cout << "  fetched from the lab: ran on bench '" << o["bench"].get<std::string>() << "' as run "
              << o["local_id"] << " (lab id " << o["global_id"] << ")\n";
  if (std::string certs = certificateText(run, "\n  "); !certs.empty()) std::cout << "  " << certs << "\n";
  const auto& fetched_from = run.value("origin", nlohmann::json());
  if (fetched_from.is_object()) {
    // Its frozen prediction was made on its own bench, with that bench's calibration.
    const auto cal =
        run.value("source_file", nlohmann::json::object()).value("calibration_local_id", nlohmann::json());
    std::cout << "  predicted on bench '" << fetched_from["bench"].get<std::string>() << "' with "
              << (cal.is_number() ? "its calibration " + cal.dump() : std::string("the nominal model"))
              << "\n";
  } else if (run.contains("calibration_id"))
    std::cout << "  predicted with "
              << (run["calibration_id"].is_number() ? "calibration " + run["calibration_id"].dump()
                                                    : std::string("the nominal model (no calibration)"))
              << "\n";
  if (run.contains("cycles") && run["cycles"].is_object()) {
    const auto& last = run["cycles"].value("last_completed", nlohmann::json());
    std::cout << "  cycles " << cyclesDone(run["cycles"]) << " completed ("
              << (last.is_number_integer() ? "after the characterisation cycle 0"
                                           : "the characterisation cycle 0 has not ended")
              << ")\n";
  }
  if (run.contains("stop_reason") && run["stop_reason"].is_string()) {
    // A mechanism's durability run has a reference peak handle force rather than a charge force.
    const bool mechanism = run.contains("results") && run["results"].contains("reference_handle_force_n");
    const std::string reason = run["stop_reason"],
                      text = analysis::durabilityStopReasonText(reason, mechanism);
    std::cout << "  stop reason: " << reason << (text != reason ? " (" + text + ")" : std::string()) << "\n";
  }
  if (run.contains("resumable") && run["resumable"].is_boolean() && run["resumable"].get<bool>()) {
    std::cout << "  resumable: `metabench resume " << run["id"]
              << "` continues after the last completed cycle\n";
  }
  if (run["results"].empty()) return;
  bool truth = false;
  int name_width = 20;  // the longest name and two spaces (durability names are longer than the spring's)
  for (const auto& [name, r] : run["results"].items()) {
    truth = truth || r.contains("sim_truth");
    name_width = std::max(name_width, static_cast<int>(name.size()) + 2);
  }
  std::cout << "\n  " << std::left << std::setw(name_width) << "quantity" << std::right << std::setw(12)
            << "measured" << std::setw(12) << "predicted" << std::setw(10) << "error";
  if (truth) std::cout << std::setw(14) << "hidden truth";
  std::cout << "  unit\n";
  // Flags read yes/no; other unitless results are counts or cell numbers.
  auto flag = [](const std::string& name) { return name == "bistable" || name == "order_matches"; };
  auto cell = [&](const nlohmann::json& r, const char* key, const std::string& name) -> std::string {
    if (!r.contains(key)) return "-";
    if (r[key].is_null()) return "n/a";
    double v = r[key];
    if (flag(name)) return v != 0 ? "yes" : "no";
    // A whole number (a count of cycles) in full, not as 1.106e+04.
    if (v == std::floor(v) && std::abs(v) < 1e15) return std::to_string(static_cast<long long>(v));
    return fixed(v);
  };
  // Spring quantities in their reading order first, then anything else.
  std::vector<std::string> order = {"charge_force_n",    "trigger_force_n",  "stroke_mm", "charge_energy_mj",
                                    "trigger_energy_mj", "output_energy_mj", "bistable"};
  for (const auto& [name, r] : run["results"].items()) {
    if (std::find(order.begin(), order.end(), name) == order.end()) order.push_back(name);
  }
  for (const auto& name : order) {
    if (!run["results"].contains(name)) continue;
    const auto& r = run["results"][name];
    std::string unit = r.value("unit", "");
    std::cout << "  " << std::left << std::setw(name_width) << name << std::right << std::setw(12)
              << cell(r, "measured", name) << std::setw(12) << cell(r, "predicted", name) << std::setw(10)
              << (r.contains("error_pct") ? percent(r["error_pct"].get<double>()) : std::string("-"));
    if (truth) std::cout << std::setw(14) << cell(r, "sim_truth", name);
    std::cout << "  " << unit << "\n";
  }
}

// The progress line of a cycling run from the live answer's "cycle" ({"done": last completed cycle or -1,
// "total": the last planned cycle N, "charge_force_n", "handle_force_max_n", "path_rms_mm", "cycles_per_s",
// "eta_s"}): "cycle 1234 of 100000 (1.2 %)  3.21 cycles/s  8 h 34 min left  charge 2.345 N", where cycle k is
// the last completed one (cycle 0 characterises the specimen, the test cycles 1..N follow); a mechanism's
// run ends in "peak 1.234 N  path 0.045 mm" instead (its last peak handle force and newest path error).
// `percent` is set to the whole per cent done (-1 when the total is not known).
std::string cycleLine(const nlohmann::json& cycle, int& percent) {
  auto number = [&](const char* key) {
    return cycle.contains(key) && cycle[key].is_number() ? cycle[key].get<double>() : NAN;
  };
  const double done = number("done"), total = number("total"), rate = number("cycles_per_s"),
               eta = number("eta_s"), charge = number("charge_force_n");
  const long long completed = std::isfinite(done) ? std::max(0LL, std::llround(done)) : 0;
  char buf[160];
  std::string line = "cycle " + std::to_string(completed);
  percent = -1;
  if (std::isfinite(total) && total > 0) {
    const double pct = std::clamp(100.0 * static_cast<double>(completed) / total, 0.0, 100.0);
    percent = static_cast<int>(pct);
    std::snprintf(buf, sizeof buf, " of %.0f", total);
    line += buf;
    if (!(done >= 0)) {
      line += " (characterising)";  // cycle 0 runs
    } else {
      std::snprintf(buf, sizeof buf, " (%.1f %%)", pct);
      line += buf;
    }
  }
  if (rate > 0) {
    std::snprintf(buf, sizeof buf, "  %.3g cycles/s", rate);
    line += buf;
  } else {
    line += "  - cycles/s";  // the daemon measures the rate over a second or more
  }
  line += std::isfinite(eta) ? "  " + analysis::plot::duration(eta) + " left" : std::string("  time left -");
  const double peak = number("handle_force_max_n"), path = number("path_rms_mm");
  if (std::isfinite(charge)) {
    std::snprintf(buf, sizeof buf, "  charge %.3f N", charge);
    line += buf;
  } else if (std::isfinite(peak)) {
    std::snprintf(buf, sizeof buf, "  peak %.3f N", peak);
    line += buf;
    if (std::isfinite(path)) {
      std::snprintf(buf, sizeof buf, "  path %.3f mm", path);
      line += buf;
    } else {
      line += "  path -";
    }
  } else {
    line += "  charge -";
  }
  return line;
}

// A progress bar on a terminal; on a pipe or a log file, one line per step instead. A cycling run shows its
// cycle line instead of the bar (on a pipe: one line per step and per whole per cent of the cycles).
void progressBar(const nlohmann::json& live, double force_n, double position_mm) {
  static int last_step = -1, last_percent = -2;
  static std::size_t last_width = 0;  // of the line on the terminal, to blank what a shorter one leaves
  const bool tty = isatty(STDERR_FILENO);
  int step = live.value("step", 0), steps = std::max(1, live.value("steps", 1));
  if (live.contains("cycle") && live["cycle"].is_object()) {
    int percent = -1;
    const std::string line = cycleLine(live["cycle"], percent);
    if (!tty) {
      static std::string last_line;
      if ((step != last_step || percent != last_percent) && line != last_line) {
        std::fprintf(stderr, "%s\n", line.c_str());
        last_line = line;
      }
      last_step = step;
      last_percent = percent;
      return;
    }
    std::fprintf(stderr, "\r%s%s", line.c_str(),
                 std::string(last_width > line.size() ? last_width - line.size() : 0, ' ').c_str());
    last_width = line.size();
    std::fflush(stderr);
    return;
  }
  double fraction = std::clamp((step + live.value("progress", 0.0)) / steps, 0.0, 1.0);
  if (!tty) {
    if (step != last_step)
      std::fprintf(stderr, "step %d/%d  %8.3f mm  %8.3f N\n", step + 1, steps, position_mm, force_n);
    last_step = step;
    return;
  }
  int width = 30, filled = static_cast<int>(fraction * width);
  char line[160];
  std::snprintf(line, sizeof line, "[%s%s] %3.0f%%  step %d/%d  %8.3f mm  %8.3f N ",
                std::string(filled, '#').c_str(), std::string(width - filled, '.').c_str(), fraction * 100,
                step + 1, steps, position_mm, force_n);
  const std::size_t len = std::strlen(line);
  std::fprintf(stderr, "\r%s%s", line, std::string(last_width > len ? last_width - len : 0, ' ').c_str());
  last_width = len;
  std::fflush(stderr);
}

// Ctrl-C while `run --wait` waits: the run goes on on the bench; the user is asked (or told) what to do.
volatile std::sig_atomic_t g_interrupted = 0;
void onInterrupt(int) {
  g_interrupted = 1;
}
struct RunInterrupted {};

// Catches SIGINT for its lifetime; the previous handler comes back after.
class InterruptGuard {
 public:
  InterruptGuard() {
    g_interrupted = 0;
    struct sigaction sa {};
    sa.sa_handler = onInterrupt;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    sigaction(SIGINT, &sa, &old_);
  }
  ~InterruptGuard() { sigaction(SIGINT, &old_, nullptr); }
  // While asking: a second Ctrl-C ends the command (the run still goes on).
  void defaultAction() {
    struct sigaction sa {};
    sa.sa_handler = SIG_DFL;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, nullptr);
  }

 private:
  struct sigaction old_ {};
};

nlohmann::json waitForRun(Client& client, std::int64_t id, bool show_progress) {
  std::int64_t after = -1;
  double force = 0, position = 0;
  for (;;) {
    if (g_interrupted) throw RunInterrupted{};
    auto live =
        client.get("/runs/" + std::to_string(id) + "/live?after=" + std::to_string(after) + "&wait_ms=500");
    if (live.value("active", false)) {
      for (const auto& s : live["samples"]) {
        after = s[0];
        position = s[2];
        force = s[3];
      }
      if (show_progress) progressBar(live, force, position);
    }
    std::string state = live.value("state", "");
    if (state != "running" && state != "queued" && state != "") break;
    if (!live.value("active", false)) {
      auto run = client.get("/runs/" + std::to_string(id));
      if (run["state"] != "running" && run["state"] != "queued") break;
    }
  }
  if (show_progress && isatty(STDERR_FILENO)) std::fprintf(stderr, "\n");
  // The live buffer ends before results are stored: wait for the final record.
  for (int i = 0; i < 600; ++i) {
    if (g_interrupted) throw RunInterrupted{};
    auto run = client.get("/runs/" + std::to_string(id));
    if (run["state"] != "running" && run["state"] != "queued") return run;
    usleep(50000);
  }
  return client.get("/runs/" + std::to_string(id));
}

}  // namespace

// Declared in daemon/cli/client.h.
std::optional<nlohmann::json> followRun(Context& ctx, Client& client, std::int64_t id) {
  InterruptGuard guard;
  for (bool aborting = false;;) {
    try {
      return waitForRun(client, id, !ctx.json && !aborting);
    } catch (const RunInterrupted&) {
    } catch (const CliError&) {
      if (!g_interrupted) throw;  // a request cut short by Ctrl-C is the interruption, not a fault
    }
    std::fprintf(stderr, "\n");
    const std::string ids = std::to_string(id);
    bool abort = false;
    if (isatty(STDIN_FILENO)) {
      guard.defaultAction();
      std::fprintf(stderr, "run %s continues on the bench. Abort the run? [y/N] ", ids.c_str());
      std::fflush(stderr);
      std::string answer;
      std::getline(std::cin, answer);
      abort = answer == "y" || answer == "Y" || answer == "yes";
    }
    if (!abort) {
      std::fprintf(stderr, "run %s continues on the bench; abort it with `metabench abort %s`\n", ids.c_str(),
                   ids.c_str());
      if (ctx.json) std::cout << nlohmann::json{{"id", id}, {"detached", true}}.dump() << std::endl;
      ctx.exit_code = 130;  // interrupted (128 + SIGINT)
      return std::nullopt;
    }
    client.post("/runs/" + ids + "/abort", nlohmann::json::object());
    std::fprintf(stderr, "aborting run %s\n", ids.c_str());
    g_interrupted = 0;
    aborting = true;
  }
}

namespace {

// Writes what `write` produces to `path` through PATH.part, renamed when complete (a reader never sees half
// a file), or to stdout when `path` is empty. Throws CliError when the file cannot be written.
template <class F>
void writeOutput(const std::string& path, F&& write) {
  if (path.empty()) {
    write(std::cout);
    std::cout.flush();
    return;
  }
  std::string tmp = path + ".part";
  try {
    std::ofstream f(tmp, std::ios::binary);
    if (!f) throw CliError("cannot write '" + path + "'");
    write(f);
    f.flush();
    if (!f) throw CliError("cannot write '" + path + "'");
  } catch (...) {
    std::remove(tmp.c_str());
    throw;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) throw CliError("cannot write '" + path + "'");
}

// One CSV field of a cycle row: empty for null, 1/0 for a flag, a number as JSON writes it (shortest exact
// form), text quoted when it needs it.
std::string csvField(const nlohmann::json& v) {
  if (v.is_null()) return "";
  if (v.is_boolean()) return v.get<bool>() ? "1" : "0";
  if (!v.is_string()) return v.dump();
  const std::string text = v.get<std::string>();
  if (text.find_first_of(",\"\r\n") == std::string::npos) return text;
  std::string out = "\"";
  for (char ch : text) out += ch == '"' ? std::string("\"\"") : std::string(1, ch);
  return out + "\"";
}

// Pages through GET /runs/{id}/cycles (rows with cycle > after, ascending, until an empty page) and writes
// the table as CSV (header first) or as one JSON document {"run", "columns", "rows"} of the same shape as a
// page. Rows are written as they arrive, so a run of millions of cycles never sits in memory whole.
void exportCycles(Client& client, std::int64_t id, bool csv, std::ostream& out) {
  constexpr std::int64_t kPage = 100000;  // the API's default page
  const std::string path = "/runs/" + std::to_string(id) + "/cycles?limit=" + std::to_string(kPage);
  std::int64_t after = -1;
  std::size_t cycle_column = 0, rows_written = 0;
  for (bool first = true;; first = false) {
    auto page = client.get(path + "&after=" + std::to_string(after), 120);
    if (first) {
      const auto& columns = page.at("columns");
      auto it = std::find(columns.begin(), columns.end(), "cycle");
      if (it == columns.end()) throw CliError("the daemon's cycle table has no 'cycle' column");
      cycle_column = static_cast<std::size_t>(it - columns.begin());
      if (csv) {
        for (std::size_t i = 0; i < columns.size(); ++i)
          out << (i ? "," : "") << columns[i].get<std::string>();
        out << "\n";
      } else {
        out << "{\"run\": " << id << ", \"columns\": " << columns.dump() << ", \"rows\": [";
      }
    }
    const auto& rows = page.at("rows");
    if (rows.empty()) break;
    for (const auto& row : rows) {
      if (csv) {
        for (std::size_t i = 0; i < row.size(); ++i) out << (i ? "," : "") << csvField(row[i]);
        out << "\n";
      } else {
        out << (rows_written ? ",\n" : "\n") << row.dump();
      }
      ++rows_written;
    }
    const std::int64_t last = rows.back().at(cycle_column).get<std::int64_t>();
    if (last <= after) {
      throw CliError("the daemon sent cycle " + std::to_string(last) + " after asking for cycles after " +
                     std::to_string(after));
    }
    after = last;
  }
  if (!csv) out << (rows_written ? "\n" : "") << "]}\n";
}

// Follows the daemon's list pages (at most 1000 rows each): `limit` rows from `offset` (0 = all).
nlohmann::json getPages(Client& client, const std::string& path, std::int64_t limit, std::int64_t offset) {
  constexpr std::int64_t kPage = 1000;  // the API's maximum page size
  nlohmann::json all = nlohmann::json::array();
  for (;;) {
    std::int64_t want = limit > 0 ? std::min(kPage, limit - static_cast<std::int64_t>(all.size())) : kPage;
    if (want <= 0) break;
    auto page = client.get(path + "?limit=" + std::to_string(want) + "&offset=" + std::to_string(offset));
    for (auto& row : page) all.push_back(std::move(row));
    offset += static_cast<std::int64_t>(page.size());
    if (static_cast<std::int64_t>(page.size()) < want) break;
  }
  return all;
}

std::vector<std::int64_t> parseIdList(const std::string& text) {
  std::vector<std::int64_t> out;
  std::stringstream in(text);
  std::string part;
  while (std::getline(in, part, ',')) {
    try {
      auto dash = part.find('-');
      std::size_t used = 0;
      if (dash == std::string::npos) {
        out.push_back(std::stoll(part, &used));
        if (used != part.size() || out.back() <= 0) throw std::invalid_argument(part);
      } else {
        auto whole = [](const std::string& t) {
          std::size_t n = 0;
          auto v = std::stoll(t, &n);
          if (n != t.size()) throw std::invalid_argument(t);
          return v;
        };
        auto a = whole(part.substr(0, dash)), b = whole(part.substr(dash + 1));
        if (a <= 0 || b < a || b - a > 100000) throw std::invalid_argument(part);
        for (auto i = a; i <= b; ++i) out.push_back(i);
      }
    } catch (const std::exception&) {
      throw CliError("bad specimen list '" + text + "' (expected e.g. 1,2,5-9)", 2);
    }
  }
  return out;
}

}  // namespace

void registerDaemonCommands(CLI::App& app, Context& ctx) {
  auto json_flag = [&ctx](CLI::App* cmd) {
    cmd->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  };

  auto* status = app.add_subcommand("status", "the daemon, its bench and devices");
  json_flag(status);
  status->callback([&ctx] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto s = client.get("/status");
      if (ctx.json) {
        std::cout << s.dump(2) << std::endl;
        return;
      }
      std::cout << "bench " << s["bench"].get<std::string>() << " (" << s["time"].get<std::string>()
                << " time" << (s["simulated_bench"].get<bool>() ? ", simulated lab" : "") << ")\n";
      std::cout << "database " << s["database"].get<std::string>() << " (schema " << s["schema_version"]
                << ")\n";
      std::cout << "e-stop "
                << (s["estop"]["latched"].get<bool>() ? "LATCHED: " + s["estop"]["reason"].get<std::string>()
                                                      : "clear")
                << "\n";
      std::cout << "active run " << (s["active_run"].is_null() ? "none" : s["active_run"].dump())
                << ", queued " << s["queued"] << "\n";
      if (s.contains("live") && !s["live"].is_null()) {
        const auto& l = s["live"];
        std::cout << "live: position " << fixed(l["position_mm"].get<double>(), 6) << " mm, force "
                  << fixed(l["force_n"].get<double>(), 4) << " N"
                  << (l["overload"].get<bool>() ? " OVERLOAD" : "")
                  << (l["moving"].get<bool>() ? ", moving" : "") << " (" << fixed(l["age_s"].get<double>(), 2)
                  << " s ago)\n";
      }
      if (s.contains("storage") && !s["storage"]["fault"].is_null()) {
        std::cout << "STORAGE FAULT: " << s["storage"]["fault"].get<std::string>() << " ("
                  << s["storage"]["pending_rows"] << " rows kept in memory)\n";
      }
      printDevices(s["devices"]);
    });
  });

  auto* devices = app.add_subcommand("devices", "the bench's configured devices and their state");
  json_flag(devices);
  devices->callback([&ctx] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto d = client.get("/devices");
      if (ctx.json) {
        std::cout << nlohmann::json{{"devices", d}}.dump(2) << std::endl;
      } else {
        printDevices(d);
      }
    });
  });

  auto* methods = app.add_subcommand("methods", "test methods and their parameters");
  json_flag(methods);
  methods->callback([&ctx] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto m = client.get("/methods");
      if (ctx.json) {
        std::cout << nlohmann::json{{"methods", m}}.dump(2) << std::endl;
        return;
      }
      for (const auto& method : m) {
        std::cout << method["name"].get<std::string>() << ": " << method["summary"].get<std::string>();
        if (method.contains("cell_types") && !method["cell_types"].empty()) {
          std::string types;
          for (const auto& t : method["cell_types"])
            types += (types.empty() ? "" : ", ") + t.get<std::string>();
          std::cout << " (tests " << types << ")";
        }
        std::cout << "\n";
        for (const auto& p : method["params"]) {
          std::cout << "  --set " << std::left << std::setw(22) << p["name"].get<std::string>() << " default "
                    << std::setw(8) << fixed(p["default"].get<double>()) << " "
                    << p["help"].get<std::string>() << "\n";
        }
      }
    });
  });

  // specimen add | list | show | import
  auto* specimen = app.add_subcommand("specimen", "register and list specimens");
  specimen->require_subcommand(1);
  {
    auto* add = specimen->add_subcommand("add", "register one printed specimen");
    auto opts = std::make_shared<std::map<std::string, std::string>>();
    auto sets = std::make_shared<std::vector<std::string>>();
    (*opts)["type"] = "bistable_spring";
    add->add_option("--type", (*opts)["type"], "cell type (" + sim::cellTypeNames() + ")");
    add->add_option("--label", (*opts)["label"], "label (default S-NNNN)");
    add->add_option("--model", (*opts)["model"],
                    "simulator model (bistable_spring: bit-cell, curved-beam; default: the type's first)");
    add->add_option("--material", (*opts)["material"],
                    "material, e.g. PLA (fold_row: a material of `metabench sim fold`, default ninjaflex)");
    add->add_option("--printer", (*opts)["printer"], "printer");
    add->add_option("--batch", (*opts)["batch"], "print batch");
    add->add_option(
        "--mechanism", (*opts)["mechanism"],
        "mechanism: the simulator's JSON file (sim/mechanism/README.md), stored with the specimen");
    add->add_option("--set", *sets,
                    "geometry/material parameter key=value, or key=v1,v2,... for a list parameter such as "
                    "hinge_thickness_mm (one value per cell, left to right); see `metabench sim spring|fold "
                    "--help`");
    json_flag(add);
    add->callback([&ctx, opts, sets] {
      guarded(ctx, [&] {
        nlohmann::json body{{"params", specimenAssignments(*sets)}};
        for (const auto& [k, v] : *opts) {
          if (!v.empty() && k != "mechanism") body[k] = v;
        }
        if (const std::string& file = (*opts)["mechanism"]; !file.empty()) {
          // The file itself goes with the specimen (its text), not its path.
          std::ifstream in(file, std::ios::binary);
          if (!in) throw CliError("cannot open '" + file + "'", 2);
          std::ostringstream text;
          text << in.rdbuf();
          body["design"] = text.str();
        }
        Client client(ctx);
        auto s = client.post("/specimens", body);
        if (ctx.json) {
          std::cout << s.dump(2) << std::endl;
        } else {
          std::cout << "registered specimen " << s["id"] << " " << s["label"].get<std::string>() << " ("
                    << s["type"].get<std::string>() << ", " << s["model"].get<std::string>() << ")\n";
        }
      });
    });

    auto* list = specimen->add_subcommand("list", "specimens in id order (all unless --limit)");
    auto list_limit = std::make_shared<std::int64_t>(0);
    auto list_offset = std::make_shared<std::int64_t>(0);
    auto list_lab = std::make_shared<bool>(false);
    list->add_option("--limit", *list_limit, "at most this many (default: all)")
        ->check(CLI::NonNegativeNumber);
    list->add_option("--offset", *list_offset, "skip this many first")->check(CLI::NonNegativeNumber);
    list->add_flag("--lab", *list_lab, "every bench's specimens from the lab database, with their bench");
    json_flag(list);
    list->callback([&ctx, list_limit, list_offset, list_lab] {
      guarded(ctx, [&] {
        Client client(ctx);
        if (*list_lab) {
          auto all = client.get("/lab/specimens");
          if (ctx.json) {
            std::cout << nlohmann::json{{"specimens", all}}.dump(2) << std::endl;
            return;
          }
          std::cout << std::left << std::setw(8) << "global" << std::setw(14) << "bench" << std::setw(6)
                    << "id" << std::setw(14) << "label" << std::setw(17) << "type" << std::setw(10)
                    << "material"
                    << "batch\n";
          for (const auto& s : all)
            std::cout << std::left << std::setw(8) << s["global_id"].get<std::int64_t>() << std::setw(14)
                      << s["bench"].get<std::string>() << std::setw(6) << s["local_id"].get<std::int64_t>()
                      << std::setw(14) << s["label"].get<std::string>() << std::setw(17)
                      << s["type"].get<std::string>() << std::setw(10) << s["material"].get<std::string>()
                      << s["batch"].get<std::string>() << (s["conflict"].get<bool>() ? "  CONFLICT" : "")
                      << "\n";
          return;
        }
        auto all = getPages(client, "/specimens", *list_limit, *list_offset);
        if (ctx.json) {
          std::cout << nlohmann::json{{"specimens", all}}.dump(2) << std::endl;
          return;
        }
        std::cout << std::left << std::setw(6) << "id" << std::setw(14) << "label" << std::setw(17) << "type"
                  << std::setw(13) << "model" << std::setw(10) << "material" << std::setw(12) << "batch"
                  << "origin\n";
        for (const auto& s : all) {
          const auto& o = s.value("origin", nlohmann::json());
          std::cout << std::left << std::setw(6) << s["id"].get<std::int64_t>() << std::setw(14)
                    << s["label"].get<std::string>() << std::setw(17) << s["type"].get<std::string>()
                    << std::setw(13) << s["model"].get<std::string>() << std::setw(10)
                    << s["material"].get<std::string>() << std::setw(12) << s["batch"].get<std::string>()
                    << (o.is_object() ? o["bench"].get<std::string>() + " #" + o["local_id"].dump() +
                                            " (lab " + o["global_id"].dump() + ")"
                                      : "-")
                    << "\n";
        }
      });
    });

    auto* show = specimen->add_subcommand("show", "one specimen with its parameters");
    auto id = std::make_shared<std::int64_t>(0);
    show->add_option("ID", *id, "specimen id")->required()->check(CLI::PositiveNumber);
    json_flag(show);
    show->callback([&ctx, id] {
      guarded(ctx, [&] {
        Client client(ctx);
        auto s = client.get("/specimens/" + std::to_string(*id));
        if (ctx.json) {
          std::cout << s.dump(2) << std::endl;
          return;
        }
        std::cout << "specimen " << s["id"] << " " << s["label"].get<std::string>() << "  "
                  << s["type"].get<std::string>() << " / " << s["model"].get<std::string>() << "\n";
        if (s.value("origin", nlohmann::json()).is_object())
          std::cout << "  registered on bench '" << s["origin"]["bench"].get<std::string>()
                    << "' as specimen " << s["origin"]["local_id"] << " (lab id " << s["origin"]["global_id"]
                    << ")\n";
        for (const auto& c : s.value("conflicts", nlohmann::json::array()))
          std::cout << "  CONFLICT: bench '" << c["bench"].get<std::string>()
                    << "' registered this label too, as "
                    << "specimen " << c["local_id"] << " (lab id " << c["global_id"] << "); not pulled\n";
        for (const auto& [k, v] : s["params"].items())
          std::cout << "  " << std::left << std::setw(28) << k << v << "\n";
      });
    });

    auto* import =
        specimen->add_subcommand("import", "register specimens from a CSV file, or the thesis sweep");
    auto file = std::make_shared<std::string>();
    auto sweep = std::make_shared<bool>(false);
    auto batch = std::make_shared<std::string>("thesis-sweep");
    import->add_option("FILE", *file,
                       "CSV with a header: label,type,model,material,printer,batch,<param>...");
    import->add_flag(
        "--thesis-sweep", *sweep,
        "the thesis's 75 bit-cell springs: 3 arm angles x 5 bridge lengths x 5 bridge strengths");
    import->add_option("--batch", *batch, "batch name for --thesis-sweep");
    json_flag(import);
    import->callback([&ctx, file, sweep, batch] {
      guarded(ctx, [&] {
        if (file->empty() == !*sweep) throw CliError("give either FILE or --thesis-sweep", 2);
    // One request, one transaction: the daemon checks the whole file and registers all of it or nothing.
    Client client(ctx);
    nlohmann::json answer;
    if (*sweep) {
      nlohmann::json rows = thesisSweepSpecimens(*batch);
      answer = client.post("/specimens/import", {{"specimens", rows}}, 300);
    } else {
      std::ifstream in(*file, std::ios::binary);
      if (!in) throw CliError("cannot open '" + *file + "'", 2);
      std::ostringstream text;
      text << in.rdbuf();
      if (!in && !in.eof()) throw CliError("cannot read '" + *file + "'", 2);
      answer = client.postText("/specimens/import?file=" + urlEncode(*file), text.str(), "text/csv");
    }
    if (ctx.json) {
      std::cout << nlohmann::json{{"specimens", answer["specimens"]}}.dump(2) << std::endl;
      return;
    }
    std::string out;
    for (const auto& s : answer["specimens"])
      out += std::to_string(s["id"].get<std::int64_t>()) + "\t" + s["label"].get<std::string>() + "\n";
    std::cout << out;
    std::cerr << "imported " << answer["imported"] << " specimens\n";
  });
});
}  // namespace metabench::cli
// run METHOD --specimen ID [--set k=v] [--wait]
{
  auto* run = app.add_subcommand("run", "queue a test method on a specimen");
  auto method = std::make_shared<std::string>();
  auto specimen_id = std::make_shared<std::string>();
  auto sets = std::make_shared<std::vector<std::string>>();
  auto wait = std::make_shared<bool>(false);
  auto calibration = std::make_shared<std::string>();
  auto override_cert = std::make_shared<std::string>();
  run->add_option("METHOD", *method, "test method (see `metabench methods`)")->required();
  run->add_option("--specimen", *specimen_id, "specimen id or label")->required();
  run->add_option("--set", *sets, "method parameter key=value");
  run->add_option("--calibration", *calibration,
                  "predict with this calibration id, or `none` for the nominal model (default: the active "
                  "calibration of the specimen's most specific scope)");
  auto* override_option = run->add_option(
      "--override-cert", *override_cert,
      "run although the gauge's calibration certificate has expired or is missing; the reason is "
      "stored with the run");
  run->add_flag("--wait", *wait, "wait for the run to end, with a progress bar");
  json_flag(run);
  run->callback([&ctx, method, specimen_id, sets, wait, calibration, override_cert, override_option] {
    guarded(ctx, [&] {
      Client client(ctx);
      // A number is an id, anything else a label (which the daemon refuses when it is ambiguous in the lab).
      nlohmann::json specimen = *specimen_id;
      if (!specimen_id->empty() && specimen_id->find_first_not_of("0123456789") == std::string::npos) {
        if (specimen_id->size() > 18 || std::stoll(*specimen_id) <= 0)
          throw CliError("--specimen: '" + *specimen_id + "' is not a specimen id (1 or more)", 2);
        specimen = std::stoll(*specimen_id);
      }
      nlohmann::json body{{"method", *method}, {"specimen", specimen}, {"params", assignments(*sets)}};
      if (!calibration->empty()) body["calibration"] = calibrationArgument(*calibration);
      if (override_option->count() > 0) body["override_cert"] = *override_cert;
      auto r = client.post("/runs", body);
      std::int64_t id = r["id"];
      if (*wait) {
        if (!ctx.json) std::cout << "run " << id << " queued" << std::endl;
        auto final_run = followRun(ctx, client, id);
        if (!final_run) return;
        r = std::move(*final_run);
      }
      if (ctx.json) {
        std::cout << r.dump(2) << std::endl;
      } else {
        printRun(r);
      }
      std::string state = r["state"];
      if (*wait && state != "completed") ctx.exit_code = 1;
    });
  });
}

{
  auto* runs = app.add_subcommand("runs", "recent runs, newest first");
  auto limit = std::make_shared<std::int64_t>(20);
  auto offset = std::make_shared<std::int64_t>(0);
  runs->add_option("--limit", *limit, "how many (default 20)")->check(CLI::Range(std::int64_t{1}, INT64_MAX));
  runs->add_option("--offset", *offset, "skip this many newest")->check(CLI::NonNegativeNumber);
  json_flag(runs);
  runs->callback([&ctx, limit, offset] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto all = getPages(client, "/runs", *limit, *offset);
      if (ctx.json) {
        std::cout << nlohmann::json{{"runs", all}}.dump(2) << std::endl;
        return;
      }
      std::cout << std::left << std::setw(6) << "id" << std::setw(10) << "method" << std::setw(14)
                << "specimen" << std::setw(13) << "state" << std::setw(26) << "created" << std::setw(14)
                << "ran on"
                << "error\n";
      for (const auto& r : all) {
        // A run fetched from the lab database names the bench it ran on; "-": this one.
        const auto& origin = r.value("origin_bench", nlohmann::json());
        std::cout << std::left << std::setw(6) << r["id"].get<std::int64_t>() << std::setw(10)
                  << r["method"].get<std::string>() << std::setw(14) << r["label"].get<std::string>()
                  << std::setw(13) << r["state"].get<std::string>() << std::setw(26)
                  << r["created_at"].get<std::string>() << std::setw(14)
                  << (origin.is_string() ? origin.get<std::string>() : std::string("-"))
                  << r["error"].get<std::string>() << "\n";
      }
    });
  });
}

{
  auto* show = app.add_subcommand("show", "one run with its results");
  auto id = std::make_shared<std::int64_t>(0);
  show->add_option("RUN", *id, "run id")->required()->check(CLI::PositiveNumber);
  json_flag(show);
  show->callback([&ctx, id] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto r = client.get("/runs/" + std::to_string(*id));
      if (ctx.json) {
        std::cout << r.dump(2) << std::endl;
      } else {
        printRun(r);
        for (const auto& e : r["events"]) {
          std::cout << "  event " << std::fixed << std::setprecision(3) << e["t_s"].get<double>() << " s  "
                    << e["kind"].get<std::string>() << "  " << e["detail"].get<std::string>() << "\n";
        }
      }
    });
  });
}

{
  auto* exp = app.add_subcommand("export", "raw samples or per-cycle summaries of a run");
  auto id = std::make_shared<std::int64_t>(0);
  auto what = std::make_shared<std::string>("samples");
  auto format = std::make_shared<std::string>("csv");
  auto out = std::make_shared<std::string>();
  exp->add_option("RUN", *id, "run id")->required()->check(CLI::PositiveNumber);
  exp->add_option(
         "--what", *what,
         "samples (default), cycles (a cycling run's per-cycle summaries) or tracks (tracked markers)")
      ->check(CLI::IsMember({"samples", "cycles", "tracks"}));
  exp->add_option("--format", *format, "csv or json")->check(CLI::IsMember({"csv", "json"}));
  exp->add_option("-o,--output", *out, "output file (default stdout)");
  exp->callback([&ctx, id, what, format, out] {
    guarded(ctx, [&] {
      Client client(ctx);
      if (*what == "cycles") {
        writeOutput(*out, [&](std::ostream& f) { exportCycles(client, *id, *format == "csv", f); });
      } else {
        std::string path =
            "/runs/" + std::to_string(*id) + "/" + *what + (*format == "csv" ? "?format=csv" : "");
        std::string body = client.getText(path);
        writeOutput(*out, [&](std::ostream& f) { f << body; });
      }
      if (!out->empty() && !ctx.json) std::cerr << "wrote " << *out << "\n";
    });
  });
}

{
  auto* report = app.add_subcommand("report",
                                    "picture of a run (force over displacement, measured over predicted) or "
                                    "of a calibration (--calibration)");
  auto id = std::make_shared<std::int64_t>(0);
  auto calibration = std::make_shared<std::int64_t>(0);
  auto out = std::make_shared<std::string>();
  report->add_option("RUN", *id, "run id")->check(CLI::PositiveNumber);
  report
      ->add_option("--calibration", *calibration,
                   "calibration id: its runs measured over the prediction before and after it, its "
                   "parameters and errors")
      ->check(CLI::PositiveNumber);
  report->add_option("-o,--output", *out, "FILE.svg or FILE.png")->required();
  json_flag(report);
  report->callback([&ctx, id, calibration, out] {
    guarded(ctx, [&] {
      if ((*id > 0) == (*calibration > 0))
        throw CliError("report: give a RUN or --calibration ID (one of them)", 2);
      std::string lower = *out;
      for (char& ch : lower) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
      auto ends = [&](const std::string& ext) {
        return lower.size() >= ext.size() && lower.compare(lower.size() - ext.size(), ext.size(), ext) == 0;
      };
      if (!ends(".svg") && !ends(".png"))
        throw CliError("report file '" + *out + "' must end in .svg or .png", 2);
      Client client(ctx);
      if (*calibration > 0) {
        nlohmann::json data;
        try {
          data = client.get("/calibrations/" + std::to_string(*calibration) + "/report-data", 300);
        } catch (const CliError& e) {
          if (e.exitCode() == 1) throw CliError(e.what(), 2);  // unknown, or nothing to draw: bad input
          throw;
        }
        writeCalibrationReportFile(data, *out);
      } else {
        auto data = client.get("/runs/" + std::to_string(*id) + "/report-data", 120);
        writeRunReport(data, *out);
      }
      if (ctx.json) {
        nlohmann::json done{{"report", *out}};
        if (*calibration > 0) {
          done["calibration"] = *calibration;
        } else {
          done["run"] = *id;
        }
        std::cout << done.dump() << std::endl;
      } else {
        std::cout << "wrote " << *out << "\n";
      }
    });
  });
}

{
  auto* abort = app.add_subcommand("abort", "abort a queued or running run (the stage stops)");
  auto id = std::make_shared<std::int64_t>(0);
  abort->add_option("RUN", *id, "run id")->required()->check(CLI::PositiveNumber);
  json_flag(abort);
  abort->callback([&ctx, id] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto r = client.post("/runs/" + std::to_string(*id) + "/abort", nlohmann::json::object());
      if (ctx.json) {
        std::cout << r.dump(2) << std::endl;
      } else {
        std::cout << "run " << *id << ": " << r["state"].get<std::string>() << "\n";
      }
    });
  });
}

{
  auto* resume = app.add_subcommand(
      "resume", "continue an interrupted durability run after its last completed cycle (it is queued again)");
  auto id = std::make_shared<std::int64_t>(0);
  auto wait = std::make_shared<bool>(false);
  resume->add_option("RUN", *id, "run id")->required()->check(CLI::PositiveNumber);
  resume->add_flag("--wait", *wait, "wait for the run to end, with its progress line");
  auto override_cert = std::make_shared<std::string>();
  auto* override_option = resume->add_option(
      "--override-cert", *override_cert,
      "resume although the gauge's calibration certificate has expired or is missing since the run was "
      "submitted; the reason is stored with the run");
  json_flag(resume);
  resume->callback([&ctx, id, wait, override_cert, override_option] {
    guarded(ctx, [&] {
      Client client(ctx);
      // Refused (409 not-resumable, with the daemon's reason) or unknown (404): exit 1 with the message.
      nlohmann::json body = nlohmann::json::object();
      if (override_option->count() > 0) body["override_cert"] = *override_cert;
      auto r = client.post("/runs/" + std::to_string(*id) + "/resume", body);
      if (!ctx.json) {
        std::cout << "run " << *id << " " << r["state"].get<std::string>() << " to resume";
        if (r.contains("cycles") && r["cycles"].is_object())
          std::cout << " after cycle " << cyclesDone(r["cycles"]);
        std::cout << std::endl;
      }
      if (*wait) {
        auto final_run = followRun(ctx, client, *id);
        if (!final_run) return;
        r = std::move(*final_run);
      }
      if (ctx.json) {
        std::cout << r.dump(2) << std::endl;
      } else if (*wait) {
        printRun(r);
      }
      if (*wait && r["state"] != "completed") ctx.exit_code = 1;
    });
  });
}

{
  auto* estop = app.add_subcommand("estop", "latch the emergency stop (or --reset it)");
  auto reset = std::make_shared<bool>(false);
  auto reason = std::make_shared<std::string>();
  estop->add_flag("--reset", *reset, "clear the latched emergency stop");
  estop->add_option("--reason", *reason, "why (stored with the stop)");
  json_flag(estop);
  estop->callback([&ctx, reset, reason] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto r = *reset ? client.post("/estop/reset", nlohmann::json::object())
                      : client.post("/estop", {{"reason", *reason}});
      if (ctx.json) {
        std::cout << r.dump(2) << std::endl;
      } else {
        std::cout << (r["latched"].get<bool>() ? "emergency stop LATCHED" : "emergency stop cleared") << "\n";
      }
    });
  });
}

{
  auto* batch = app.add_subcommand("batch", "run a method over a list of specimens and tabulate the results");
  auto method = std::make_shared<std::string>();
  auto list = std::make_shared<std::string>();
  auto sets = std::make_shared<std::vector<std::string>>();
  auto out = std::make_shared<std::string>("batch");
  batch->add_option("METHOD", *method, "test method")->required();
  batch->add_option("--specimens", *list, "ids, e.g. 1-75 or 3,5,9")->required();
  batch->add_option("--set", *sets, "method parameter key=value for every run");
  batch->add_option("-o,--output", *out, "directory for the table and picture");
  json_flag(batch);
  batch->callback([&ctx, method, list, sets, out] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto ids = parseIdList(*list);
      auto params = assignments(*sets);
      // Everything is checked before the first run: the method, and that every specimen exists.
      bool known_method = false;
      for (const auto& m : client.get("/methods")) known_method = known_method || m["name"] == *method;
      if (!known_method) throw CliError("unknown method '" + *method + "' (see `metabench methods`)", 2);
      std::map<std::int64_t, nlohmann::json> specimens;
      std::string missing;
      std::size_t missing_count = 0;
      for (auto sid : ids) {
        try {
          specimens[sid] = client.get("/specimens/" + std::to_string(sid));
        } catch (const CliError& e) {
          if (e.exitCode() >= 3) throw;  // unreachable daemon, no token
          if (++missing_count <= 20) missing += (missing.empty() ? "" : ", ") + std::to_string(sid);
        }
      }
      if (missing_count) {
        throw CliError("no specimen " + missing + (missing_count > 20 ? " (and more)" : "") + " (" +
                           std::to_string(missing_count) + " of " + std::to_string(ids.size()) +
                           " ids); nothing was run",
                       2);
      }
      nlohmann::json entries = nlohmann::json::array();
      int index = 0, failed = 0;
      for (auto sid : ids) {
        ++index;
        const auto& specimen = specimens[sid];
        nlohmann::json run;
        try {
          run = client.post("/runs", {{"method", *method}, {"specimen", sid}, {"params", params}});
          run = waitForRun(client, run["id"], false);
        } catch (const CliError& e) {
          if (e.exitCode() >= 3) throw;  // unreachable daemon, no token
          run = {{"state", "refused"}, {"error", e.what()}, {"results", nlohmann::json::object()}};
        }
        if (run["state"] != "completed") ++failed;
        if (!ctx.json) {
          std::fprintf(stderr, "\r[%d/%zu] specimen %lld %s     ", index, ids.size(),
                       static_cast<long long>(sid), run["state"].get<std::string>().c_str());
        }
        entries.push_back({{"specimen", specimen}, {"run", run}});
      }
      if (!ctx.json) std::fprintf(stderr, "\n");
      auto files = writeBatchReport(*method, entries, *out);
      if (ctx.json) {
        std::cout << nlohmann::json{{"runs", entries.size()}, {"failed", failed}, {"files", files}}.dump(2)
                  << std::endl;
      } else {
        std::cout << entries.size() << " runs, " << failed << " not completed\n";
        for (const auto& f : files) std::cout << "wrote " << f.get<std::string>() << "\n";
      }
      if (failed) ctx.exit_code = 1;
    });
  });
}
}

}  // namespace metabench::cli
