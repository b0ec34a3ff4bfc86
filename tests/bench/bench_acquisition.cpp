// Acquisition-path benchmark: sampler -> safety supervisor -> record bus -> SQLite writer on the simulated
// bench, against a raw batched SQLite insert of the same rows; stop latency on force-limit trips; RSS over a
// long run.
//
// Usage: bench_acquisition [--rate HZ] [--minutes M] [--memory-samples N] [--trips N] [--dir DIR]
// Prints one line per figure. Runs in simulated time: the figures are wall-clock costs of the real code.
#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/executor.h"
#include "daemon/service.h"
#include "daemon/storage.h"
#include "tests/fixtures/linear_specimen.h"
#include "tests/fixtures/scratch_dir.h"

#include <spdlog/spdlog.h>

using namespace metabench;
using Clock = std::chrono::steady_clock;

namespace {

using metabench::testing::LinearSpecimen;

std::string benchConfig(double rate_hz) {
  return "[bench]\ntime = \"simulated\"\nsample_rate_hz = " + std::to_string(rate_hz) +
         "\n[safety]\nwatchdog_ms = 5000\n[devices.gauge]\ndriver = \"sim-gauge\"\ncapacity_n = 50\n"
         "max_rate_hz = 100000\n[devices.stage]\ndriver = \"sim-stage\"\nmax_mm = 100\n[world]\n"
         "frame_compliance_mm_per_n = 0.002\ncontact_mm = 5\n";
}

long rssKb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

std::int64_t count(sqlite3* db, const char* sql) {
  sqlite3_stmt* st;
  sqlite3_prepare_v2(db, sql, -1, &st, nullptr);
  sqlite3_step(st);
  std::int64_t v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  return v;
}

// A slow move across a soft specimen that lasts `seconds` of simulated time.
daemon::Plan longPlan(double seconds, double rate_hz) {
  daemon::Plan plan;
  plan.sample_rate_hz = rate_hz;
  plan.limits = {45, 0, 99, 20};
  double speed = 30.0 / seconds;
  plan.steps = {daemon::moveStep(daemon::Phase::kPush, 36.0, false, speed, "slow push")};
  return plan;
}

struct PathResult {
  double wall_s;
  std::int64_t samples;
  std::int64_t stored;
  bool contiguous;
};

PathResult acquisitionPath(const std::string& db_path, double rate_hz, double seconds) {
  std::filesystem::remove(db_path);
  std::string text = benchConfig(rate_hz);
  auto bench =
      std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "bench")), text);
  bench->world()->mount(std::make_shared<LinearSpecimen>(1.0), 5.0);
  daemon::Storage storage(db_path, {.synchronous_full = true, .inject_fault = nullptr});
  storage
      .execute([](sqlite3* db) {
        daemon::exec(db,
                     "INSERT INTO specimens(id,label,cell_type,model,params,created_at) "
                     "VALUES(1,'B','bistable_spring','bit-cell','{}','now')");
        daemon::exec(
            db,
            "INSERT INTO runs(id,specimen_id,method,method_params,bench_config,plan,state,created_at) "
            "VALUES(1,1,'bench','{}','','{}','running','now')");
        return nlohmann::json();
      })
      .get();
  daemon::RecordBus bus;
  daemon::StorageSubscriber sub(storage);
  bus.subscribe(&sub);
  daemon::Executor ex(*bench, bus);
  std::atomic<bool> abort{false};
  auto t0 = Clock::now();
  auto r = ex.execute(1, longPlan(seconds, rate_hz), abort);
  storage.flush();
  double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  if (r.outcome != daemon::Outcome::kCompleted)
    std::fprintf(stderr, "run did not complete: %s\n", r.error.c_str());
  PathResult out{wall, r.samples, 0, false};
  storage.read([&](sqlite3* db) {
    out.stored = count(db, "SELECT count(*) FROM samples WHERE run_id=1");
    out.contiguous = count(db, "SELECT max(seq) + 1 FROM samples WHERE run_id=1") == out.stored;
    return 0;
  });
  return out;
}

double rawInsert(const std::string& db_path, std::int64_t rows, std::size_t batch) {
  std::filesystem::remove(db_path);
  sqlite3* db;
  sqlite3_open(db_path.c_str(), &db);
  sqlite3_exec(db, "PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL;", nullptr, nullptr, nullptr);
  sqlite3_exec(
      db,
      "CREATE TABLE samples(run_id INTEGER NOT NULL, seq INTEGER NOT NULL, t_s REAL NOT NULL, position_mm "
      "REAL NOT NULL, force_n REAL NOT NULL, deflection_mm REAL NOT NULL, cycle INTEGER NOT NULL DEFAULT 0, "
      "phase INTEGER NOT NULL, PRIMARY KEY(run_id, seq)) WITHOUT ROWID",
      nullptr, nullptr, nullptr);
  sqlite3_stmt* ins;
  sqlite3_prepare_v2(db, "INSERT INTO samples VALUES(?,?,?,?,?,?,?,?)", -1, &ins, nullptr);
  auto t0 = Clock::now();
  for (std::int64_t i = 0; i < rows;) {
    sqlite3_exec(db, "BEGIN", nullptr, nullptr, nullptr);
    for (std::size_t j = 0; j < batch && i < rows; ++j, ++i) {
      sqlite3_bind_int64(ins, 1, 1);
      sqlite3_bind_int64(ins, 2, i);
      sqlite3_bind_double(ins, 3, i * 2e-4);
      sqlite3_bind_double(ins, 4, 5.0 + i * 1e-5);
      sqlite3_bind_double(ins, 5, 0.123 + i * 1e-7);
      sqlite3_bind_double(ins, 6, i * 1e-5);
      sqlite3_bind_int64(ins, 7, 0);
      sqlite3_bind_int64(ins, 8, 2);
      sqlite3_step(ins);
      sqlite3_reset(ins);
    }
    sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
  }
  double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  sqlite3_finalize(ins);
  sqlite3_close(db);
  return wall;
}

void stopLatency(int trips) {
  std::string text = benchConfig(5000);
  auto bench =
      std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "bench")), text);
  daemon::RecordBus bus;
  daemon::Executor ex(*bench, bus);
  std::vector<double> latency;
  std::atomic<bool> abort{false};
  for (int i = 0; i < trips; ++i) {
    bench->world()->setPosition(0);
    bench->world()->mount(std::make_shared<LinearSpecimen>(4.0), 5.0);
    daemon::Plan plan;
    plan.sample_rate_hz = 5000;
    plan.limits = {10, 0, 99, 20};  // 4 N/mm: trips 2.5 mm past contact
    plan.steps = {daemon::moveStep(daemon::Phase::kPush, 9.0, false, 10, "push into limit", false)};
    auto r = ex.execute(i + 1, plan, abort);
    if (!r.trip || r.trip->kind != "force-limit") {
      std::fprintf(stderr, "trial %d did not trip the force limit: %s\n", i, r.error.c_str());
      continue;
    }
    latency.push_back(r.trip->latency_s);
    bench->safety().resetEstop();
  }
  std::sort(latency.begin(), latency.end());
  auto at = [&](double q) {
    return latency[std::min(latency.size() - 1, static_cast<std::size_t>(q * latency.size()))];
  };
  std::printf(
      "stop latency (read over limit -> stage stop issued): trips=%zu p50=%.1f us p99=%.1f us max=%.1f us\n",
      latency.size(), at(0.5) * 1e6, at(0.99) * 1e6, latency.back() * 1e6);
}

}  // namespace

int main(int argc, char** argv) {
  spdlog::set_level(spdlog::level::err);  // every trip of the latency run logs a warning
  double rate = 5000, minutes = 10;
  std::int64_t memory_samples = 10000000;
  int trips = 2000;
  std::string dir;  // --dir DIR keeps the databases there; without, a scratch folder removed at the end
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--rate"))
      rate = std::stod(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--minutes"))
      minutes = std::stod(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--memory-samples"))
      memory_samples = std::stoll(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--trips"))
      trips = std::stoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--dir"))
      dir = argv[i + 1];
  }
  metabench::testing::ScratchDir scratch;
  if (dir.empty()) {
    scratch = metabench::testing::ScratchDir("bench-acquisition");
    dir = scratch.string();
  }
  std::filesystem::create_directories(dir);

  auto path = acquisitionPath(dir + "/path.db", rate, minutes * 60);
  double sim_s = minutes * 60;
  std::printf(
      "acquisition path: %.0f Hz for %.1f simulated min: %lld samples, %lld stored, %s, wall %.2f s "
      "(%.0f samples/s = %.1fx real time)\n",
      rate, minutes, static_cast<long long>(path.samples), static_cast<long long>(path.stored),
      path.contiguous && path.stored == path.samples ? "no gaps, 0 dropped" : "GAPS OR DROPS", path.wall_s,
      path.samples / path.wall_s, sim_s / path.wall_s);
  double raw = rawInsert(dir + "/raw.db", path.samples, 5000);
  std::printf("raw batched SQLite insert of %lld rows (5000 per transaction): wall %.2f s (%.0f rows/s)\n",
              static_cast<long long>(path.samples), raw, path.samples / raw);
  std::printf(
      "storage ingest vs raw insert: %.0f %% (the path includes sampling, the simulated devices and "
      "the safety checks)\n",
      100.0 * raw / path.wall_s);

  stopLatency(trips);

  long before = rssKb();
  double seconds = static_cast<double>(memory_samples) / 20000.0;
  auto big = acquisitionPath(dir + "/memory.db", 20000, seconds);
  long after = rssKb();
  std::printf(
      "memory: %lld samples (20 kHz, %.0f simulated s): RSS before %ld kB, after %ld kB; stored %lld, %s\n",
      static_cast<long long>(big.samples), seconds, before, after, static_cast<long long>(big.stored),
      big.contiguous && big.stored == big.samples ? "no gaps" : "GAPS OR DROPS");
  std::filesystem::remove(dir + "/memory.db");
  return 0;
}
