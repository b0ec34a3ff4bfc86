// The database schema: version 1, then one migration per later version, applied in order to a new or an
// older database. Documented for users in README.md ("Database schema").
#pragma once

namespace metabench::daemon {

inline constexpr const char* kSchemaV1 = R"SQL(
CREATE TABLE IF NOT EXISTS meta (
  key   TEXT PRIMARY KEY,
  value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS specimens (
  id          INTEGER PRIMARY KEY,
  label       TEXT NOT NULL UNIQUE,
  cell_type   TEXT NOT NULL,                -- bistable_spring, fold_row (sim/cells registry)
  model       TEXT NOT NULL,                -- simulator model, e.g. bit-cell, curved-beam
  params      TEXT NOT NULL,                -- JSON object of nominal parameters (units in keys); lists as arrays
  material    TEXT NOT NULL DEFAULT '',
  printer     TEXT NOT NULL DEFAULT '',
  batch       TEXT NOT NULL DEFAULT '',
  notes       TEXT NOT NULL DEFAULT '',
  created_at  TEXT NOT NULL                 -- ISO 8601 UTC
);
CREATE TABLE IF NOT EXISTS runs (
  id             INTEGER PRIMARY KEY,
  specimen_id    INTEGER NOT NULL REFERENCES specimens(id),
  method         TEXT NOT NULL,             -- spring, ...
  method_params  TEXT NOT NULL,             -- JSON: the method's resolved parameters, frozen at submission
  bench_config   TEXT NOT NULL,             -- the bench config file text, frozen at submission
  plan           TEXT NOT NULL,             -- JSON: the steps the engine executed
  state          TEXT NOT NULL,             -- queued, running, completed, aborted, failed, interrupted
  error          TEXT NOT NULL DEFAULT '',
  calibration_id INTEGER REFERENCES calibrations(id),
  created_at     TEXT NOT NULL,
  started_at     TEXT,
  ended_at       TEXT,
  sample_count   INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX IF NOT EXISTS runs_by_specimen ON runs(specimen_id);
CREATE TABLE IF NOT EXISTS samples (
  run_id        INTEGER NOT NULL,
  seq           INTEGER NOT NULL,           -- 0, 1, 2, ... without gaps
  t_s           REAL NOT NULL,              -- seconds since the run started (bench monotonic clock)
  position_mm   REAL NOT NULL,              -- stage position read back
  force_n       REAL NOT NULL,              -- compression positive
  deflection_mm REAL NOT NULL,              -- position - contact - frame compliance * force
  cycle         INTEGER NOT NULL DEFAULT 0,
  phase         INTEGER NOT NULL,           -- 0 setup, 1 approach, 2 push, 3 return, 4 retract, 5 hold, 6 cycle
  PRIMARY KEY (run_id, seq)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS events (
  id      INTEGER PRIMARY KEY,
  run_id  INTEGER NOT NULL,
  t_s     REAL NOT NULL,
  kind    TEXT NOT NULL,                    -- contact, limit, fault, estop, abort, refused, info, ...
  detail  TEXT NOT NULL DEFAULT ''
);
CREATE INDEX IF NOT EXISTS events_by_run ON events(run_id);
CREATE TABLE IF NOT EXISTS results (
  run_id  INTEGER NOT NULL,
  name    TEXT NOT NULL,                    -- charge_force_n, stroke_mm, ...
  source  TEXT NOT NULL,                    -- measured, predicted, sim_truth (simulated bench only)
  value   REAL,                             -- NULL when it cannot be computed (e.g. not bistable)
  unit    TEXT NOT NULL,
  PRIMARY KEY (run_id, name, source)
);
CREATE TABLE IF NOT EXISTS tracks (
  run_id    INTEGER NOT NULL,
  frame     INTEGER NOT NULL,
  t_s       REAL NOT NULL,
  marker_id INTEGER NOT NULL,
  x_px      REAL NOT NULL,
  y_px      REAL NOT NULL,
  x_mm      REAL,
  y_mm      REAL,
  PRIMARY KEY (run_id, frame, marker_id)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS cycles (
  run_id        INTEGER NOT NULL,
  cycle         INTEGER NOT NULL,
  peak_force_n  REAL,
  min_force_n   REAL,
  energy_mj     REAL,
  hysteresis_mj REAL,
  stiffness_n_per_mm REAL,
  PRIMARY KEY (run_id, cycle)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS calibrations (
  id          INTEGER PRIMARY KEY,
  cell_type   TEXT NOT NULL,
  material    TEXT NOT NULL DEFAULT '',
  printer     TEXT NOT NULL DEFAULT '',
  params      TEXT NOT NULL,                -- JSON: {"name": {"value": v, "sigma": s, "unit": u}}
  residual    REAL,
  runs        TEXT NOT NULL,                -- JSON array of run ids it was fitted from
  supersedes  INTEGER REFERENCES calibrations(id),
  created_at  TEXT NOT NULL
);
)SQL";

// Version 2: the predicted curve of each run, stored once at submission (reports draw it, never re-predict).
inline constexpr const char* kMigrationV2 = R"SQL(
CREATE TABLE IF NOT EXISTS predictions (
  run_id  INTEGER PRIMARY KEY REFERENCES runs(id),
  curve   TEXT NOT NULL                     -- JSON: {"push": [[d_mm, f_n], ...], "return": [...], "key_points": {...}}
);
)SQL";

// Version 3: cycling runs. The per-cycle summaries (the v1 cycles table was never written and is replaced),
// each run's stop reason and checkpoint, and raw samples of a cycle discarded by a resume.
inline constexpr const char* kMigrationV3 = R"SQL(
DROP TABLE IF EXISTS cycles;
CREATE TABLE cycles (
  run_id          INTEGER NOT NULL,
  cycle           INTEGER NOT NULL,         -- 0 (characterisation), 1, 2, ... without gaps or duplicates
  t_s             REAL NOT NULL,            -- run clock at the end of the cycle
  charge_force_n  REAL,                     -- largest push force of the cycle
  trigger_force_n REAL,                     -- largest pull on the way back (NULL: no pull lobe)
  stroke_mm       REAL,                     -- deflection of the second stable state (NULL: none)
  energy_in_mj    REAL,                     -- work done on the specimen over the cycle
  energy_out_mj   REAL,                     -- work the specimen gave back
  hysteresis_mj   REAL,                     -- energy_in - energy_out (the loop's area)
  snapped         INTEGER NOT NULL,         -- 1 when it snapped through on the push and back on the return
  PRIMARY KEY (run_id, cycle)
) WITHOUT ROWID;
ALTER TABLE runs ADD COLUMN stop_reason TEXT;   -- why the run ended: cycles_done, force_drop, ... (NULL: running)
ALTER TABLE runs ADD COLUMN checkpoint TEXT;    -- JSON: the executor's state at the last completed cycle
ALTER TABLE samples ADD COLUMN discarded INTEGER NOT NULL DEFAULT 0;  -- 1: of a cycle a resume discarded
)SQL";

// Version 4: runs of recordings made elsewhere (metabench import): where a run's data came from and, for an
// import, the file and how its columns were read.
inline constexpr const char* kMigrationV4 = R"SQL(
ALTER TABLE runs ADD COLUMN source TEXT NOT NULL DEFAULT 'bench';  -- bench (run here) or imported
ALTER TABLE runs ADD COLUMN source_file TEXT;  -- imported: JSON {file, columns, units, rows, separator, ...}
)SQL";

// Version 5: a specimen's design document (a mechanism's JSON file), stored with it rather than its path; on
// the simulated bench the true marker centres of every tracked frame.
inline constexpr const char* kMigrationV5 = R"SQL(
ALTER TABLE specimens ADD COLUMN design TEXT;  -- the design document's text (mechanism file); NULL for others
CREATE TABLE IF NOT EXISTS tracks_truth (
  run_id    INTEGER NOT NULL,
  frame     INTEGER NOT NULL,               -- the tracks frame it belongs to
  t_s       REAL NOT NULL,
  marker_id INTEGER NOT NULL,
  x_px      REAL NOT NULL,                  -- true centre in the image
  y_px      REAL NOT NULL,
  x_mm      REAL NOT NULL,                  -- true centre on the bench plane (the sim camera's plane frame)
  y_mm      REAL NOT NULL,
  visible   REAL NOT NULL,                  -- fraction not covered (1 = fully visible)
  PRIMARY KEY (run_id, frame, marker_id)
) WITHOUT ROWID;
)SQL";

// Version 6: durability cycles of mechanisms. Each cycle's path error against the prediction, the handle's
// peak force and the markers seen; `snapped` may be NULL (a mechanism does not snap). SQLite cannot drop a
// NOT NULL constraint in place, so the table is rebuilt with its rows.
inline constexpr const char* kMigrationV6 = R"SQL(
CREATE TABLE cycles_v6 (
  run_id             INTEGER NOT NULL,
  cycle              INTEGER NOT NULL,     -- 0 (characterisation), 1, 2, ... without gaps or duplicates
  t_s                REAL NOT NULL,        -- run clock at the end of the cycle
  charge_force_n     REAL,                 -- springs: largest push force of the cycle
  trigger_force_n    REAL,                 -- springs: largest pull on the way back (NULL: no pull lobe)
  stroke_mm          REAL,                 -- springs: deflection of the second stable state (NULL: none)
  energy_in_mj       REAL,                 -- work done on the specimen over the cycle
  energy_out_mj      REAL,                 -- work the specimen gave back
  hysteresis_mj      REAL,                 -- energy_in - energy_out (the loop's area)
  snapped            INTEGER,              -- springs: 1 when it snapped through and back; NULL for mechanisms
  path_rms_mm        REAL,                 -- mechanisms: RMS of tracked - aligned predicted positions (NULL: not tracked)
  path_max_mm        REAL,                 -- mechanisms: the largest such distance
  handle_force_max_n REAL,                 -- mechanisms: largest |force| while driving the handle
  markers_tracked    INTEGER,              -- mechanisms: markers seen in the cycle (NULL: not tracked)
  PRIMARY KEY (run_id, cycle)
) WITHOUT ROWID;
INSERT INTO cycles_v6(run_id, cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, energy_in_mj,
                      energy_out_mj, hysteresis_mj, snapped)
  SELECT run_id, cycle, t_s, charge_force_n, trigger_force_n, stroke_mm, energy_in_mj, energy_out_mj,
         hysteresis_mj, snapped FROM cycles;
DROP TABLE cycles;
ALTER TABLE cycles_v6 RENAME TO cycles;
)SQL";

// Version 7: calibrations are written. Each records its predictor (model and version), its full scope, its
// state (only an active one is applied), the fit's details and its validation; predictions made again under
// another calibration for stored runs (metabench repredict) go to their own table beside the run's own.
inline constexpr const char* kMigrationV7 = R"SQL(
ALTER TABLE calibrations ADD COLUMN model TEXT NOT NULL DEFAULT '';          -- the predictor, e.g. bit-cell
ALTER TABLE calibrations ADD COLUMN model_version INTEGER NOT NULL DEFAULT 1;
ALTER TABLE calibrations ADD COLUMN batch TEXT NOT NULL DEFAULT '';          -- scope: '' = any
ALTER TABLE calibrations ADD COLUMN state TEXT NOT NULL DEFAULT 'active';    -- active, inactive, retired
ALTER TABLE calibrations ADD COLUMN residual_start REAL;                     -- RMS before the fit (nominal)
ALTER TABLE calibrations ADD COLUMN unit TEXT NOT NULL DEFAULT '';           -- of residual and residual_start
ALTER TABLE calibrations ADD COLUMN fit TEXT NOT NULL DEFAULT '{}';          -- JSON: correlations, unidentified, per run
ALTER TABLE calibrations ADD COLUMN validation TEXT;                         -- JSON: errors on runs not fitted
ALTER TABLE calibrations ADD COLUMN note TEXT NOT NULL DEFAULT '';           -- provenance in words
CREATE INDEX IF NOT EXISTS calibrations_by_scope ON calibrations(cell_type, model, state);
CREATE TABLE IF NOT EXISTS repredictions (
  run_id          INTEGER NOT NULL REFERENCES runs(id),
  calibration_id  INTEGER NOT NULL,         -- the calibration predicted with; 0 = the nominal model
  name            TEXT NOT NULL,            -- as in results
  value           REAL,
  unit            TEXT NOT NULL,
  created_at      TEXT NOT NULL,
  PRIMARY KEY (run_id, calibration_id, name)
);
)SQL";

// Version 8: calibration certificates of the instruments, keyed to the instrument's serial number (so that a
// certificate follows its gauge from bench to bench), and on each run the certificates it was run under and
// the reason given for running without a valid one.
inline constexpr const char* kMigrationV8 = R"SQL(
CREATE TABLE IF NOT EXISTS instrument_certificates (
  id           INTEGER PRIMARY KEY,
  serial       TEXT NOT NULL,               -- the instrument's serial number (reported, or from its config)
  certificate  TEXT NOT NULL,               -- the certificate's number, as the lab wrote it
  device       TEXT NOT NULL,               -- the role it had on the bench when the certificate was added
  driver       TEXT NOT NULL,
  issued       TEXT NOT NULL,               -- YYYY-MM-DD
  due          TEXT NOT NULL,               -- YYYY-MM-DD: valid through this day
  standard     TEXT NOT NULL,               -- iso7500-1, iso376
  class        TEXT NOT NULL,               -- the standard's class, e.g. 1, 0.5, 00
  range_min_n  REAL NOT NULL,               -- the force range the certificate covers
  range_max_n  REAL NOT NULL,
  lab          TEXT NOT NULL DEFAULT '',
  created_at   TEXT NOT NULL,
  UNIQUE (serial, certificate)
);
ALTER TABLE runs ADD COLUMN certificates TEXT;   -- JSON: [{device, serial, certificate, due, ...}] at submission
ALTER TABLE runs ADD COLUMN cert_override TEXT;  -- why the run went ahead without a valid certificate; NULL: it had one
)SQL";

// Lab replication (daemon/lab/replicator.h; README "Many benches"). Kept self-contained so that it can take
// any version number: a change log of the rows the lab database mirrors. Triggers record each insert and
// update of a replicated table while meta 'lab_replication' is 'on' (the daemon turns it on when [lab] is
// configured, backfilling every existing row, and off when it is not); the replicator pushes the log in
// order and prunes what the lab database has confirmed. Raw samples are not logged: they are append-only and
// replicated by (run, seq).
inline constexpr const char* kMigrationLabReplication = R"SQL(
CREATE TABLE IF NOT EXISTS lab_changes (
  id    INTEGER PRIMARY KEY AUTOINCREMENT,  -- the order rows are pushed in
  tbl   TEXT NOT NULL,                      -- specimens, runs, results, events, cycles, calibrations
  key1  INTEGER NOT NULL,                   -- the row's id; results and cycles: its run_id
  key2  INTEGER,                            -- cycles: cycle
  key3  TEXT,                               -- results: name
  key4  TEXT,                               -- results: source
  at    REAL NOT NULL DEFAULT (julianday('now'))  -- when the change was made (for the lag in seconds)
);
CREATE TRIGGER IF NOT EXISTS lab_specimens_insert AFTER INSERT ON specimens
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1) VALUES('specimens', NEW.id); END;
CREATE TRIGGER IF NOT EXISTS lab_specimens_update AFTER UPDATE ON specimens
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1) VALUES('specimens', NEW.id); END;
CREATE TRIGGER IF NOT EXISTS lab_runs_insert AFTER INSERT ON runs
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1) VALUES('runs', NEW.id); END;
CREATE TRIGGER IF NOT EXISTS lab_runs_update AFTER UPDATE ON runs
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1) VALUES('runs', NEW.id); END;
CREATE TRIGGER IF NOT EXISTS lab_calibrations_insert AFTER INSERT ON calibrations
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1) VALUES('calibrations', NEW.id); END;
CREATE TRIGGER IF NOT EXISTS lab_calibrations_update AFTER UPDATE ON calibrations
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1) VALUES('calibrations', NEW.id); END;
CREATE TRIGGER IF NOT EXISTS lab_results_insert AFTER INSERT ON results
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1, key3, key4) VALUES('results', NEW.run_id, NEW.name, NEW.source); END;
CREATE TRIGGER IF NOT EXISTS lab_results_update AFTER UPDATE ON results
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1, key3, key4) VALUES('results', NEW.run_id, NEW.name, NEW.source); END;
CREATE TRIGGER IF NOT EXISTS lab_events_insert AFTER INSERT ON events
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1) VALUES('events', NEW.id); END;
CREATE TRIGGER IF NOT EXISTS lab_cycles_insert AFTER INSERT ON cycles
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1, key2) VALUES('cycles', NEW.run_id, NEW.cycle); END;
CREATE TRIGGER IF NOT EXISTS lab_cycles_update AFTER UPDATE ON cycles
  WHEN (SELECT value FROM meta WHERE key = 'lab_replication') = 'on'
  BEGIN INSERT INTO lab_changes(tbl, key1, key2) VALUES('cycles', NEW.run_id, NEW.cycle); END;
)SQL";

// Version 10: what a bench pulls from the lab database (README "Many benches"). Specimens and calibrations
// registered elsewhere are copied in with their origin (NULL origin_bench: made on this bench) and are never
// pushed back as this bench's own; a label registered on two benches is recorded in lab_conflicts instead of
// being pulled, and the label is then refused where a specimen is named by label.
inline constexpr const char* kMigrationV10 = R"SQL(
ALTER TABLE specimens ADD COLUMN origin_bench TEXT;        -- the [bench] id it was registered on ('lab': lab-wide); NULL: here
ALTER TABLE specimens ADD COLUMN origin_local_id INTEGER;  -- its id on that bench
ALTER TABLE specimens ADD COLUMN global_id INTEGER;        -- its lab-wide id (pulled specimens)
CREATE UNIQUE INDEX IF NOT EXISTS specimens_by_global_id ON specimens(global_id) WHERE global_id IS NOT NULL;
ALTER TABLE calibrations ADD COLUMN origin_bench TEXT;     -- the bench it was fitted on; NULL: here
ALTER TABLE calibrations ADD COLUMN origin_local_id INTEGER;
ALTER TABLE calibrations ADD COLUMN origin_global_id INTEGER;  -- the lab calibration's global_id
ALTER TABLE calibrations ADD COLUMN lab_state TEXT;        -- its lab-wide state as last pulled: active, inactive, retired; NULL: never lab-wide
CREATE UNIQUE INDEX IF NOT EXISTS calibrations_by_origin ON calibrations(origin_bench, origin_local_id)
  WHERE origin_bench IS NOT NULL;
CREATE TABLE IF NOT EXISTS lab_conflicts (
  label            TEXT NOT NULL,
  specimen_id      INTEGER NOT NULL REFERENCES specimens(id),  -- the specimen this bench has under the label
  other_bench      TEXT NOT NULL,                              -- the bench that registered the label too
  other_local_id   INTEGER NOT NULL,
  other_global_id  INTEGER NOT NULL,
  detected_at      TEXT NOT NULL,
  PRIMARY KEY (other_global_id)
);
)SQL";

// Version 11: runs fetched from the lab database (`metabench lab fetch`, README "Many benches"): another
// bench's run copied in whole (source 'lab') with its origin, attached to this bench's copy of its specimen;
// never pushed back as this bench's own. A lab-wide id is one run's only: fetching twice copies once.
inline constexpr const char* kMigrationV11 = R"SQL(
ALTER TABLE runs ADD COLUMN origin_bench TEXT;        -- the [bench] id it ran on; NULL: it ran here
ALTER TABLE runs ADD COLUMN origin_local_id INTEGER;  -- its id on that bench
ALTER TABLE runs ADD COLUMN global_id INTEGER;        -- its lab-wide id
CREATE UNIQUE INDEX IF NOT EXISTS runs_by_global_id ON runs(global_id) WHERE global_id IS NOT NULL;
)SQL";

struct Migration {
  int to_version;
  const char* sql;
};
// Applied in order to a database whose schema_version is below `to_version`.
inline constexpr Migration kMigrations[] = {
    {2, kMigrationV2},   {3, kMigrationV3},  {4, kMigrationV4}, {5, kMigrationV5},
    {6, kMigrationV6},   {7, kMigrationV7},  {8, kMigrationV8}, {9, kMigrationLabReplication},
    {10, kMigrationV10}, {11, kMigrationV11}};

}  // namespace metabench::daemon
