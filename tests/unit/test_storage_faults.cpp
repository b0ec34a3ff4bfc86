// Storage never loses silently: a failed commit is retried, a persistent failure faults storage (and a run
// stops), every unwritten row is kept and written once storage works again, and only committed rows count.
#include <gtest/gtest.h>

#include <sqlite3.h>

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <thread>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/executor.h"
#include "daemon/service.h"
#include "daemon/storage.h"
#include "tests/fixtures/linear_specimen.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using namespace metabench::daemon;

namespace {

std::string tempDb(const char* name) {
  static const metabench::testing::TestDir dir("faults");
  auto path = dir / name;
  for (const char* suffix : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(path.string() + suffix);
  return path.string();
}

std::int64_t scalar(Storage& s, const char* sql) {
  return s.read([sql](sqlite3* db) {
    Statement q(db, sql);
    q.step();
    return q.integer(0);
  });
}

void addRun(Storage& s) {
  s.execute([](sqlite3* db) {
     exec(db,
          "INSERT OR IGNORE INTO specimens(id, label, cell_type, model, params, created_at) VALUES(1, 'S-1', "
          "'bistable_spring', 'bit-cell', '{}', 'now')");
     exec(db,
          "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, created_at) "
          "VALUES(1, 'spring', '{}', '', '{}', 'running', 'now')");
     return nlohmann::json();
   }).get();
}

std::vector<SampleRecord> rows(std::int64_t from, std::int64_t n) {
  std::vector<SampleRecord> out;
  for (std::int64_t i = from; i < from + n; ++i)
    out.push_back({1, i, i * 1e-3, 0.0, 1.0, 0, 0, Phase::kPush});
  return out;
}

template <class P>
bool eventually(P p, double timeout_s = 10) {
  auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < end) {
    if (p()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return p();
}

StorageOptions fastRetry() {
  StorageOptions o;
  o.synchronous_full = false;
  o.flush_interval_s = 0.01;
  o.retry_pauses_s = {0.01, 0.02};
  o.retry_interval_s = 0.05;
  o.busy_timeout_ms = 20;
  return o;
}

}  // namespace

TEST(StorageFaults, AFailedCommitIsRetriedAndNothingIsLost) {
  auto path = tempDb("retry.db");
  std::atomic<int> failures{0};
  auto o = fastRetry();
  o.inject_fault = [&] { return failures.load() > 0 && failures-- > 0; };
  Storage s(path, o);
  addRun(s);
  failures = 2;  // fewer than the retries: no fault is declared
  auto batch = rows(0, 1000);
  s.submitSamples(batch.data(), batch.size());
  s.flush();
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM samples"), 1000);
  auto st = s.stats();
  EXPECT_EQ(st.samples_written, 1000u);
  EXPECT_GE(st.failed_commits, 1u);
  EXPECT_FALSE(s.faulted());
}

TEST(StorageFaults, APersistentFailureFaultsKeepsEveryRowAndWritesThemWhenItWorksAgain) {
  auto path = tempDb("persist.db");
  std::atomic<bool> broken{false};
  auto o = fastRetry();
  o.inject_fault = [&] { return broken.load(); };
  Storage s(path, o);
  addRun(s);
  auto first = rows(0, 500);
  s.submitSamples(first.data(), first.size());
  s.flush();
  broken = true;
  auto second = rows(500, 700);
  s.submitSamples(second.data(), second.size());
  ASSERT_TRUE(eventually([&] { return s.faulted(); }));
  EXPECT_NE(s.fault().find("injected"), std::string::npos) << s.fault();
  auto st = s.stats();
  EXPECT_EQ(st.samples_written, 500u) << "only committed rows count";
  EXPECT_EQ(st.pending, 700u) << "the unwritten rows are kept";
  EXPECT_FALSE(st.fault.empty());
  EXPECT_FALSE(s.flush(0.2)) << "flush reports that data is still unwritten";
  // A record (e.g. the run's end) waits behind the kept rows; a user's request is refused at once.
  auto record = s.execute([](sqlite3* db) {
    exec(db, "INSERT INTO events(run_id, t_s, kind, detail) VALUES(1, 0, 'fault', 'storage')");
    return nlohmann::json(1);
  });
  auto request = s.execute([](sqlite3*) { return nlohmann::json(2); }, JobKind::kRequest);
  EXPECT_THROW(request.get(), StorageError);
  EXPECT_EQ(record.wait_for(std::chrono::milliseconds(100)), std::future_status::timeout);
  // More rows arrive meanwhile; then the medium recovers.
  auto third = rows(1200, 300);
  s.submitSamples(third.data(), third.size());
  broken = false;
  EXPECT_EQ(record.get().get<int>(), 1);
  s.flush();
  EXPECT_FALSE(s.faulted());
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM samples"), 1500);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM events"), 1);
  // No gaps, no duplicates.
  EXPECT_EQ(scalar(s, "SELECT max(seq) - min(seq) + 1 FROM samples"), 1500);
  EXPECT_EQ(s.stats().samples_written, 1500u);
}

TEST(StorageFaults, AFullDatabaseFaultsAndRecoversWhenSpaceIsBack) {
  auto path = tempDb("full.db");
  Storage s(path, fastRetry());
  addRun(s);
  auto page_count = scalar(s, "PRAGMA page_count");
  s.setMaxPageCount(page_count + 2);  // a disk that is nearly full
  auto many = rows(0, 50000);
  for (std::size_t i = 0; i < many.size(); i += 1000) s.submitSamples(&many[i], 1000);
  ASSERT_TRUE(eventually([&] { return s.faulted(); }));
  EXPECT_NE(s.fault().find("full"), std::string::npos) << s.fault();
  EXPECT_LT(s.stats().samples_written, 50000u);
  s.setMaxPageCount(0);  // space is back
  s.flush();
  EXPECT_FALSE(s.faulted());
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM samples"), 50000);
  EXPECT_EQ(s.stats().samples_written, 50000u);
}

TEST(StorageFaults, AnotherConnectionHoldingTheWriteLockPastTheBusyTimeout) {
  auto path = tempDb("locked.db");
  Storage s(path, fastRetry());
  addRun(s);
  // A user's sqlite3 shell in the middle of a write transaction.
  sqlite3* other = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &other), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(other, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
  auto batch = rows(0, 2000);
  s.submitSamples(batch.data(), batch.size());
  ASSERT_TRUE(eventually([&] { return s.faulted(); }));
  EXPECT_NE(s.fault().find("locked"), std::string::npos) << s.fault();
  EXPECT_EQ(s.stats().samples_written, 0u);
  sqlite3_exec(other, "COMMIT", nullptr, nullptr, nullptr);
  sqlite3_close(other);
  s.flush();
  EXPECT_FALSE(s.faulted());
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM samples"), 2000);
}

TEST(StorageFaults, ARunStopsTheStageWhenStorageFaults) {
  const char* text = R"(
[bench]
time = "simulated"
sample_rate_hz = 1000
[safety]
watchdog_ms = 5000
max_force_n = 40
[devices.gauge]
driver = "sim-gauge"
noise_n = 0
[devices.stage]
driver = "sim-stage"
[world]
frame_compliance_mm_per_n = 0
contact_mm = 5
)";
  auto path = tempDb("run.db");
  std::atomic<bool> broken{false};
  auto o = fastRetry();
  o.inject_fault = [&] { return broken.load(); };
  Storage storage(path, o);
  addRun(storage);
  Bench bench(config::parseBenchConfig(config::Section::parse(text, "test.toml")), text);
  bench.world()->mount(std::make_shared<metabench::testing::LinearSpecimen>(0.5), 5.0);
  RecordBus bus;
  struct ToStorage : RecordSubscriber {
    Storage& s;
    explicit ToStorage(Storage& st) : s(st) {}
    void onSamples(const SampleRecord* r, std::size_t n) override { s.submitSamples(r, n); }
    void onEvent(const EventRecord&) override {}
  } sink(storage);
  bus.subscribe(&sink);
  Plan plan;
  plan.sample_rate_hz = 1000;
  plan.limits = {30, 0, 49, 10};
  plan.steps = {moveStep(Phase::kPush, 45, false, 0.1, "a long slow move")};  // 450 s of motion
  // The medium fails from the start; the fault is declared after the retries (tens of ms of wall time,
  // while the simulated move would take about a second of wall time).
  broken = true;
  Executor ex(bench, bus, nullptr, &storage);
  std::atomic<bool> abort{false};
  auto r = ex.execute(1, plan, abort);
  EXPECT_EQ(r.outcome, Outcome::kFailed);
  EXPECT_TRUE(r.storage_fault);
  EXPECT_EQ(r.error.rfind("storage: ", 0), 0u) << r.error;
  bench.clock().sleepUntil(bench.clock().now_s() + 0.1);  // the stop's latency and braking
  auto st = bench.stage().status().value();
  EXPECT_FALSE(st.moving);
  EXPECT_LT(st.position_mm, 45.0) << "the stage stopped before the end of the move";
  std::int64_t recorded = r.samples;
  broken = false;
  storage.flush();
  EXPECT_EQ(scalar(storage, "SELECT count(*) FROM samples"), recorded) << "every recorded sample written";
}

TEST(StorageFaults, TheServiceEndsTheRunWithReasonStorageAndShowsTheFault) {
  const char* text = R"(
[bench]
time = "simulated"
[safety]
watchdog_ms = 5000
[devices.gauge]
driver = "sim-gauge"
[devices.stage]
driver = "sim-stage"
[world]
seed = 1
)";
  auto path = tempDb("service.db");
  std::atomic<bool> broken{false};
  auto o = fastRetry();
  o.inject_fault = [&] { return broken.load(); };
  auto bench =
      std::make_unique<Bench>(config::parseBenchConfig(config::Section::parse(text, "test.toml")), text);
  Service service(std::move(bench), std::make_unique<Storage>(path, o));
  auto specimen = service.addSpecimen({{"type", "bistable_spring"}});
  // A slow stroke, so that the fault arrives mid-run.
  auto run = service.submitRun(
      {{"method", "spring"}, {"specimen", specimen["id"]}, {"params", {{"speed_mm_s", 0.005}}}});
  std::int64_t id = run["id"];
  ASSERT_TRUE(eventually([&] { return !service.runSamples(id, -1, 1)["samples"].empty(); }));
  broken = true;
  ASSERT_TRUE(eventually([&] { return !service.status()["storage"]["fault"].is_null(); }));
  auto status = service.status();
  EXPECT_NE(status["storage"]["fault"].get<std::string>().find("injected"), std::string::npos);
  EXPECT_GT(status["storage"]["pending_rows"].get<std::size_t>(), 0u);
  // A new request is answered at once with the storage error rather than hanging.
  EXPECT_THROW(service.addSpecimen({{"type", "bistable_spring"}}), std::exception);
  broken = false;
  auto done = service.waitRun(id, 30);
  EXPECT_EQ(done["state"], "failed");
  EXPECT_EQ(done["error"].get<std::string>().rfind("storage: ", 0), 0u) << done["error"];
  bool event = false;
  for (const auto& e : done["events"]) event = event || e["kind"] == "storage";
  EXPECT_TRUE(event) << done["events"].dump();
  EXPECT_TRUE(service.status()["storage"]["fault"].is_null());
  // Every recorded sample is there, without gaps.
  auto samples = service.runSamples(id, -1, 10000000)["samples"];
  ASSERT_FALSE(samples.empty());
  EXPECT_EQ(samples.back()[0].get<std::int64_t>() + 1, static_cast<std::int64_t>(samples.size()));
  EXPECT_EQ(done["sample_count"].get<std::size_t>(), samples.size());
}
