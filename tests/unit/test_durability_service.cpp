// Durability runs through the service in simulated time: a storage fault in the middle of a long run ends it
// interrupted at a cycle boundary and resume continues without a gap; a gauge fault mid-cycle stops the stage
// and keeps every completed cycle; bad parameters and bad resumes are refused before anything moves.
#include <gtest/gtest.h>

#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <thread>

#include "config/section.h"
#include "daemon/bench.h"
#include "daemon/service.h"
#include "drivers/sim/sim_gauge.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench;
using daemon::ApiError;

namespace {

std::string config(const std::string& fatigue_life = "0") {
  return "[bench]\ntime = \"simulated\"\nsample_rate_hz = 1000\nframe_compliance_mm_per_n = 0.002\n"
         "[safety]\nwatchdog_ms = 5000\nmax_force_n = 45\n[devices.gauge]\ndriver = \"sim-gauge\"\n"
         "capacity_n = 50\nnoise_n = 0.003\nmax_rate_hz = 20000\n[devices.stage]\ndriver = \"sim-stage\"\n"
         "max_mm = 50\nmax_speed_mm_s = 20\naccel_mm_s2 = 200\nstop_decel_mm_s2 = 2000\n[world]\n"
         "contact_mm = 5\nfatigue_scatter_pct = 0\nfatigue_life_cycles = " +
         fatigue_life + "\n";
}

std::string tempDb(const std::string& name) {
  static const metabench::testing::TestDir dir("dursvc");
  std::string path = (dir / (name + ".db")).string();
  for (const char* ext : {"", "-wal", "-shm", ".lock"}) std::filesystem::remove(path + ext);
  return path;
}

std::unique_ptr<daemon::Service> service(const std::string& db, daemon::StorageOptions options = {},
                                         const std::string& text = config()) {
  auto bench =
      std::make_unique<daemon::Bench>(config::parseBenchConfig(config::Section::parse(text, "bench")), text);
  return std::make_unique<daemon::Service>(std::move(bench), db, std::move(options));
}

std::int64_t scalar(daemon::Service& s, const std::string& sql) {
  return s.storage().read([&](sqlite3* db) {
    daemon::Statement q(db, sql.c_str());
    return q.step() ? q.integer(0) : std::int64_t{-1};
  });
}

// Waits until the run has completed at least `cycles` cycles (or ended).
void waitForCycles(daemon::Service& s, std::int64_t id, std::int64_t cycles) {
  for (int i = 0; i < 2000; ++i) {
    auto live = s.live(id, 1LL << 62, 20);
    if (live.contains("cycle") && live["cycle"]["done"].get<std::int64_t>() >= cycles) return;
    if (live.contains("state") && live["state"] != "running" && live["state"] != "queued") {
      // The live view may still show the run's previous execution (a resumed run not yet started).
      auto state = s.getRun(id)["state"];
      if (state != "running" && state != "queued") return;
    }
  }
  FAIL() << "run " << id << " did not reach cycle " << cycles;
}

// Cycles 0..max without a gap or a duplicate (the primary key rules out duplicates; count = max + 1).
void expectContiguous(daemon::Service& s, std::int64_t id) {
  auto q = [&](const char* what) {
    return scalar(s, std::string("SELECT ") + what + " FROM cycles WHERE run_id=" + std::to_string(id));
  };
  EXPECT_EQ(q("min(cycle)"), 0);
  EXPECT_EQ(q("count(*)"), q("max(cycle)") + 1);
  auto samples = [&](const char* what) {
    return scalar(s, std::string("SELECT ") + what + " FROM samples WHERE run_id=" + std::to_string(id));
  };
  EXPECT_EQ(samples("count(*)"), samples("max(seq)") + 1);  // sample numbers without gaps either
}

nlohmann::json durability(daemon::Service& s, std::int64_t specimen, nlohmann::json params) {
  return s.submitRun({{"method", "durability"}, {"specimen", specimen}, {"params", std::move(params)}});
}

}  // namespace

TEST(DurabilityService, StorageFaultInTheMiddleInterruptsAtACycleBoundaryAndResumeContinues) {
  std::atomic<bool> failing{false};
  daemon::StorageOptions options;
  options.retry_pauses_s = {0.01, 0.01};
  options.retry_interval_s = 0.05;
  options.inject_fault = [&] { return failing.load(); };
  auto s = service(tempDb("storage-fault"), options);
  std::int64_t specimen = s->addSpecimen({{"type", "bistable_spring"}})["id"];
  std::int64_t id = durability(*s, specimen, {{"cycles", 1000000}})["id"];
  waitForCycles(*s, id, 40);
  failing = true;
  // The writer retries, then faults; the run stops its stage and ends. Once the disk is back, everything
  // kept in memory is written and the run is interrupted.
  for (int i = 0; i < 500 && !s->storage().faulted(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_TRUE(s->storage().faulted());
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  failing = false;
  auto run = s->waitRun(id, 30);
  ASSERT_EQ(run["state"], "interrupted") << run.dump();
  EXPECT_EQ(run["stop_reason"], "storage");
  EXPECT_TRUE(run["resumable"].get<bool>());
  expectContiguous(*s, id);
  std::int64_t last = run["cycles"]["last_completed"];
  EXPECT_GE(last, 40);
  // The checkpoint belongs to the last stored cycle (they are committed together).
  auto checkpoint = nlohmann::json::parse(s->storage().read([&](sqlite3* db) {
    daemon::Statement q(db, ("SELECT checkpoint FROM runs WHERE id=" + std::to_string(id)).c_str());
    q.step();
    return q.text(0);
  }));
  EXPECT_EQ(checkpoint["cycle"], last);

  auto resumed = s->resumeRun(id);
  EXPECT_EQ(resumed["state"], "queued");
  waitForCycles(*s, id, last + 30);
  s->abortRun(id);
  run = s->waitRun(id, 30);
  EXPECT_EQ(run["state"], "aborted");
  EXPECT_GE(run["cycles"]["last_completed"].get<std::int64_t>(), last + 30);
  expectContiguous(*s, id);
  bool resume_event = false;
  for (const auto& e : run["events"]) resume_event = resume_event || e["kind"] == "resume";
  EXPECT_TRUE(resume_event);
}

TEST(DurabilityService, AGaugeFaultMidCycleStopsTheStageAndKeepsEveryCompletedCycle) {
  auto s = service(tempDb("gauge-fault"));
  std::int64_t specimen = s->addSpecimen({{"type", "bistable_spring"}})["id"];
  std::int64_t id = durability(*s, specimen, {{"cycles", 1000000}})["id"];
  waitForCycles(*s, id, 25);
  dynamic_cast<drivers::SimGauge&>(s->bench().gauge()).injectFault(drivers::Errc::kIo, "cable pulled");
  auto run = s->waitRun(id, 30);
  EXPECT_EQ(run["state"], "interrupted");
  EXPECT_EQ(run["stop_reason"], "fault");
  EXPECT_NE(run["error"].get<std::string>().find("cable pulled"), std::string::npos);
  bool fault_event = false;
  for (const auto& e : run["events"]) fault_event = fault_event || e["kind"] == "fault";
  EXPECT_TRUE(fault_event);
  expectContiguous(*s, id);
  EXPECT_GE(run["cycles"]["last_completed"].get<std::int64_t>(), 25);
  for (const auto& r : {"cycles_completed", "reference_charge_force_n"})
    EXPECT_TRUE(run["results"][r]["measured"].is_number()) << r;
  // The device fault latched the emergency stop: no resume until someone clears it.
  EXPECT_THROW(s->resumeRun(id), ApiError);
  // Plugged back in and cleared: the resumed run reconnects the gauge and goes on.
  dynamic_cast<drivers::SimGauge&>(s->bench().gauge()).clearFault();
  s->resetEstop();
  std::int64_t last = run["cycles"]["last_completed"];
  s->resumeRun(id);
  waitForCycles(*s, id, last + 5);
  s->abortRun(id);
  s->waitRun(id, 30);
  expectContiguous(*s, id);
}

TEST(DurabilityService, BadParametersAndBadResumesAreRefusedBeforeAnythingMoves) {
  auto s = service(tempDb("refusals"));
  std::int64_t specimen = s->addSpecimen({{"type", "bistable_spring"}})["id"];
  auto refused = [&](nlohmann::json params, int status, const std::string& says) {
    try {
      durability(*s, specimen, params);
      ADD_FAILURE() << params.dump() << " was accepted";
    } catch (const ApiError& e) {
      EXPECT_EQ(e.status(), status) << params.dump() << ": " << e.what();
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  };
  refused({{"cycles", 0}}, 422, "cycles");
  refused({{"cycles", 100}, {"stop_drop_pct", 150}}, 422, "stop_drop_pct");
  refused({{"stop_drop_pct", 20}}, 422, "'cycles' is required");
  refused({{"cycles", 2.5}}, 422, "whole number");
  refused({{"cycles", 100}, {"raw_every", "sometimes"}}, 422, "raw_every");
  refused({{"cycles", 100}, {"bogus_s", 1}}, 422, "bogus_s");
  EXPECT_EQ(s->count("runs"), 0);  // nothing was stored
  // A word the method knows is accepted.
  auto ok = durability(*s, specimen, {{"cycles", 3}, {"raw_every", "log"}});
  EXPECT_EQ(ok["params"]["raw_every"], 0);
  auto done = s->waitRun(ok["id"], 30);
  EXPECT_EQ(done["state"], "completed");
  EXPECT_EQ(done["stop_reason"], "cycles_done");
  EXPECT_EQ(done["cycles"]["last_completed"], 3);
  // Resuming a completed run, or a run of a method that cannot resume, is refused with a reason.
  auto resume_refused = [&](std::int64_t run, const std::string& says) {
    try {
      s->resumeRun(run);
      ADD_FAILURE() << "run " << run << " was resumed";
    } catch (const ApiError& e) {
      EXPECT_EQ(e.status(), 409);
      EXPECT_EQ(e.code(), "not-resumable");
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  };
  resume_refused(ok["id"], "completed");
  auto spring = s->submitRun({{"method", "spring"}, {"specimen", specimen}});
  s->waitRun(spring["id"], 30);
  resume_refused(spring["id"], "only interrupted durability runs");
  try {
    s->resumeRun(999);
    ADD_FAILURE();
  } catch (const ApiError& e) {
    EXPECT_EQ(e.status(), 404);
  }
}

TEST(DurabilityService, RawSamplesAreKeptForTheLogCyclesAndTheLastOnesBeforeTheStop) {
  auto s = service(tempDb("raw"));
  std::int64_t specimen = s->addSpecimen({{"type", "bistable_spring"}})["id"];
  std::int64_t id = durability(*s, specimen, {{"cycles", 150}, {"raw_keep_last", 5}})["id"];
  auto run = s->waitRun(id, 60);
  ASSERT_EQ(run["state"], "completed") << run.dump();
  std::vector<std::int64_t> kept;
  s->storage().read([&](sqlite3* db) {
    daemon::Statement q(db, ("SELECT DISTINCT cycle FROM samples WHERE run_id=" + std::to_string(id) +
                             " AND cycle>=0 ORDER BY cycle")
                                .c_str());
    while (q.step()) kept.push_back(q.integer(0));
    return 0;
  });
  std::vector<std::int64_t> want{0,  1,  2,  3,  4,  5,  6,   7,   8,   9,   10,  20, 30,
                                 40, 50, 60, 70, 80, 90, 100, 146, 147, 148, 149, 150};
  EXPECT_EQ(kept, want);
  // Samples are numbered without gaps, in time order.
  EXPECT_EQ(scalar(*s, "SELECT count(*) FROM samples WHERE run_id=" + std::to_string(id)),
            scalar(*s, "SELECT max(seq) + 1 FROM samples WHERE run_id=" + std::to_string(id)));
  EXPECT_EQ(scalar(*s,
                   "SELECT count(*) FROM samples a JOIN samples b ON a.run_id=b.run_id AND b.seq=a.seq+1 "
                   "WHERE a.run_id=" +
                       std::to_string(id) + " AND b.t_s < a.t_s"),
            0);
  // The per-cycle table is complete: 151 rows, cycle 0 included.
  EXPECT_EQ(scalar(*s, "SELECT count(*) FROM cycles WHERE run_id=" + std::to_string(id)), 151);
}
