// `metabench lab init|migrate|runs|specimen import` (straight to the lab database) and `metabench lab
// status|push|fetch` (through the daemon: its replicator shown and woken, other benches' runs copied in):
// README "Many benches".
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "config/bench_config.h"
#include "config/section.h"
#include "daemon/cli/client.h"
#include "daemon/cli/commands.h"
#include "daemon/lab/lab_schema.h"
#include "daemon/lab/lab_share.h"
#include "daemon/lab/pg.h"
#include "daemon/request_body.h"
#include "daemon/specimen_import.h"

namespace metabench::cli {

namespace {

struct LabTarget {
  std::string config;  // bench config with [lab]
  std::string url;
  std::string password_file;
};

void addTarget(CLI::App* cmd, LabTarget& t) {
  cmd->add_option("--config", t.config, "bench config whose [lab] names the lab database");
  cmd->add_option("--url", t.url, "lab database URL postgresql://USER@HOST:PORT/DB (instead of --config)");
  cmd->add_option("--password-file", t.password_file, "pgpass-format file (default: PGPASSFILE, ~/.pgpass)");
}

std::unique_ptr<daemon::lab::PgConnection> connectTo(const LabTarget& t) {
  daemon::lab::PgConnectOptions o;
  if (!t.url.empty()) {
    try {
      config::checkLabUrl(t.url);
    } catch (const std::invalid_argument& e) {
      throw CliError("--url: " + std::string(e.what()), 2);
    }
    o.url = t.url;
    o.password_file = t.password_file;
  } else if (!t.config.empty()) {
    config::BenchConfig cfg;
    try {
      cfg = config::loadBenchConfig(t.config);
    } catch (const config::ConfigError& e) {
      throw CliError(std::string("config error: ") + e.what(), 2);
    }
    if (!cfg.lab) throw CliError(t.config + " has no [lab] table: it names no lab database", 2);
    o.url = cfg.lab->url;
    o.password_file = t.password_file.empty() ? cfg.lab->password_file : t.password_file;
    o.connect_timeout_s = cfg.lab->connect_timeout_s;
    // As on the bench: a locked table or a stalled server cancels the statement instead of hanging.
    o.statement_timeout_s = cfg.lab->statement_timeout_s;
  } else {
    throw CliError("name the lab database: --config BENCH.toml (its [lab] url) or --url URL", 2);
  }
  try {
    return std::make_unique<daemon::lab::PgConnection>(o);
  } catch (const daemon::lab::PgError& e) {
    throw CliError(e.what(), 3);
  }
}

// A lab-side failure as the user's error.
template <class F>
void labGuarded(Context& ctx, F&& body) {
  guarded(ctx, [&] {
    try {
      body();
    } catch (const daemon::lab::LabSchemaError& e) {
      throw CliError(e.what(), 1);
    } catch (const daemon::lab::LabRefused& e) {
      throw CliError(e.what(), 1);
    } catch (const daemon::lab::PgError& e) {
      throw CliError(e.what(), e.connectionLost() ? 3 : 1);
    }
  });
}

std::string text(const nlohmann::json& v) {
  if (v.is_null()) return "-";
  if (v.is_string()) return v.get<std::string>();
  return v.dump();
}

std::string seconds(const nlohmann::json& v) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(1) << (v.is_number() ? v.get<double>() : 0.0) << " s";
  return s.str();
}

// `lab conflicts`: this bench's recorded label conflicts and the lab view of every label more than one bench
// has.
void registerLabConflictsCommand(CLI::App* lab, Context& ctx) {
  auto* cmd = lab->add_subcommand("conflicts", "labels registered on more than one bench, here and lab-wide");
  cmd->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  cmd->callback([&ctx] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto s = client.get("/lab/conflicts");
      if (ctx.json) {
        std::cout << s.dump(2) << std::endl;
        return;
      }
      if (!s.value("configured", false)) {
        std::cout << "no [lab] in the bench config: this bench shares no specimens\n";
        return;
      }
      const auto& mine = s["conflicts"];
      for (const auto& c : mine)
        std::cout << "CONFLICT label '" << c["label"].get<std::string>() << "': specimen " << c["specimen"]
                  << " here (of bench '" << c["specimen_bench"].get<std::string>() << "'), specimen "
                  << c["other_local_id"] << " of bench '" << c["other_bench"].get<std::string>()
                  << "' (lab id " << c["other_global_id"] << ", not pulled) since "
                  << c["detected_at"].get<std::string>() << "\n";
      std::cout << mine.size() << " conflicts on this bench";
      if (mine.size() > 0)
        std::cout << "; `metabench specimen relabel ID NEW_LABEL` on the bench that owns one";
      std::cout << "\n";
      if (!s["lab"].value("reachable", false)) {
        std::cout << "lab database unreachable: " << text(s["lab"]["error"]) << "\n";
        return;
      }
      for (const auto& l : s["lab"]["labels"]) {
        std::string where;
        for (std::size_t i = 0; i < l["benches"].size(); ++i)
          where += (i ? ", " : "") + std::string("bench '") + l["benches"][i].get<std::string>() +
                   "' specimen " + l["local_ids"][i].dump() + " (lab id " + l["global_ids"][i].dump() + ")";
        std::cout << "lab: label '" << l["label"].get<std::string>() << "': " << where << "\n";
      }
      std::cout << s["lab"]["labels"].size() << " labels on more than one bench in the lab database\n";
    });
  });
}

}  // namespace

void registerLabCommands(CLI::App& app, Context& ctx) {
  auto* lab = app.add_subcommand("lab", "the lab database (PostgreSQL) that every bench replicates to");
  lab->require_subcommand(1);

  for (bool init : {true, false}) {
    auto target = std::make_shared<LabTarget>();
    auto* cmd = lab->add_subcommand(init ? "init" : "migrate",
                                    init ? "create the lab schema in an empty database"
                                         : "bring the lab schema up to this metabench's version");
    addTarget(cmd, *target);
    cmd->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    cmd->callback([&ctx, target, init] {
      labGuarded(ctx, [&] {
        auto c = connectTo(*target);
        auto r = init ? daemon::lab::initLabSchema(*c) : daemon::lab::migrateLabSchema(*c);
        if (ctx.json) {
          std::cout << nlohmann::json{{"from_version", r.from_version}, {"to_version", r.to_version}}.dump()
                    << std::endl;
        } else if (r.from_version == r.to_version) {
          std::cout << "lab schema already at version " << r.to_version << " in " << c->describe() << "\n";
        } else if (r.from_version == 0) {
          std::cout << "lab schema version " << r.to_version << " created in " << c->describe() << "\n";
        } else {
          std::cout << "lab schema migrated from version " << r.from_version << " to " << r.to_version
                    << " in " << c->describe() << "\n";
        }
      });
    });
  }

  {
    auto target = std::make_shared<LabTarget>();
    auto batch = std::make_shared<std::string>();
    auto bench = std::make_shared<std::string>();
    auto limit = std::make_shared<int>(1000);
    auto* cmd = lab->add_subcommand("runs", "every bench's runs, newest first");
    addTarget(cmd, *target);
    cmd->add_option("--batch", *batch, "only specimens of this print batch");
    cmd->add_option("--bench", *bench, "only this bench ([bench] id)");
    cmd->add_option("--limit", *limit, "at most this many runs")->check(CLI::Range(1, 1000000));
    cmd->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    cmd->callback([&ctx, target, batch, bench, limit] {
      labGuarded(ctx, [&] {
        auto c = connectTo(*target);
        daemon::lab::checkLabSchema(*c);
        auto r = c->query(
            "SELECT global_id, bench, local_id, label, batch, cell_type, method, state, stop_reason, "
            "to_char(created_at AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"'), "
            "to_char(ended_at AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"'), sample_count "
            "FROM lab_runs WHERE ($1::text IS NULL OR batch = $1) AND ($2::text IS NULL OR bench = $2) "
            "ORDER BY created_at DESC, global_id DESC LIMIT $3",
            {batch->empty() ? daemon::lab::PgParam() : *batch,
             bench->empty() ? daemon::lab::PgParam() : *bench, std::to_string(*limit)});
        nlohmann::json rows = nlohmann::json::array();
        for (int i = 0; i < r.rows(); ++i) {
          auto opt = [&](int col) {
            return r.isNull(i, col) ? nlohmann::json() : nlohmann::json(r.text(i, col));
          };
          rows.push_back({{"global_id", r.integer(i, 0)},
                          {"bench", r.text(i, 1)},
                          {"run", r.integer(i, 2)},
                          {"specimen", opt(3)},
                          {"batch", opt(4)},
                          {"cell_type", opt(5)},
                          {"method", r.text(i, 6)},
                          {"state", r.text(i, 7)},
                          {"stop_reason", opt(8)},
                          {"created_at", opt(9)},
                          {"ended_at", opt(10)},
                          {"sample_count", r.integer(i, 11)}});
        }
        if (ctx.json) {
          std::cout << rows.dump(2) << std::endl;
          return;
        }
        std::cout << std::left << std::setw(8) << "global" << std::setw(14) << "bench" << std::setw(6)
                  << "run" << std::setw(16) << "specimen" << std::setw(10) << "batch" << std::setw(12)
                  << "method" << std::setw(12) << "state"
                  << "ended\n";
        for (const auto& row : rows)
          std::cout << std::left << std::setw(8) << row["global_id"].get<std::int64_t>() << std::setw(14)
                    << text(row["bench"]) << std::setw(6) << row["run"].get<std::int64_t>() << std::setw(16)
                    << text(row["specimen"]) << std::setw(10) << text(row["batch"]) << std::setw(12)
                    << text(row["method"]) << std::setw(12) << text(row["state"]) << text(row["ended_at"])
                    << "\n";
        std::cout << rows.size() << " runs\n";
      });
    });
  }

  {
    auto target = std::make_shared<LabTarget>();
    auto file = std::make_shared<std::string>();
    auto* specimen = lab->add_subcommand("specimen", "specimens registered lab-wide, without a bench");
    specimen->require_subcommand(1);
    auto* cmd = specimen->add_subcommand(
        "import",
        "register specimens lab-wide from a CSV file (as `specimen import`); every bench pulls them");
    cmd->add_option("FILE", *file, "CSV with a header: label,type,model,material,printer,batch,<param>...")
        ->required();
    addTarget(cmd, *target);
    cmd->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    cmd->callback([&ctx, target, file] {
      labGuarded(ctx, [&] {
        std::ifstream in(*file, std::ios::binary);
        if (!in) throw CliError("cannot open '" + *file + "'", 2);
        std::ostringstream text;
        text << in.rdbuf();
        std::vector<daemon::SpecimenFields> rows;
        try {
          rows = daemon::parseSpecimenCsv(text.str(), *file);
        } catch (const daemon::ApiError& e) {
          throw CliError(e.what(), 2);
        }
        if (rows.empty()) throw CliError(*file + ": no specimens", 2);
        auto c = connectTo(*target);
        auto added = daemon::lab::importLabSpecimens(*c, rows);
        if (ctx.json) {
          std::cout << nlohmann::json{{"specimens", added}}.dump(2) << std::endl;
          return;
        }
        for (const auto& s : added)
          std::cout << "registered " << s["label"].get<std::string>() << " lab-wide (lab id "
                    << s["global_id"] << ")\n";
        std::cout << added.size() << " specimens registered in " << c->describe() << "\n";
      });
    });
  }

  auto* status = lab->add_subcommand("status", "the daemon's replication: connection, lag, last error");
  status->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  status->callback([&ctx] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto s = client.get("/lab/status");
      if (ctx.json) {
        std::cout << s.dump(2) << std::endl;
        return;
      }
      if (!s.value("configured", false)) {
        std::cout << "no [lab] in the bench config: this bench does not replicate\n";
        return;
      }
      std::cout << "bench " << text(s["bench"]) << " -> " << text(s["url"]) << "\n";
      std::cout << "connection " << (s["connected"].get<bool>() ? "up" : "down");
      if (s.contains("server_version"))
        std::cout << " (PostgreSQL " << s["server_version"].get<int>() / 10000 << ", lab schema "
                  << text(s["lab_schema_version"]) << ")";
      std::cout << "\nsamples " << text(s["samples"]) << ", last push " << text(s["last_push_at"]) << "\n";
      std::cout << "last error " << text(s["last_error"]);
      if (!s["last_error_at"].is_null()) std::cout << " (at " << text(s["last_error_at"]) << ")";
      std::cout << "\n";
      const auto& conflicts = s.value("conflicts", nlohmann::json::array());
      for (const auto& c : conflicts)
        std::cout << "CONFLICT label '" << c["label"].get<std::string>() << "': specimen " << c["specimen"]
                  << " here, specimen " << c["other_local_id"] << " of bench '"
                  << c["other_bench"].get<std::string>() << "' (lab id " << c["other_global_id"]
                  << ", not pulled)\n";
      if (s.contains("pulled"))
        std::cout << "pulled " << s["pulled"].value("specimens", nlohmann::json(0)).dump() << " specimens, "
                  << s["pulled"].value("calibrations", nlohmann::json(0)).dump() << " calibration states; "
                  << conflicts.size() << " conflicts\n";
      const auto& lag = s["lag"];
      if (lag.is_null()) {
        std::cout << "lag not measured yet\n";
        return;
      }
      std::cout << "lag " << lag["rows"] << " rows, " << seconds(lag["seconds"]) << "; samples "
                << lag["samples"]["rows"] << " rows, " << seconds(lag["samples"]["seconds"])
                << " of run time\n";
      std::cout << std::left << std::setw(14) << "table" << std::setw(10) << "pushed" << std::setw(10)
                << "lag"
                << "oldest\n";
      for (const char* t : {"specimens", "runs", "results", "events", "cycles", "calibrations", "samples"}) {
        const auto pushed = s["pushed"].value(t, nlohmann::json(0));
        nlohmann::json rows = 0, secs = 0;
        if (std::string(t) == "samples") {
          rows = lag["samples"]["rows"];
        } else if (lag["tables"].contains(t)) {
          rows = lag["tables"][t]["rows"];
          secs = lag["tables"][t]["seconds"];
        }
        std::cout << std::left << std::setw(14) << t << std::setw(10) << pushed.dump() << std::setw(10)
                  << rows.dump() << seconds(secs) << "\n";
      }
    });
  });

  {
    auto ids = std::make_shared<std::vector<std::int64_t>>();
    auto specimen = std::make_shared<std::string>();
    auto batch = std::make_shared<std::string>();
    auto wait = std::make_shared<double>(300);
    auto* fetch = lab->add_subcommand(
        "fetch",
        "copy other benches' completed runs with their samples from the lab database into this bench's");
    fetch->add_option("RUN", *ids, "lab-wide run ids (`lab runs` lists them)")->check(CLI::PositiveNumber);
    fetch->add_option("--specimen", *specimen, "every completed run of this specimen label on other benches");
    fetch->add_option("--batch", *batch, "every completed run of this print batch on other benches");
    fetch
        ->add_option("--timeout", *wait,
                     "give up waiting for the daemon after this many seconds (default 300)")
        ->check(CLI::Range(1.0, 3600.0));
    fetch->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
    fetch->callback([&ctx, ids, specimen, batch, wait] {
      guarded(ctx, [&] {
        const int given = !ids->empty() + !specimen->empty() + !batch->empty();
        if (given != 1)
          throw CliError("name the runs: lab-wide RUN ids, or --specimen LABEL, or --batch B", 2);
        nlohmann::json body;
        if (!ids->empty()) body["runs"] = *ids;
        if (!specimen->empty()) body["specimen"] = *specimen;
        if (!batch->empty()) body["batch"] = *batch;
        Client client(ctx);
        auto r = client.post("/lab/fetch", body, *wait);
        if (ctx.json) {
          std::cout << r.dump(2) << std::endl;
          return;
        }
        for (const auto& f : r["fetched"])
          std::cout << "fetched run " << f["global_id"] << " (bench '" << f["bench"].get<std::string>()
                    << "' run " << f["local_id"] << ") as run " << f["run"] << " of specimen "
                    << f["specimen"] << ", " << f["samples"] << " samples\n";
        for (const auto& f : r["already"])
          std::cout << "run " << f["global_id"] << " (bench '" << f["bench"].get<std::string>() << "' run "
                    << f["local_id"] << ") is here already as run " << f["run"] << "\n";
        std::cout << r["fetched"].size() << " runs fetched, " << r["already"].size() << " here already\n";
      });
    });
  }
  registerLabConflictsCommand(lab, ctx);

  auto timeout = std::make_shared<double>(60);
  auto* push = lab->add_subcommand("push", "push now and wait until the lab database holds everything");
  push->add_option("--timeout", *timeout, "give up after this many seconds (default 60)")
      ->check(CLI::Range(0.1, 3600.0));
  push->add_flag("--json", ctx.json, "machine-readable JSON on stdout");
  push->callback([&ctx, timeout] {
    guarded(ctx, [&] {
      Client client(ctx);
      auto s = client.post("/lab/push", {{"timeout_s", *timeout}}, *timeout + 10);
      if (ctx.json) std::cout << s.dump(2) << std::endl;
      if (!s.value("caught_up", false))
        throw CliError("the lab database is not caught up after " + std::to_string(*timeout) +
                           " s; last error: " + text(s["last_error"]),
                       1);
      if (!ctx.json) std::cout << "lab database up to date (last push " << text(s["last_push_at"]) << ")\n";
    });
  });
}

}  // namespace metabench::cli
