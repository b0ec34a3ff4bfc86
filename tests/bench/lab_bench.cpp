// Replication throughput into a throwaway PostgreSQL 15: build/tests/bench/bench_lab [SAMPLES] (default
// 2,000,000). Fills a bench database with one completed run's samples, then lets the replicator push them
// (samples = "all": COPY in batches of 50,000, each with its cursor in one transaction) and reports samples/s
// from the bench database into the lab database. Exits non-zero when the lab database does not end up with
// every sample exactly once.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>

#include <spdlog/spdlog.h>

#include "daemon/lab/lab_schema.h"
#include "daemon/lab/pg.h"
#include "daemon/lab/replicator.h"
#include "daemon/storage.h"
#include "tests/fixtures/lab_database.h"
#include "tests/fixtures/scratch_dir.h"

using namespace metabench;
using Clock = std::chrono::steady_clock;

int main(int argc, char** argv) {
  const std::int64_t samples = argc > 1 ? std::atoll(argv[1]) : 2000000;
  spdlog::set_level(spdlog::level::warn);
  const auto lab_db = testing::startLabDatabase("bench_lab", "bench");
  if (!lab_db) return 2;
  const std::string& url = lab_db->url();
  testing::ScratchDir dir("lab-bench");  // kept when the benchmark fails
  daemon::Storage storage((dir / "bench.db").string());
  storage
      .execute([](sqlite3* db) {
        daemon::exec(
            db,
            "INSERT INTO specimens(id, label, cell_type, model, params, created_at) VALUES(1, 'S-1', "
            "'bistable_spring', 'bit-cell', '{}', '2026-01-01T00:00:00.000Z');"
            "INSERT INTO runs(id, specimen_id, method, method_params, bench_config, plan, state, "
            "created_at) VALUES(1, 1, 'spring', '{}', '', '{}', 'running', '2026-01-01T00:00:00.000Z')");
        return nlohmann::json();
      })
      .get();
  auto t0 = Clock::now();
  std::vector<daemon::SampleRecord> chunk(5000);
  for (std::int64_t at = 0; at < samples; at += static_cast<std::int64_t>(chunk.size())) {
    std::size_t n = 0;
    for (; n < chunk.size() && at + static_cast<std::int64_t>(n) < samples; ++n) {
      const std::int64_t seq = at + static_cast<std::int64_t>(n);
      chunk[n] = {1,          seq, seq * 2e-4,          5 + seq * 1e-6, 0.01 * (seq % 1000),
                  seq * 1e-6, 0,   daemon::Phase::kPush};
    }
    storage.submitSamples(chunk.data(), n);
  }
  storage.flush();
  storage
      .execute([](sqlite3* db) {
        daemon::exec(db, "UPDATE runs SET state='completed', sample_count=(SELECT count(*) FROM samples)");
        return nlohmann::json();
      })
      .get();
  std::printf("bench database: %lld samples written in %.2f s\n", static_cast<long long>(samples),
              std::chrono::duration<double>(Clock::now() - t0).count());

  config::LabConfig lab;
  lab.url = url;
  lab.samples = config::LabConfig::Samples::kAll;
  lab.push_interval_s = 0.05;
  t0 = Clock::now();
  bool caught_up = false;
  {
    daemon::lab::Replicator replicator({lab, "bench-a", "bench a"}, storage);
    caught_up = replicator.pushNow(600);
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  daemon::lab::PgConnection c({url, "", 5});
  auto r = c.query("SELECT count(*), count(DISTINCT seq), max(seq) FROM samples WHERE bench = 'bench-a'");
  const std::int64_t rows = r.integer(0, 0), distinct = r.integer(0, 1);
  // Every value arrived exactly: the same double operations on the server give the same bits.
  const std::int64_t wrong = c.query(
                                  "SELECT count(*) FROM samples WHERE bench = 'bench-a' AND (t_s <> "
                                  "seq::float8 * 2e-4 OR position_mm <> "
                                  "5 + seq::float8 * 1e-6 OR force_n <> 0.01 * (seq % 1000)::float8 OR "
                                  "deflection_mm <> seq::float8 * "
                                  "1e-6 OR phase <> 2 OR cycle <> 0 OR discarded)")
                                 .integer(0, 0);
  std::printf("lab database: %lld samples in %.2f s = %.0f samples/s (COPY, 50,000 per transaction)\n",
              static_cast<long long>(rows), seconds, rows / seconds);
  if (wrong != 0 || !caught_up || rows != samples || distinct != samples) dir.keep();
  if (wrong != 0) {
    std::fprintf(stderr, "bench_lab: %lld samples differ from what the bench database holds\n",
                 static_cast<long long>(wrong));
    return 1;
  }
  if (!caught_up || rows != samples || distinct != samples) {
    std::fprintf(
        stderr, "bench_lab: expected %lld samples once each, the lab database has %lld (%lld distinct)\n",
        static_cast<long long>(samples), static_cast<long long>(rows), static_cast<long long>(distinct));
    return 1;
  }
  return 0;
}
