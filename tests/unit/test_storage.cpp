// Storage: schema, batched sample writes, ordering of jobs after samples, recovery of interrupted runs.
#include <gtest/gtest.h>

#include <sqlite3.h>

#include <unistd.h>

#include <filesystem>
#include <initializer_list>
#include <string>

#include "daemon/schema.sql.h"
#include "daemon/storage.h"
#include "tests/fixtures/test_dir.h"

using namespace metabench::daemon;

namespace {

std::string tempDb(const char* name) {
  static const metabench::testing::TestDir dir("storage");
  auto path = dir / name;
  std::filesystem::remove(path);
  std::filesystem::remove(path.string() + "-wal");
  std::filesystem::remove(path.string() + "-shm");
  return path.string();
}

std::int64_t scalar(Storage& s, const char* sql) {
  return s.read([sql](sqlite3* db) {
    Statement q(db, sql);
    q.step();
    return q.integer(0);
  });
}

void addRun(Storage& s, const char* state) {
  s.execute([state](sqlite3* db) {
     exec(db,
          "INSERT OR IGNORE INTO specimens(id, label, cell_type, model, params, created_at) VALUES(1, 'S-1', "
          "'bistable_spring', 'bit-cell', '{}', 'now')");
     Statement ins(
         db,
         "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, created_at) "
         "VALUES(1, 'spring', '{}', '', '{}', ?, 'now')");
     ins.bind(1, std::string(state));
     ins.step();
     return nlohmann::json(sqlite3_last_insert_rowid(db));
   }).get();
}

// The rows of a bench's first specimen and of a finished run of it, as every schema version stores them.
constexpr const char* kSpecimen =
    "INSERT INTO specimens(id, label, cell_type, model, params, created_at) VALUES(1, 'S-1', "
    "'bistable_spring', 'bit-cell', '{}', 'now')";
constexpr const char* kCompletedRun =
    "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, created_at) "
    "VALUES(1, 'spring', '{}', '', '{}', 'completed', 'now')";

// Writes at `path` a database as version `version` left it: the version-1 schema, every migration up to
// `version` and that version number, then `rows` (SQL statements).
void writeOldDatabase(const std::string& path, int version, std::initializer_list<const char*> rows) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  exec(db, kSchemaV1);
  for (const auto& m : kMigrations) {
    if (m.to_version <= version) exec(db, m.sql);
  }
  exec(db,
       ("INSERT INTO meta(key, value) VALUES('schema_version', '" + std::to_string(version) + "')").c_str());
  for (const char* sql : rows) exec(db, sql);
  sqlite3_close(db);
}

}  // namespace

TEST(Storage, CreatesVersionedSchemaInWalMode) {
  auto path = tempDb("schema.db");
  Storage s(path);
  EXPECT_EQ(scalar(s, "SELECT CAST(value AS INTEGER) FROM meta WHERE key='schema_version'"), kSchemaVersion);
  auto mode = s.read([](sqlite3* db) {
    Statement q(db, "PRAGMA journal_mode");
    q.step();
    return q.text(0);
  });
  EXPECT_EQ(mode, "wal");
  for (const char* table : {"specimens", "runs", "samples", "events", "results", "predictions", "tracks",
                            "cycles", "calibrations", "instrument_certificates"}) {
    std::string sql = std::string("SELECT count(*) FROM sqlite_master WHERE name='") + table + "'";
    EXPECT_EQ(scalar(s, sql.c_str()), 1) << table;
  }
}

TEST(Storage, MigratesAVersion1DatabaseKeepingItsRuns) {
  auto path = tempDb("v1.db");
  // A database as version 1 wrote it: the version-1 schema, one finished run with its results.
  ASSERT_NO_FATAL_FAILURE(writeOldDatabase(
      path, 1,
      {kSpecimen, kCompletedRun,
       "INSERT INTO results(run_id, name, source, value, unit) VALUES(1, 'charge_force_n', 'predicted', "
       "12.5, 'N')"}));
  {
    Storage s(path);
    EXPECT_EQ(scalar(s, "SELECT CAST(value AS INTEGER) FROM meta WHERE key='schema_version'"),
              kSchemaVersion);
    // Lab replication: the change log, empty while replication is off.
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM lab_changes"), 0);
    // Version 8: instrument certificates; each run's certificates and override.
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM sqlite_master WHERE name='instrument_certificates'"), 1);
    EXPECT_EQ(scalar(s,
                     "SELECT count(*) FROM pragma_table_info('runs') WHERE name IN ('certificates', "
                     "'cert_override')"),
              2);
    // Version 7: calibrations with model, scope, state and fit; repredictions beside the run's own.
    EXPECT_EQ(scalar(s,
                     "SELECT count(*) FROM pragma_table_info('calibrations') WHERE name IN ('model', "
                     "'model_version', 'batch', 'state', 'fit', 'validation', 'note')"),
              7);
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM sqlite_master WHERE name='repredictions'"), 1);
    // Version 6: a mechanism cycle's path error, peak handle force and markers; `snapped` may be NULL.
    EXPECT_EQ(scalar(s,
                     "SELECT count(*) FROM pragma_table_info('cycles') WHERE name IN ('path_rms_mm', "
                     "'path_max_mm', 'handle_force_max_n', 'markers_tracked')"),
              4);
    EXPECT_EQ(scalar(s, "SELECT \"notnull\" FROM pragma_table_info('cycles') WHERE name='snapped'"), 0);
    // Version 5: a specimen's design document.
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM pragma_table_info('specimens') WHERE name='design'"), 1);
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM sqlite_master WHERE type='table' AND name='predictions'"), 1);
    // Version 4: where a run's data came from; runs from before were run on the bench.
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM runs WHERE source='bench' AND source_file IS NULL"), 1);
    // Version 3: the durability cycles table and the run's stop reason and checkpoint.
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM pragma_table_info('cycles') WHERE name='charge_force_n'"), 1);
    EXPECT_EQ(scalar(s,
                     "SELECT count(*) FROM pragma_table_info('runs') WHERE name IN ('stop_reason', "
                     "'checkpoint')"),
              2);
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM pragma_table_info('samples') WHERE name='discarded'"), 1);
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM runs WHERE state='completed'"), 1);
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM results WHERE value=12.5"), 1);
    EXPECT_EQ(scalar(s, "SELECT count(*) FROM predictions"), 0);  // old runs keep no curve
    s.execute([](sqlite3* db) {
       exec(db, "INSERT INTO predictions(run_id, curve) VALUES(1, '{\"push\": []}')");
       return nlohmann::json();
     }).get();
  }
  // Opening the migrated database again changes nothing.
  Storage again(path);
  EXPECT_EQ(scalar(again, "SELECT CAST(value AS INTEGER) FROM meta WHERE key='schema_version'"),
            kSchemaVersion);
  EXPECT_EQ(scalar(again, "SELECT count(*) FROM predictions"), 1);
}

TEST(Storage, MigratesVersion5CyclesKeepingEveryRow) {
  auto path = tempDb("v5.db");
  // A version-5 database with a spring's durability cycles.
  ASSERT_NO_FATAL_FAILURE(writeOldDatabase(
      path, 5,
      {"INSERT INTO cycles(run_id, cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, energy_in_mj, "
       "energy_out_mj, hysteresis_mj, snapped) VALUES(7, 0, 1.5, 2.5, NULL, 3.1, 4, 3, 1, 1), "
       "(7, 1, 3.0, 2.4, 0.9, 3.0, 4, 3, 1, 0)"}));
  Storage s(path);
  EXPECT_EQ(scalar(s, "SELECT CAST(value AS INTEGER) FROM meta WHERE key='schema_version'"), kSchemaVersion);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM cycles WHERE run_id=7"), 2);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM cycles WHERE run_id=7 AND trigger_force_n IS NULL AND snapped=1"),
            1);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM cycles WHERE run_id=7 AND snapped=0 AND charge_force_n=2.4"), 1);
  // The old rows have no path error; a mechanism's cycle stores one, without a snap.
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM cycles WHERE path_rms_mm IS NULL AND markers_tracked IS NULL"),
            2);
  CycleRecord c;
  c.run_id = 8;
  c.cycle = 0;
  c.charge_force_n = c.trigger_force_n = c.stroke_mm = CycleRecord::kNone;
  c.snapped.reset();
  c.path_rms_mm = 0.05;
  c.path_max_mm = 0.12;
  c.handle_force_max_n = 1.1;
  c.markers_tracked = 4;
  s.submitCycle(c);
  s.flush();
  EXPECT_EQ(
      scalar(s,
             "SELECT count(*) FROM cycles WHERE run_id=8 AND snapped IS NULL AND charge_force_n IS NULL "
             "AND path_rms_mm=0.05 AND path_max_mm=0.12 AND handle_force_max_n=1.1 AND markers_tracked=4"),
      1);
}

TEST(Storage, MigratesVersion7AddingCertificatesAndKeepingRuns) {
  auto path = tempDb("v7.db");
  // A version-7 database with a finished run and a calibration.
  ASSERT_NO_FATAL_FAILURE(writeOldDatabase(path, 7, {kSpecimen, kCompletedRun}));
  Storage s(path);
  EXPECT_EQ(scalar(s, "SELECT CAST(value AS INTEGER) FROM meta WHERE key='schema_version'"), kSchemaVersion);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM runs WHERE state='completed'"), 1);
  // Runs from before have no certificates recorded and no override.
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM runs WHERE certificates IS NULL AND cert_override IS NULL"), 1);
  s.execute([](sqlite3* db) {
     exec(db,
          "INSERT INTO instrument_certificates(serial, certificate, device, driver, issued, due, standard, "
          "class, range_min_n, range_max_n, lab, created_at) VALUES('SN-1', 'C-1', 'gauge', 'mark10', "
          "'2026-01-01', '2027-01-01', 'iso7500-1', '1', 0.5, 50, '', 'now')");
     return nlohmann::json();
   }).get();
  // One certificate number per instrument.
  EXPECT_THROW(s.execute([](sqlite3* db) {
                  exec(
                      db,
                      "INSERT INTO instrument_certificates(serial, certificate, device, driver, issued, due, "
                      "standard, class, range_min_n, range_max_n, lab, created_at) VALUES('SN-1', 'C-1', "
                      "'gauge', 'mark10', '2026-01-01', '2027-01-01', 'iso7500-1', '1', 0.5, 50, '', 'now')");
                  return nlohmann::json();
                }).get(),
               StorageError);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM instrument_certificates WHERE serial='SN-1'"), 1);
}

TEST(Storage, MigratesVersion9AddingTheLabOriginsWithEveryRowItsOwn) {
  auto path = tempDb("v9.db");
  // A version-9 database with a specimen, a run and a calibration of its own.
  ASSERT_NO_FATAL_FAILURE(writeOldDatabase(
      path, 9,
      {kSpecimen,
       "INSERT INTO calibrations(id, cell_type, model, params, runs, created_at) VALUES(1, "
       "'bistable_spring', 'bit-cell', '{}', '[]', 'now')",
       "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, created_at, "
       "calibration_id) VALUES(1, 'spring', '{}', '', '{}', 'completed', 'now', 1)"}));
  Storage s(path);
  EXPECT_EQ(scalar(s, "SELECT CAST(value AS INTEGER) FROM meta WHERE key='schema_version'"), kSchemaVersion);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM runs WHERE state='completed' AND calibration_id=1"), 1);
  // What was there is this bench's own: no origin, no lab-wide state.
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM specimens WHERE origin_bench IS NULL AND global_id IS NULL"), 1);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM calibrations WHERE origin_bench IS NULL AND lab_state IS NULL"),
            1);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM lab_conflicts"), 0);
  // A lab-wide id is one specimen's only; a label conflict names the local specimen.
  auto insert_pulled = [&s](int global_id, const std::string& label) {
    return s
        .execute([global_id, label](sqlite3* db) {
          Statement q(db,
                      "INSERT INTO specimens(label, cell_type, model, params, created_at, origin_bench, "
                      "origin_local_id, global_id) VALUES(?, 'bistable_spring', 'bit-cell', '{}', 'now', "
                      "'bench-a', 3, ?)");
          q.bind(1, label).bind(2, static_cast<std::int64_t>(global_id));
          q.step();
          return nlohmann::json();
        })
        .get();
  };
  insert_pulled(7, "P-7");
  EXPECT_THROW(insert_pulled(7, "P-8"), StorageError);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM specimens WHERE global_id=7"), 1);
  EXPECT_THROW(s.execute([](sqlite3* db) {
                  exec(db,
                       "INSERT INTO lab_conflicts(label, specimen_id, other_bench, other_local_id, "
                       "other_global_id, detected_at) VALUES('S-1', 99, 'bench-b', 1, 9, 'now')");
                  return nlohmann::json();
                }).get(),
               StorageError);  // no specimen 99
}

TEST(Storage, MigratesVersion10WithEveryRunItsOwnAndALabRunOnce) {
  auto path = tempDb("v10.db");
  {
    // A version-10 database with a specimen and a run of its own.
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    exec(db, kSchemaV1);
    for (const auto& m : kMigrations) {
      if (m.to_version <= 10) exec(db, m.sql);
    }
    exec(db, "INSERT INTO meta(key, value) VALUES('schema_version', '10')");
    exec(db,
         "INSERT INTO specimens(id, label, cell_type, model, params, created_at) VALUES(1, 'S-1', "
         "'bistable_spring', 'bit-cell', '{}', 'now')");
    exec(db,
         "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, created_at) "
         "VALUES(1, 'spring', '{}', '', '{}', 'completed', 'now')");
    sqlite3_close(db);
  }
  Storage s(path);
  EXPECT_EQ(scalar(s, "SELECT CAST(value AS INTEGER) FROM meta WHERE key='schema_version'"), kSchemaVersion);
  // What was there ran here: no origin.
  EXPECT_EQ(scalar(s,
                   "SELECT count(*) FROM runs WHERE source='bench' AND origin_bench IS NULL AND "
                   "origin_local_id IS NULL AND global_id IS NULL"),
            1);
  // A lab-wide run id is one run's only.
  auto insert_fetched = [&s](int global_id) {
    return s
        .execute([global_id](sqlite3* db) {
          Statement q(db,
                      "INSERT INTO runs(specimen_id, method, method_params, bench_config, plan, state, "
                      "created_at, source, origin_bench, origin_local_id, global_id) VALUES(1, 'spring', "
                      "'{}', '', '{}', 'completed', 'now', 'lab', 'bench-a', 4, ?)");
          q.bind(1, static_cast<std::int64_t>(global_id));
          q.step();
          return nlohmann::json();
        })
        .get();
  };
  insert_fetched(12);
  EXPECT_THROW(insert_fetched(12), StorageError);
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM runs WHERE global_id=12"), 1);
}

TEST(Storage, SamplesAreBatchedAndAllArrive) {
  auto path = tempDb("batch.db");
  Storage s(path, {.synchronous_full = false,
                   .flush_interval_s = 0.02,
                   .batch_rows = 1000,
                   .inject_fault = nullptr});  // no injected faults
  addRun(s, "running");
  std::vector<SampleRecord> rows(25000);
  for (std::size_t i = 0; i < rows.size(); ++i)
    rows[i] = {1, static_cast<std::int64_t>(i), i * 1e-3, 0.1 * i, 1.0, 0, 0, Phase::kPush};
  for (std::size_t i = 0; i < rows.size(); i += 100) s.submitSamples(&rows[i], 100);
  s.flush();
  EXPECT_EQ(scalar(s, "SELECT count(*) FROM samples"), 25000);
  EXPECT_EQ(scalar(s, "SELECT max(seq) FROM samples"), 24999);
  auto st = s.stats();
  EXPECT_EQ(st.samples_written, 25000u);
  EXPECT_LT(st.transactions, 250u);  // batched, not one transaction per submit
}

TEST(Storage, JobsSeeEverySampleSubmittedBeforeThem) {
  auto path = tempDb("order.db");
  Storage s(path);
  addRun(s, "running");
  std::vector<SampleRecord> rows(500);
  for (std::size_t i = 0; i < rows.size(); ++i)
    rows[i] = {1, static_cast<std::int64_t>(i), 0, 0, 0, 0, 0, Phase::kPush};
  s.submitSamples(rows.data(), rows.size());
  auto seen = s.execute([](sqlite3* db) {
                 Statement q(db, "SELECT count(*) FROM samples");
                 q.step();
                 return nlohmann::json(q.integer(0));
               }).get();
  EXPECT_EQ(seen.get<int>(), 500);
}

TEST(Storage, ReopeningMarksRunningRunsInterruptedAndKeepsTheQueue) {
  auto path = tempDb("recover.db");
  {
    Storage s(path);
    addRun(s, "running");
    addRun(s, "queued");
    addRun(s, "completed");
    SampleRecord r{1, 0, 0, 0, 0, 0, 0, Phase::kPush};
    s.submitSample(r);
    s.flush();
  }
  Storage again(path);
  EXPECT_EQ(again.recoveredRuns(), (std::vector<std::int64_t>{1}));
  EXPECT_EQ(scalar(again, "SELECT count(*) FROM runs WHERE state='interrupted'"), 1);
  EXPECT_EQ(scalar(again, "SELECT state='queued' FROM runs WHERE id=2"), 1) << "queued runs stay queued";
  EXPECT_EQ(scalar(again, "SELECT sample_count FROM runs WHERE id=1"), 1);
  EXPECT_EQ(scalar(again, "SELECT count(*) FROM runs WHERE state='completed'"), 1);
}

TEST(Storage, RefusesANewerSchemaAndGarbageFiles) {
  auto path = tempDb("newer.db");
  {
    Storage s(path);
    s.execute([](sqlite3* db) {
       exec(db, "UPDATE meta SET value='99' WHERE key='schema_version'");
       return nlohmann::json();
     }).get();
  }
  EXPECT_THROW(Storage{path}, StorageError);
  auto garbage = tempDb("garbage.db");
  {
    FILE* f = std::fopen(garbage.c_str(), "wb");
    std::fputs("this is not a database, just some bytes that look like nothing at all.............", f);
    std::fclose(f);
  }
  EXPECT_THROW(Storage{garbage}, StorageError);
}
