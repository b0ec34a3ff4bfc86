// Durability benchmark: a long durability run on the simulated bench in simulated time, through the whole
// service path (worker, executor, safety supervisor, the method's observer, record bus, SQLite writer).
// Reports cycles and samples per wall-clock second, database growth per cycle beyond the raw cycles kept,
// RSS over the run, and the time from a restart to the resumed run's next cycle.
//
// Usage: bench_durability [--cycles N] [--dir DIR]
#include <sqlite3.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>

#include <spdlog/spdlog.h>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/service.h"
#include "tests/fixtures/scratch_dir.h"

using namespace metabench;
using Clock = std::chrono::steady_clock;

namespace {

// 200 samples per cycle, checked and recorded at the same rate; no fatigue, so the run goes the distance.
// The overshoot margin allows the 5 ms between checks at this speed (the bench limit stays 45 N).
const char* kConfig = R"([bench]
time = "simulated"
sample_rate_hz = 250
frame_compliance_mm_per_n = 0.002
[safety]
watchdog_ms = 5000
max_force_n = 45
overshoot_margin_pct = 30
[devices.gauge]
driver = "sim-gauge"
capacity_n = 50
noise_n = 0.003
max_rate_hz = 20000
[devices.stage]
driver = "sim-stage"
max_mm = 50
max_speed_mm_s = 20
accel_mm_s2 = 2000
stop_decel_mm_s2 = 2000
[world]
contact_mm = 5
fatigue_life_cycles = 0
)";

long rssKb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

std::unique_ptr<daemon::Service> startService(const std::string& db) {
  auto bench = std::make_unique<daemon::Bench>(
      config::parseBenchConfig(config::Section::parse(kConfig, "bench")), kConfig);
  return std::make_unique<daemon::Service>(std::move(bench), db, daemon::StorageOptions{});
}

std::int64_t scalar(const std::string& db, const std::string& sql) {
  sqlite3* h;
  sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr);
  sqlite3_stmt* st;
  std::int64_t v = -1;
  if (sqlite3_prepare_v2(h, sql.c_str(), -1, &st, nullptr) == SQLITE_OK) {
    if (sqlite3_step(st) == SQLITE_ROW) v = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
  }
  sqlite3_close(h);
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  std::int64_t cycles = 1000000;
  std::string dir;  // --dir DIR keeps the database there; without, a scratch folder removed at the end
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--cycles")) cycles = std::stoll(argv[i + 1]);
    if (!std::strcmp(argv[i], "--dir")) dir = argv[i + 1];
  }
  metabench::testing::ScratchDir scratch;
  if (dir.empty()) {
    scratch = metabench::testing::ScratchDir("bench-durability");
    dir = scratch.string();
  }
  spdlog::set_level(spdlog::level::warn);
  const std::string db = dir + "/bench_durability.db";
  for (const char* ext : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(db + ext);

  auto service = startService(db);
  auto specimen = service->addSpecimen({{"label", "B1"}, {"type", "bistable_spring"}});
  auto run = service->submitRun(
      {{"method", "durability"},
       {"specimen", specimen["id"]},
       {"params", {{"cycles", cycles}, {"speed_mm_s", 10}, {"sample_rate_hz", 250}, {"max_force_n", 40}}}});
  std::int64_t id = run["id"];
  auto t0 = Clock::now();
  long rss_1000 = -1, rss_max = 0;
  double t_1000 = 0;
  std::int64_t done = -1;
  std::printf("durability: %lld cycles, 250 Hz checked and recorded\n", static_cast<long long>(cycles));
  for (;;) {
    auto live = service->live(id, 1LL << 62, 500);
    std::string state = live.value("state", "");
    if (live.contains("cycle")) done = live["cycle"]["done"];
    long rss = rssKb();
    if (rss_1000 < 0 && done >= 1000) {
      rss_1000 = rss;
      t_1000 = std::chrono::duration<double>(Clock::now() - t0).count();
    }
    if (done >= 1000) rss_max = std::max(rss_max, rss);
    if (state != "running" && state != "queued" && !state.empty()) break;
    if (!live.value("active", true) && state != "running" && state != "queued") break;
  }
  auto final_run = service->waitRun(id, 60);
  double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  std::int64_t samples_checked = 0;
  std::int64_t stored_cycles = scalar(db, "SELECT count(*) FROM cycles WHERE run_id=" + std::to_string(id));
  std::printf(
      "state %s, stop %s, %lld cycles stored\n", final_run["state"].get<std::string>().c_str(),
      final_run["stop_reason"].is_string() ? final_run["stop_reason"].get<std::string>().c_str() : "-",
      static_cast<long long>(stored_cycles));
  // Samples per cycle: from the stored raw cycles (every checked reading is recorded at this rate).
  double per_cycle = static_cast<double>(
      scalar(db, "SELECT count(*) FROM samples WHERE run_id=" + std::to_string(id) + " AND cycle=5"));
  samples_checked = static_cast<std::int64_t>(per_cycle * stored_cycles);
  double rate = (stored_cycles - 1000) / (wall - t_1000);
  std::printf(
      "throughput: %.0f cycles/s, %.0f samples/s (%.0f samples per cycle; cycles 1000..end in %.1f s)\n",
      rate, rate * per_cycle, per_cycle, wall - t_1000);
  std::printf("total: %lld cycles in %.1f s wall\n", static_cast<long long>(stored_cycles), wall);
  std::printf("rss: %ld kB at cycle 1000, at most %ld kB after it\n", rss_1000, rss_max);
  service.reset();
  std::int64_t cycles_bytes = scalar(db, "SELECT sum(pgsize) FROM dbstat WHERE name='cycles'");
  std::int64_t samples_rows = scalar(db, "SELECT count(*) FROM samples");
  std::int64_t samples_bytes = scalar(db, "SELECT sum(pgsize) FROM dbstat WHERE name='samples'");
  std::int64_t file = static_cast<std::int64_t>(std::filesystem::file_size(db));
  std::printf(
      "database: %lld bytes; cycles table %lld bytes = %.1f bytes/cycle; raw samples %lld rows, %lld "
      "bytes; beyond the raw samples %.1f bytes/cycle\n",
      static_cast<long long>(file), static_cast<long long>(cycles_bytes),
      static_cast<double>(cycles_bytes) / stored_cycles, static_cast<long long>(samples_rows),
      static_cast<long long>(samples_bytes), static_cast<double>(file - samples_bytes) / stored_cycles);
  std::printf("samples checked ~ %lld\n", static_cast<long long>(samples_checked));

  // Resume after a kill: the run is marked running again as a killed daemon leaves it, then a new service
  // starts on the database, the run is resumed, and the clock stops when its next cycle is under way.
  {
    sqlite3* h;
    sqlite3_open(db.c_str(), &h);
    std::string sql = "UPDATE runs SET state='running', stop_reason=NULL WHERE id=" + std::to_string(id);
    sqlite3_exec(h, sql.c_str(), nullptr, nullptr, nullptr);
    sqlite3_close(h);
    // The run ended with its cycles done: give it more to do.
    sqlite3_open(db.c_str(), &h);
    sql = "UPDATE runs SET method_params=json_set(method_params, '$.cycles', " +
          std::to_string(stored_cycles + 100) + ") WHERE id=" + std::to_string(id);
    sqlite3_exec(h, sql.c_str(), nullptr, nullptr, nullptr);
    sqlite3_close(h);
  }
  auto r0 = Clock::now();
  auto again = startService(db);
  double started = std::chrono::duration<double>(Clock::now() - r0).count();
  again->resumeRun(id);
  std::int32_t next = static_cast<std::int32_t>(stored_cycles);
  for (;;) {
    auto live = again->live(id, 1LL << 62, 100);
    if (live.contains("cycle") && live["cycle"]["done"].get<std::int32_t>() >= next) break;
    if (std::chrono::duration<double>(Clock::now() - r0).count() > 60) {
      std::printf("resume: next cycle not done within 60 s\n");
      break;
    }
  }
  double resumed = std::chrono::duration<double>(Clock::now() - r0).count();
  std::printf("resume: daemon start (storage, recovery, bench) %.3f s; start to cycle %d completed %.3f s\n",
              started, next, resumed);
  again->abortRun(id);
  again->waitRun(id, 30);
  return 0;
}
