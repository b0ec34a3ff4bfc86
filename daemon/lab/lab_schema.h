// The lab database's schema (PostgreSQL 15 or newer): version 1 and later migrations, created and migrated
// by `metabench lab init|migrate`; documented for users in README.md ("Many benches").
//
// Errors: every function throws LabSchemaError (or PgError from the connection) with a message for the
// operator.
#pragma once

#include <stdexcept>
#include <string>

#include "daemon/lab/pg.h"

namespace metabench::daemon::lab {

inline constexpr int kLabSchemaVersion = 3;  // 2: sharing specimens and calibrations; 3: specimen revisions
inline constexpr int kMinServerVersion = 150000;  // PostgreSQL 15

class LabSchemaError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The schema version the lab database holds; 0 when it has no lab schema yet.
int labSchemaVersion(PgConnection& c);
// Refuses a server older than PostgreSQL 15.
void checkServerVersion(PgConnection& c);
// Refuses a database without the lab schema (run `metabench lab init`), with an older one (run `metabench
// lab migrate`) or with a newer one than this metabench knows. Returns the version.
int checkLabSchema(PgConnection& c);

struct MigrateResult {
  int from_version = 0;
  int to_version = 0;
};
// Creates the schema in a database that has none (init) or brings an older one up to kLabSchemaVersion
// (migrate), in one transaction. `init` refuses a database that has the schema already, `migrate` one
// that has none; both refuse a newer schema and a server older than 15.
// `to_version` below kLabSchemaVersion creates an older schema (tests of `lab migrate`).
MigrateResult initLabSchema(PgConnection& c, int to_version = kLabSchemaVersion);
MigrateResult migrateLabSchema(PgConnection& c);

}  // namespace metabench::daemon::lab
