// The lab database's schema and its migrations (daemon/lab/lab_schema.h).
#include "daemon/lab/lab_schema.h"

#include <algorithm>
#include <string>

namespace metabench::daemon::lab {

namespace {

// Version 1. Every replicated row is keyed by (bench, local id): the bench's [bench] id and the row's id in
// that bench's SQLite database, so that pushing a row again is an upsert, never a second row. Specimens and
// runs also get a lab-wide integer `global_id`. Columns mirror the bench tables (README "Database schema");
// JSON text becomes jsonb and ISO times timestamptz.
constexpr const char* kLabSchemaV1 = R"SQL(
CREATE TABLE lab_meta (
  key   text PRIMARY KEY,
  value text NOT NULL
);
CREATE TABLE benches (
  bench          text PRIMARY KEY,            -- [bench] id
  name           text NOT NULL DEFAULT '',    -- [bench] name
  instance       text NOT NULL,               -- the bench database's own id: a second database with the same bench id is refused
  schema_version integer,                     -- the bench database's schema version
  first_seen     timestamptz NOT NULL DEFAULT now(),
  last_seen      timestamptz                  -- last successful push
);
CREATE TABLE specimens (
  bench      text NOT NULL,
  local_id   bigint NOT NULL,
  global_id  bigint GENERATED ALWAYS AS IDENTITY UNIQUE,
  label      text NOT NULL,
  cell_type  text NOT NULL,
  model      text NOT NULL,
  params     jsonb NOT NULL,
  material   text NOT NULL DEFAULT '',
  printer    text NOT NULL DEFAULT '',
  batch      text NOT NULL DEFAULT '',
  notes      text NOT NULL DEFAULT '',
  design     text,
  created_at timestamptz NOT NULL,
  PRIMARY KEY (bench, local_id)
);
CREATE INDEX specimens_by_batch ON specimens(batch);
CREATE TABLE runs (
  bench             text NOT NULL,
  local_id          bigint NOT NULL,
  global_id         bigint GENERATED ALWAYS AS IDENTITY UNIQUE,
  specimen_local_id bigint NOT NULL,          -- specimens(bench, local_id) of the same bench
  method            text NOT NULL,
  method_params     jsonb NOT NULL,           -- frozen at submission
  bench_config      text NOT NULL,            -- the bench config file text, frozen at submission
  plan              jsonb NOT NULL,
  state             text NOT NULL,            -- queued, running, completed, aborted, failed, interrupted
  error             text NOT NULL DEFAULT '',
  stop_reason       text,
  checkpoint        jsonb,
  calibration_local_id bigint,                -- calibrations(bench, local_id) of the same bench
  source            text NOT NULL DEFAULT 'bench',
  source_file       jsonb,
  created_at        timestamptz NOT NULL,
  started_at        timestamptz,
  ended_at          timestamptz,
  sample_count      bigint NOT NULL DEFAULT 0,
  PRIMARY KEY (bench, local_id)
);
CREATE INDEX runs_by_specimen ON runs(bench, specimen_local_id);
CREATE INDEX runs_by_state ON runs(state);
CREATE TABLE results (
  bench        text NOT NULL,
  run_local_id bigint NOT NULL,
  name         text NOT NULL,
  source       text NOT NULL,                 -- measured, predicted, sim_truth
  value        double precision,
  unit         text NOT NULL,
  PRIMARY KEY (bench, run_local_id, name, source)
);
CREATE TABLE events (
  bench        text NOT NULL,
  local_id     bigint NOT NULL,
  run_local_id bigint NOT NULL,
  t_s          double precision NOT NULL,
  kind         text NOT NULL,
  detail       text NOT NULL DEFAULT '',
  PRIMARY KEY (bench, local_id)
);
CREATE INDEX events_by_run ON events(bench, run_local_id);
CREATE TABLE cycles (
  bench              text NOT NULL,
  run_local_id       bigint NOT NULL,
  cycle              integer NOT NULL,
  t_s                double precision NOT NULL,
  charge_force_n     double precision,
  trigger_force_n    double precision,
  stroke_mm          double precision,
  energy_in_mj       double precision,
  energy_out_mj      double precision,
  hysteresis_mj      double precision,
  snapped            integer,
  path_rms_mm        double precision,
  path_max_mm        double precision,
  handle_force_max_n double precision,
  markers_tracked    integer,
  PRIMARY KEY (bench, run_local_id, cycle)
);
CREATE TABLE calibrations (
  bench          text NOT NULL,
  local_id       bigint NOT NULL,
  cell_type      text NOT NULL,
  model          text NOT NULL DEFAULT '',
  model_version  integer NOT NULL DEFAULT 1,
  material       text NOT NULL DEFAULT '',
  printer        text NOT NULL DEFAULT '',
  batch          text NOT NULL DEFAULT '',
  state          text NOT NULL,               -- active, inactive, retired (on its bench)
  params         jsonb NOT NULL,
  residual       double precision,
  residual_start double precision,
  unit           text NOT NULL DEFAULT '',
  runs           jsonb NOT NULL,              -- local run ids of the same bench
  supersedes     bigint,
  fit            jsonb NOT NULL DEFAULT '{}',
  validation     jsonb,
  note           text NOT NULL DEFAULT '',
  created_at     timestamptz NOT NULL,
  PRIMARY KEY (bench, local_id)
);
-- Raw samples, with [lab] samples = "all" only; bulk-loaded with COPY.
CREATE TABLE samples (
  bench         text NOT NULL,
  run_local_id  bigint NOT NULL,
  seq           bigint NOT NULL,
  t_s           double precision NOT NULL,
  position_mm   double precision NOT NULL,
  force_n       double precision NOT NULL,
  deflection_mm double precision NOT NULL,
  cycle         integer NOT NULL,
  phase         smallint NOT NULL,
  discarded     boolean NOT NULL DEFAULT false,
  PRIMARY KEY (bench, run_local_id, seq)
);
-- Where each bench's replication stands, written in the same transaction as the rows it covers: a row is
-- pushed once even when the connection, the server or the bench fails between two pushes.
CREATE TABLE replication_cursors (
  bench      text NOT NULL,
  stream     text NOT NULL,                   -- 'changes': the bench's change log (every table but samples)
  position   bigint NOT NULL,                 -- the last local change id pushed
  updated_at timestamptz NOT NULL DEFAULT now(),
  PRIMARY KEY (bench, stream)
);
CREATE TABLE sample_cursors (
  bench        text NOT NULL,
  run_local_id bigint NOT NULL,
  last_seq     bigint NOT NULL,               -- samples up to this seq of the run are in `samples`
  updated_at   timestamptz NOT NULL DEFAULT now(),
  PRIMARY KEY (bench, run_local_id)
);

-- Every run with its specimen: the lab-wide list (`metabench lab runs`).
CREATE VIEW lab_runs AS
  SELECT r.global_id, r.bench, r.local_id, r.method, r.state, r.stop_reason, r.source, r.created_at,
         r.started_at, r.ended_at, r.sample_count, s.global_id AS specimen_global_id,
         s.local_id AS specimen_local_id, s.label, s.cell_type, s.model, s.material, s.printer, s.batch
  FROM runs r LEFT JOIN specimens s ON s.bench = r.bench AND s.local_id = r.specimen_local_id;
-- The newest completed run's value of each quantity and source, per specimen.
CREATE VIEW latest_results AS
  SELECT DISTINCT ON (s.global_id, res.name, res.source)
         s.global_id AS specimen_global_id, s.bench, s.label, s.batch, res.name, res.source, res.value,
         res.unit, r.global_id AS run_global_id, r.local_id AS run_local_id, r.ended_at
  FROM results res
  JOIN runs r ON r.bench = res.bench AND r.local_id = res.run_local_id
  JOIN specimens s ON s.bench = r.bench AND s.local_id = r.specimen_local_id
  WHERE r.state = 'completed'
  ORDER BY s.global_id, res.name, res.source, r.ended_at DESC NULLS LAST, r.global_id DESC;
-- Runs per print batch, over every bench.
CREATE VIEW runs_per_batch AS
  SELECT s.batch, count(*) AS runs, count(*) FILTER (WHERE r.state = 'completed') AS completed,
         count(DISTINCT s.global_id) AS specimens, array_agg(DISTINCT r.bench ORDER BY r.bench) AS benches,
         min(r.created_at) AS first_run, max(r.ended_at) AS last_ended
  FROM runs r JOIN specimens s ON s.bench = r.bench AND s.local_id = r.specimen_local_id
  GROUP BY s.batch;
-- Every bench with what it is running or has queued now (NULL run columns: idle), and its last push.
CREATE VIEW bench_current_runs AS
  SELECT b.bench, b.name, b.last_seen, r.global_id AS run_global_id, r.local_id AS run_local_id, r.method,
         r.state, r.started_at, s.label, s.batch
  FROM benches b
  LEFT JOIN runs r ON r.bench = b.bench AND r.state IN ('running', 'queued')
  LEFT JOIN specimens s ON s.bench = r.bench AND s.local_id = r.specimen_local_id;
)SQL";

// Version 2: sharing across benches. A run names its specimen by lab-wide id (`specimen_global_id`), so that
// a run on a specimen pulled from another bench joins the specimen's own row; calibrations get a lab-wide id
// and a lab-wide state (`lab_state`, set by `calibration activate|retire --lab`, never by a push); the views
// join runs to specimens by global id, and `lab_conflicts` lists labels registered on more than one bench.
constexpr const char* kLabSchemaV2 = R"SQL(
ALTER TABLE runs ADD COLUMN specimen_global_id bigint;
UPDATE runs r SET specimen_global_id = s.global_id FROM specimens s
  WHERE s.bench = r.bench AND s.local_id = r.specimen_local_id;
CREATE INDEX runs_by_specimen_global_id ON runs(specimen_global_id);
ALTER TABLE calibrations ADD COLUMN global_id bigint GENERATED ALWAYS AS IDENTITY UNIQUE;
ALTER TABLE calibrations ADD COLUMN lab_state text;   -- active, inactive, retired lab-wide; NULL: never lab-wide
ALTER TABLE calibrations ADD COLUMN lab_state_at timestamptz;
CREATE INDEX specimens_by_label ON specimens(label);

DROP VIEW lab_runs;
DROP VIEW latest_results;
DROP VIEW runs_per_batch;
DROP VIEW bench_current_runs;
CREATE VIEW lab_runs AS
  SELECT r.global_id, r.bench, r.local_id, r.method, r.state, r.stop_reason, r.source, r.created_at,
         r.started_at, r.ended_at, r.sample_count, s.global_id AS specimen_global_id,
         r.specimen_local_id, s.label, s.cell_type, s.model, s.material, s.printer, s.batch,
         s.bench AS specimen_bench
  FROM runs r LEFT JOIN specimens s ON s.global_id = r.specimen_global_id;
CREATE VIEW latest_results AS
  SELECT DISTINCT ON (s.global_id, res.name, res.source)
         s.global_id AS specimen_global_id, s.bench, s.label, s.batch, res.name, res.source, res.value,
         res.unit, r.global_id AS run_global_id, r.local_id AS run_local_id, r.ended_at,
         r.bench AS run_bench
  FROM results res
  JOIN runs r ON r.bench = res.bench AND r.local_id = res.run_local_id
  JOIN specimens s ON s.global_id = r.specimen_global_id
  WHERE r.state = 'completed'
  ORDER BY s.global_id, res.name, res.source, r.ended_at DESC NULLS LAST, r.global_id DESC;
CREATE VIEW runs_per_batch AS
  SELECT s.batch, count(*) AS runs, count(*) FILTER (WHERE r.state = 'completed') AS completed,
         count(DISTINCT s.global_id) AS specimens, array_agg(DISTINCT r.bench ORDER BY r.bench) AS benches,
         min(r.created_at) AS first_run, max(r.ended_at) AS last_ended
  FROM runs r JOIN specimens s ON s.global_id = r.specimen_global_id
  GROUP BY s.batch;
CREATE VIEW bench_current_runs AS
  SELECT b.bench, b.name, b.last_seen, r.global_id AS run_global_id, r.local_id AS run_local_id, r.method,
         r.state, r.started_at, s.label, s.batch
  FROM benches b
  LEFT JOIN runs r ON r.bench = b.bench AND r.state IN ('running', 'queued')
  LEFT JOIN specimens s ON s.global_id = r.specimen_global_id;
-- Labels registered on more than one bench (or lab-wide and on a bench): one row per label.
CREATE VIEW lab_conflicts AS
  SELECT label, count(*) AS specimens, array_agg(bench ORDER BY global_id) AS benches,
         array_agg(local_id ORDER BY global_id) AS local_ids, array_agg(global_id ORDER BY global_id) AS global_ids
  FROM specimens GROUP BY label HAVING count(*) > 1;
-- Every calibration that is or was lab-wide.
CREATE VIEW lab_calibrations AS
  SELECT global_id, bench, local_id, cell_type, model, model_version, material, printer, batch, lab_state,
         lab_state_at, state AS bench_state, residual, unit, created_at, note
  FROM calibrations WHERE lab_state IS NOT NULL;
)SQL";

// Version 3: specimens edited on their bench reach the others. Every specimen row gets a lab-wide
// `revision`, taken from one sequence whenever the row is inserted or changes, and `updated_at`; a bench
// pulls the rows whose revision is above its cursor. The revision is handed out under a transaction-wide
// advisory lock, so that revisions become visible in the order they were taken: a puller that has seen
// revision N has seen every revision below it, whichever bench's transaction wrote it.
constexpr const char* kLabSchemaV3 = R"SQL(
CREATE SEQUENCE specimen_revisions;
ALTER TABLE specimens ADD COLUMN revision bigint;
ALTER TABLE specimens ADD COLUMN updated_at timestamptz;
UPDATE specimens s SET revision = o.n, updated_at = s.created_at
  FROM (SELECT bench, local_id, row_number() OVER (ORDER BY global_id) AS n FROM specimens) o
  WHERE o.bench = s.bench AND o.local_id = s.local_id;
SELECT setval('specimen_revisions', coalesce((SELECT max(revision) FROM specimens), 0) + 1, false);
ALTER TABLE specimens ALTER COLUMN revision SET NOT NULL;
ALTER TABLE specimens ALTER COLUMN updated_at SET NOT NULL;
CREATE UNIQUE INDEX specimens_by_revision ON specimens(revision);
CREATE FUNCTION specimens_revise() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  IF TG_OP = 'UPDATE' AND NEW IS NOT DISTINCT FROM OLD THEN
    RETURN NEW;  -- a push of an unchanged row: nothing for the other benches to pull
  END IF;
  PERFORM pg_advisory_xact_lock(7143704);
  NEW.revision := nextval('specimen_revisions');
  NEW.updated_at := now();
  RETURN NEW;
END $$;
CREATE TRIGGER specimens_revise BEFORE INSERT OR UPDATE ON specimens
  FOR EACH ROW EXECUTE FUNCTION specimens_revise();
)SQL";

struct LabMigration {
  int to_version;
  const char* sql;
};
// The schema versions in order: version 1 creates everything; later ones migrate from the one before.
constexpr LabMigration kLabMigrations[] = {{1, kLabSchemaV1}, {2, kLabSchemaV2}, {3, kLabSchemaV3}};

MigrateResult apply(PgConnection& c, bool init, int to_version = kLabSchemaVersion) {
  checkServerVersion(c);
  PgTransaction tx(c);
  // One migrator at a time: a second `lab migrate` waits for the first, then finds nothing to do.
  c.exec("SELECT pg_advisory_xact_lock(7143701)");
  const int from = labSchemaVersion(c);
  if (from > kLabSchemaVersion)
    throw LabSchemaError("the lab database has schema version " + std::to_string(from) +
                         ", newer than this metabench knows (" + std::to_string(kLabSchemaVersion) +
                         "); upgrade metabench");
  if (init && from > 0)
    throw LabSchemaError("the lab database has the lab schema already (version " + std::to_string(from) +
                         "); `metabench lab migrate` brings it up to date");
  if (!init && from == 0)
    throw LabSchemaError("the lab database has no lab schema; create it with `metabench lab init`");
  for (const auto& m : kLabMigrations) {
    if (m.to_version <= from || m.to_version > to_version) continue;
    c.exec(m.sql);
  }
  const int to = std::max(from, to_version);
  c.query(
      "INSERT INTO lab_meta(key, value) VALUES('schema_version', $1) "
      "ON CONFLICT (key) DO UPDATE SET value = excluded.value",
      {std::to_string(to)});
  tx.commit();
  return {from, to};
}

}  // namespace

int labSchemaVersion(PgConnection& c) {
  auto has = c.query("SELECT to_regclass('lab_meta') IS NOT NULL");
  if (has.text(0, 0) != "t") return 0;
  auto v = c.query("SELECT value FROM lab_meta WHERE key = 'schema_version'");
  if (v.rows() == 0) return 0;
  try {
    return std::stoi(v.text(0, 0));
  } catch (const std::exception&) {
    throw LabSchemaError("the lab database's lab_meta schema_version is not a number: '" + v.text(0, 0) +
                         "'");
  }
}

void checkServerVersion(PgConnection& c) {
  const int v = c.serverVersion();
  if (v < kMinServerVersion)
    throw LabSchemaError("the lab server runs PostgreSQL " + std::to_string(v / 10000) + "." +
                         std::to_string(v % 10000) + "; metabench needs PostgreSQL 15 or newer");
}

int checkLabSchema(PgConnection& c) {
  checkServerVersion(c);
  const int v = labSchemaVersion(c);
  if (v == 0) throw LabSchemaError("the lab database has no lab schema; create it with `metabench lab init`");
  if (v > kLabSchemaVersion)
    throw LabSchemaError("the lab database has schema version " + std::to_string(v) +
                         ", newer than this metabench knows (" + std::to_string(kLabSchemaVersion) +
                         "); upgrade metabench");
  if (v < kLabSchemaVersion)
    throw LabSchemaError("the lab database has schema version " + std::to_string(v) + " and this metabench " +
                         std::to_string(kLabSchemaVersion) + "; run `metabench lab migrate`");
  return v;
}

MigrateResult initLabSchema(PgConnection& c, int to_version) {
  if (to_version < 1 || to_version > kLabSchemaVersion)
    throw LabSchemaError("no lab schema version " + std::to_string(to_version));
  return apply(c, true, to_version);
}
MigrateResult migrateLabSchema(PgConnection& c) {
  return apply(c, false);
}

}  // namespace metabench::daemon::lab
