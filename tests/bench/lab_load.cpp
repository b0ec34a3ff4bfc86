// Replication under load into a throwaway PostgreSQL 15 (README "Benchmarks"), three scenarios:
//
//   bench_lab_load rate    [--seconds S] [--rate-hz R] [--push-interval-s P]
//       one bench writing samples (samples = "all") through Storage, paced by the wall clock, with the
//       replicator running; the lag (rows and seconds) sampled every 0.1 s: max, p99, mean.
//   bench_lab_load benches [--benches N] [--minutes M] [--rate-hz R] [--push-interval-s P]
//       N bench databases, each with a writer producing runs, results, events, cycles and samples, and N
//       replicators into one server; at the end every table of every bench is compared with the lab.
//   bench_lab_load outage  [--hours H] [--rate-hz R]
//       the backlog an outage of H hours leaves at R Hz (written as fast as Storage takes it, with the lab
//       server down and the replicator retrying), then the server comes back: time until the lag is zero.
//
// Exits 1 when the lab database does not end up with every bench row exactly once, 2 without a server.
#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <spdlog/spdlog.h>

#include "daemon/lab/lab_schema.h"
#include "daemon/lab/pg.h"
#include "daemon/lab/replicator.h"
#include "daemon/storage.h"
#include "tests/fixtures/lab_database.h"
#include "tests/fixtures/scratch_dir.h"

using namespace metabench;
using Clock = std::chrono::steady_clock;

namespace {

double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string commandLine(int argc, char** argv) {
  std::string s;
  for (int i = 0; i < argc; ++i) s += (i ? " " : "") + std::string(argv[i]);
  return s;
}

double option(int argc, char** argv, const char* name, double fallback) {
  for (int i = 2; i + 1 < argc; ++i)
    if (std::strcmp(argv[i], name) == 0) return std::atof(argv[i + 1]);
  return fallback;
}

std::string uptime() {
  FILE* p = ::popen("uptime", "r");
  char buf[256] = {0};
  if (p) {
    if (!std::fgets(buf, sizeof buf, p)) buf[0] = 0;
    ::pclose(p);
  }
  std::string s = buf;
  while (!s.empty() && s.back() == '\n') s.pop_back();
  return s;
}

// A bench: its database (written only through Storage) and what its writer has produced so far.
class Bench {
 public:
  Bench(const std::filesystem::path& dir, std::string id) : id_(std::move(id)) {
    storage_ = std::make_unique<daemon::Storage>((dir / (id_ + ".db")).string());
    storage_
        ->execute([](sqlite3* db) {
          daemon::exec(
              db,
              "INSERT INTO specimens(id, label, cell_type, model, params, batch, created_at) VALUES(1, "
              "'S-1', 'bistable_spring', 'bit-cell', '{}', 'B1', '2026-01-01T00:00:00.000Z')");
          return nlohmann::json();
        })
        .get();
  }
  const std::string& id() const { return id_; }
  daemon::Storage& storage() { return *storage_; }

  // A new durability-like run, running.
  std::int64_t startRun() {
    const std::int64_t run = ++runs_;
    storage_
        ->execute([run](sqlite3* db) {
          daemon::Statement s(
              db,
              "INSERT INTO runs(id, specimen_id, method, method_params, bench_config, plan, state, "
              "created_at, started_at) VALUES(?, 1, 'durability', '{}', '', '{}', 'running', "
              "'2026-01-01T00:00:00.000Z', '2026-01-01T00:00:01.000Z')");
          s.bind(1, run);
          s.step();
          return nlohmann::json();
        })
        .get();
    seq_ = 0;
    cycle_ = 0;
    return run;
  }
  // Samples up to `upto` (exclusive) of the current run at `rate_hz`, with a cycle every 2 s and an event
  // every 10 cycles, all through Storage's queues.
  void write(std::int64_t upto, double rate_hz) {
    const std::int64_t run = runs_;
    const std::int64_t per_cycle = std::max<std::int64_t>(1, static_cast<std::int64_t>(2 * rate_hz));
    chunk_.clear();
    for (; seq_ < upto; ++seq_) {
      const double t = static_cast<double>(seq_) / rate_hz;
      chunk_.push_back({run, seq_, t, 5 + std::sin(t), 2 * std::sin(t), std::sin(t),
                        static_cast<std::int32_t>(seq_ / per_cycle), daemon::Phase::kCycle});
      if ((seq_ + 1) % per_cycle == 0) {
        storage_->submitSamples(chunk_.data(), chunk_.size());
        chunk_.clear();
        daemon::CycleRecord c;
        c.run_id = run;
        c.cycle = cycle_++;
        c.t_s = t;
        c.charge_force_n = 2.0 + 1e-4 * c.cycle;
        c.trigger_force_n = -1.0;
        c.stroke_mm = 3.0;
        c.energy_in_mj = 4.0;
        c.energy_out_mj = 3.5;
        c.hysteresis_mj = 0.5;
        c.snapped = true;
        c.checkpoint = nlohmann::json{{"cycle", c.cycle}, {"next_seq", seq_ + 1}, {"t_s", t}}.dump();
        storage_->submitCycle(c);
        if (c.cycle % 10 == 0) event(run, t, "checkpoint", "cycle " + std::to_string(c.cycle));
      }
    }
    if (!chunk_.empty()) storage_->submitSamples(chunk_.data(), chunk_.size());
  }
  std::int64_t seq() const { return seq_; }
  void endRun() {
    const std::int64_t run = runs_;
    const std::int64_t n = seq_;
    const std::int32_t cycles = cycle_;
    storage_
        ->execute([run, n, cycles](sqlite3* db) {
          daemon::Statement r(db,
                              "INSERT INTO results(run_id, name, source, value, unit) VALUES(?, 'cycles', "
                              "'measured', ?, 'cycles'), (?, 'charge_force_n', 'measured', 2.0, 'N')");
          r.bind(1, run).bind(2, static_cast<double>(cycles)).bind(3, run);
          r.step();
          daemon::Statement e(db,
                              "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?, 0, 'stop-condition', "
                              "'planned cycles done')");
          e.bind(1, run);
          e.step();
          daemon::Statement u(db,
                              "UPDATE runs SET state='completed', stop_reason='cycles', sample_count=?, "
                              "ended_at='2026-01-01T01:00:00.000Z' WHERE id=?");
          u.bind(1, n).bind(2, run);
          u.step();
          return nlohmann::json();
        })
        .get();
  }

 private:
  void event(std::int64_t run, double t, const char* kind, std::string detail) {
    storage_->execute([run, t, kind, detail](sqlite3* db) {
      daemon::Statement e(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(?, ?, ?, ?)");
      e.bind(1, run).bind(2, t).bind(3, std::string(kind)).bind(4, detail);
      e.step();
      return nlohmann::json();
    });
  }

  std::string id_;
  std::unique_ptr<daemon::Storage> storage_;
  std::int64_t runs_ = 0, seq_ = 0;
  std::int32_t cycle_ = 0;
  std::vector<daemon::SampleRecord> chunk_;
};

// The lag of one bench, measured from outside the replicator: what its writer has produced and the bench
// database holds, against what the lab database holds.
struct Lag {
  std::int64_t rows = 0;
  double seconds = 0;
};

class LagProbe {
 public:
  LagProbe(const std::string& db_path, const std::string& url, std::string bench)
      : bench_(std::move(bench)), pg_({url, "", 5}) {
    if (sqlite3_open_v2(db_path.c_str(), &local_, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK)
      throw std::runtime_error("cannot open " + db_path);
    sqlite3_busy_timeout(local_, 1000);
  }
  ~LagProbe() { sqlite3_close(local_); }

  // `produced`: samples the writer has handed to Storage for run `run`, the first of them at `run_start`,
  // paced at rate_hz (the age of the oldest sample the lab lacks is its production time).
  Lag measure(std::int64_t run, std::int64_t produced, Clock::time_point run_start, double rate_hz) {
    Lag lag;
    auto sc = pg_.query(
        "SELECT coalesce((SELECT last_seq FROM sample_cursors WHERE bench=$1 AND run_local_id=$2), -1)",
        {bench_, std::to_string(run)});
    const std::int64_t in_lab = sc.integer(0, 0) + 1;
    if (produced > in_lab) {
      lag.rows += produced - in_lab;
      const double made_at = static_cast<double>(in_lab) / rate_hz;
      lag.seconds = std::max(0.0, since(run_start) - made_at);
    }
    auto cur = pg_.query(
        "SELECT coalesce((SELECT position FROM replication_cursors WHERE bench=$1 AND "
        "stream='changes'), 0)",
        {bench_});
    sqlite3_stmt* st = nullptr;
    sqlite3_prepare_v2(
        local_,
        "SELECT count(*), coalesce((julianday('now') - min(at)) * 86400.0, 0) FROM lab_changes "
        "WHERE id > ?",
        -1, &st, nullptr);
    sqlite3_bind_int64(st, 1, cur.integer(0, 0));
    if (sqlite3_step(st) == SQLITE_ROW) {
      lag.rows += sqlite3_column_int64(st, 0);
      lag.seconds = std::max(lag.seconds, sqlite3_column_double(st, 1));
    }
    sqlite3_finalize(st);
    return lag;
  }

 private:
  std::string bench_;
  daemon::lab::PgConnection pg_;
  sqlite3* local_ = nullptr;
};

struct LagStats {
  std::vector<double> seconds;
  std::vector<std::int64_t> rows;
  void add(const Lag& l) {
    seconds.push_back(l.seconds);
    rows.push_back(l.rows);
  }
  template <class T>
  static T percentile(std::vector<T> v, double p) {
    if (v.empty()) return T();
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(p * v.size())) - (p > 0 ? 1 : 0))];
  }
  template <class T>
  static double mean(const std::vector<T>& v) {
    double s = 0;
    for (auto x : v) s += static_cast<double>(x);
    return v.empty() ? 0 : s / static_cast<double>(v.size());
  }
  std::string line() const {
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "lag seconds max %.3f p99 %.3f mean %.3f; rows max %lld p99 %lld mean %.0f (%zu probes)",
                  percentile(seconds, 1.0), percentile(seconds, 0.99), mean(seconds),
                  static_cast<long long>(percentile(rows, 1.0)),
                  static_cast<long long>(percentile(rows, 0.99)), mean(rows), seconds.size());
    return buf;
  }
};

// Every table of a bench database against the lab: equal row counts, no key twice. Prints the problems.
bool verify(daemon::lab::PgConnection& pg, const std::string& db_path, const std::string& bench) {
  struct T {
    const char* table;
    const char* key;
  };
  static const T tables[] = {{"specimens", "local_id"},
                             {"runs", "local_id"},
                             {"results", "run_local_id, name, source"},
                             {"events", "local_id"},
                             {"cycles", "run_local_id, cycle"},
                             {"samples", "run_local_id, seq"}};
  sqlite3* db = nullptr;
  sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
  bool ok = true;
  std::string line = bench + ":";
  for (const auto& t : tables) {
    sqlite3_stmt* st = nullptr;
    sqlite3_prepare_v2(db, (std::string("SELECT count(*) FROM ") + t.table).c_str(), -1, &st, nullptr);
    sqlite3_step(st);
    const std::int64_t local = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    auto r = pg.query(
        std::string("SELECT count(*), count(DISTINCT (") + t.key + ")) FROM " + t.table + " WHERE bench = $1",
        {bench});
    const std::int64_t lab = r.integer(0, 0), distinct = r.integer(0, 1);
    line += " " + std::string(t.table) + " " + std::to_string(local);
    if (lab != local || distinct != lab) {
      ok = false;
      std::fprintf(stderr, "%s.%s: bench %lld rows, lab %lld (%lld distinct keys)\n", bench.c_str(), t.table,
                   static_cast<long long>(local), static_cast<long long>(lab),
                   static_cast<long long>(distinct));
    }
  }
  sqlite3_close(db);
  std::printf("  %s %s\n", line.c_str(), ok ? "= lab, no key twice" : "MISMATCH");
  return ok;
}

config::LabConfig labConfig(const std::string& url, double push_interval_s) {
  config::LabConfig lab;
  lab.url = url;
  lab.samples = config::LabConfig::Samples::kAll;
  lab.push_interval_s = push_interval_s;
  return lab;
}

// Scenario a: one bench at rate_hz for `seconds`, wall-clock paced.
int rate(int argc, char** argv, testing::PostgresServer& server, const std::string& url,
         const std::filesystem::path& dir) {
  const double seconds = option(argc, argv, "--seconds", 60);
  const double rate_hz = option(argc, argv, "--rate-hz", 5000);
  const double push_s = option(argc, argv, "--push-interval-s", 1);
  (void)server;
  Bench bench(dir, "bench-a");
  daemon::lab::Replicator replicator({labConfig(url, push_s), "bench-a", "bench a"}, bench.storage());
  LagProbe probe((dir / "bench-a.db").string(), url, "bench-a");
  const std::int64_t run = bench.startRun();
  LagStats stats;
  const auto t0 = Clock::now();
  auto next_probe = t0;
  while (since(t0) < seconds) {
    bench.write(static_cast<std::int64_t>(since(t0) * rate_hz), rate_hz);  // paced: what is due by now
    if (Clock::now() >= next_probe) {
      stats.add(probe.measure(run, bench.seq(), t0, rate_hz));
      next_probe += std::chrono::milliseconds(100);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  const std::int64_t written = bench.seq();
  bench.endRun();
  bench.storage().flush();
  const auto t_end = Clock::now();
  const bool caught_up = replicator.pushNow(120);
  std::printf("%lld samples at %.0f Hz for %.0f s through Storage, replicator push_interval_s %.2f\n",
              static_cast<long long>(written), rate_hz, seconds, push_s);
  std::printf("%s\n", stats.line().c_str());
  std::printf("lag bounded by %.3f s / %lld rows; caught up %.2f s after the writer stopped\n",
              LagStats::percentile(stats.seconds, 1.0),
              static_cast<long long>(LagStats::percentile(stats.rows, 1.0)), since(t_end));
  daemon::lab::PgConnection pg({url, "", 5});
  return caught_up && verify(pg, (dir / "bench-a.db").string(), "bench-a") ? 0 : 1;
}

// Scenario b: N benches at once, each writing runs of run_s seconds.
int benches(int argc, char** argv, testing::PostgresServer& server, const std::string& url,
            const std::filesystem::path& dir) {
  const int n = static_cast<int>(option(argc, argv, "--benches", 20));
  const double minutes = option(argc, argv, "--minutes", 0.5);
  const double rate_hz = option(argc, argv, "--rate-hz", 1000);
  const double push_s = option(argc, argv, "--push-interval-s", 1);
  const double run_s = option(argc, argv, "--run-s", 60);
  (void)server;
  struct Slot {
    std::unique_ptr<Bench> bench;
    std::unique_ptr<daemon::lab::Replicator> replicator;
    LagStats stats;
  };
  std::vector<Slot> slots(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    char id[32];
    std::snprintf(id, sizeof id, "bench-%02d", i + 1);
    slots[i].bench = std::make_unique<Bench>(dir, id);
    slots[i].replicator = std::make_unique<daemon::lab::Replicator>(
        daemon::lab::ReplicatorOptions{labConfig(url, push_s), id, id}, slots[i].bench->storage());
  }
  std::atomic<bool> stop{false};
  std::vector<std::thread> writers;
  for (auto& slot : slots)
    writers.emplace_back([&slot, &stop, rate_hz, run_s, &url] {
      Bench& b = *slot.bench;
      LagProbe probe(b.storage().path(), url, b.id());
      std::int64_t run = b.startRun();
      auto run_start = Clock::now();
      auto next_probe = run_start;
      while (!stop.load()) {
        if (since(run_start) >= run_s) {
          b.write(static_cast<std::int64_t>(run_s * rate_hz), rate_hz);
          b.endRun();
          run = b.startRun();
          run_start = Clock::now();
        }
        b.write(static_cast<std::int64_t>(since(run_start) * rate_hz), rate_hz);
        if (Clock::now() >= next_probe) {
          slot.stats.add(probe.measure(run, b.seq(), run_start, rate_hz));
          next_probe += std::chrono::milliseconds(100);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
      b.endRun();
      b.storage().flush();
    });
  const auto t0 = Clock::now();
  while (since(t0) < minutes * 60) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const std::string load = uptime();
  stop = true;
  for (auto& w : writers) w.join();
  const auto t_end = Clock::now();
  // Every replicator asked at once: the time until the last of them has pushed everything.
  std::atomic<bool> all_caught_up{true};
  std::vector<std::thread> pushes;
  for (auto& slot : slots)
    pushes.emplace_back([&slot, &all_caught_up] {
      if (!slot.replicator->pushNow(300)) all_caught_up = false;
    });
  for (auto& p : pushes) p.join();
  bool ok = all_caught_up.load();
  const double catch_up_s = since(t_end);
  std::printf(
      "%d benches, each %.0f Hz samples (\"all\"), a cycle every 2 s, runs of %.0f s, for %.1f min; "
      "push_interval_s %.2f\nload at the end: %s\n",
      n, rate_hz, run_s, minutes, push_s, load.c_str());
  LagStats all;
  for (auto& slot : slots) {
    std::printf("  %s %s\n", slot.bench->id().c_str(), slot.stats.line().c_str());
    all.seconds.insert(all.seconds.end(), slot.stats.seconds.begin(), slot.stats.seconds.end());
    all.rows.insert(all.rows.end(), slot.stats.rows.begin(), slot.stats.rows.end());
  }
  std::printf(
      "all benches: %s\nlag bounded by %.3f s; every bench caught up %.2f s after the writers stopped\n",
      all.line().c_str(), LagStats::percentile(all.seconds, 1.0), catch_up_s);
  daemon::lab::PgConnection pg({url, "", 5});
  for (auto& slot : slots) ok = verify(pg, slot.bench->storage().path(), slot.bench->id()) && ok;
  for (auto& slot : slots) slot.replicator.reset();
  return ok ? 0 : 1;
}

// Scenario c: the backlog of an outage, then the server back.
int outage(int argc, char** argv, testing::PostgresServer& server, const std::string& url,
           const std::filesystem::path& dir) {
  const double hours = option(argc, argv, "--hours", 1);
  const double rate_hz = option(argc, argv, "--rate-hz", 1000);
  Bench bench(dir, "bench-a");
  server.stop("fast");  // clean: the fixture runs without fsync, a crash could lose the schema
  daemon::lab::Replicator replicator({labConfig(url, 1), "bench-a", "bench a"}, bench.storage());
  // The replicator has found the server unreachable before the backlog builds up.
  for (auto t = Clock::now(); replicator.status()["last_error"].is_null() && since(t) < 30;)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const std::int64_t samples = static_cast<std::int64_t>(hours * 3600 * rate_hz);
  auto t0 = Clock::now();
  bench.startRun();
  for (std::int64_t at = 0; at < samples;) {
    at = std::min(samples, at + 100000);
    bench.write(at, rate_hz);
    bench.storage().flush();  // keeps the queue (memory) small
  }
  bench.endRun();
  bench.storage().flush();
  const double backlog_s = since(t0);
  const auto err = replicator.status()["last_error"];
  std::printf(
      "backlog of a %.2f h outage at %.0f Hz: %lld samples, %lld cycles, their events and results, "
      "written through Storage in %.1f s (%.0fx faster than real time), the lab server down\n"
      "replicator meanwhile: %s\n",
      hours, rate_hz, static_cast<long long>(samples), static_cast<long long>(samples / (2 * rate_hz)),
      backlog_s, hours * 3600 / backlog_s, err.is_string() ? err.get<std::string>().c_str() : "-");
  t0 = Clock::now();
  server.start();
  const bool caught_up = replicator.pushNow(1800);
  const double s = since(t0);
  std::printf(
      "server back: zero lag after %.1f s (%.0f samples/s; includes the replicator's retry pause of at "
      "most 5 s)\n",
      s, samples / s);
  daemon::lab::PgConnection pg({url, "", 5});
  return caught_up && verify(pg, (dir / "bench-a.db").string(), "bench-a") ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "";
  if (mode != "rate" && mode != "benches" && mode != "outage") {
    std::fprintf(stderr, "usage: bench_lab_load rate|benches|outage [options] (see the file's header)\n");
    return 2;
  }
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // progress shows when piped to a file
  spdlog::set_level(spdlog::level::err);
  std::printf("command: %s\nload at the start: %s\n", commandLine(argc, argv).c_str(), uptime().c_str());
  const auto lab_db = testing::startLabDatabase("bench_lab_load", "load");
  if (!lab_db) return 2;
  testing::PostgresServer& pg = lab_db->server();
  const std::string& url = lab_db->url();
  testing::ScratchDir dir("lab-load");
  int rc = 1;
  try {
    if (mode == "rate") rc = rate(argc, argv, pg, url, dir);
    if (mode == "benches") rc = benches(argc, argv, pg, url, dir);
    if (mode == "outage") rc = outage(argc, argv, pg, url, dir);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_lab_load: %s\n", e.what());
    rc = 1;
  }
  if (rc != 0) dir.keep();
  return rc;
}
