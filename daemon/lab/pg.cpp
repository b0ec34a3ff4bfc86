// The libpq wrapper (daemon/lab/pg.h).
#include "daemon/lab/pg.h"

#include <libpq-fe.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>

namespace metabench::daemon::lab {

namespace {

std::string trimmed(const char* message) {
  std::string s = message ? message : "";
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

}  // namespace

PgResult::~PgResult() {
  if (r_) PQclear(r_);
}
int PgResult::rows() const {
  return PQntuples(r_);
}
int PgResult::columns() const {
  return PQnfields(r_);
}
std::string PgResult::columnName(int column) const {
  return PQfname(r_, column);
}
std::string PgResult::text(int row, int column) const {
  return PQgetvalue(r_, row, column);
}
bool PgResult::isNull(int row, int column) const {
  return PQgetisnull(r_, row, column) != 0;
}
std::int64_t PgResult::integer(int row, int column) const {
  const char* v = PQgetvalue(r_, row, column);
  char* end = nullptr;
  errno = 0;
  long long x = std::strtoll(v, &end, 10);
  if (errno != 0 || end == v || *end != '\0')
    throw PgError(std::string("expected an integer in column '") + PQfname(r_, column) + "', got '" + v + "'",
                  "", false);
  return x;
}
double PgResult::real(int row, int column) const {
  return std::strtod(PQgetvalue(r_, row, column), nullptr);
}
std::int64_t PgResult::affected() const {
  const char* n = PQcmdTuples(r_);
  return n && *n ? std::strtoll(n, nullptr, 10) : 0;
}

PgConnection::PgConnection(const PgConnectOptions& options) {
  const std::string timeout = std::to_string(static_cast<int>(options.connect_timeout_s + 0.5));
  // Over TCP a lab server that vanishes (a cut cable, a half-open connection) is noticed by the kernel: idle
  // probes after 10 s, and unacknowledged data given up after 30 s, so that no call waits on it for ever.
  std::vector<const char*> keys = {"dbname",           "connect_timeout", "application_name",
                                   "keepalives",       "keepalives_idle", "keepalives_interval",
                                   "keepalives_count", "tcp_user_timeout"};
  std::vector<const char*> values = {
      options.url.c_str(), timeout.c_str(), "metabench", "1", "10", "5", "3", "30000"};
  const std::string session_options =
      "-c statement_timeout=" +
      std::to_string(static_cast<long long>(options.statement_timeout_s * 1000 + 0.5));
  if (options.statement_timeout_s > 0) {
    keys.push_back("options");
    values.push_back(session_options.c_str());
  }
  if (!options.password_file.empty()) {
    keys.push_back("passfile");
    values.push_back(options.password_file.c_str());
  }
  keys.push_back(nullptr);
  values.push_back(nullptr);
  // expand_dbname = 1: the URL in "dbname" is parsed as a connection string; the keys after it add to it.
  c_ = PQconnectdbParams(keys.data(), values.data(), 1);
  if (!c_) throw PgError("cannot connect to the lab database: out of memory", "", true);
  if (PQstatus(c_) != CONNECTION_OK) {
    std::string why = trimmed(PQerrorMessage(c_));
    PQfinish(c_);
    c_ = nullptr;
    throw PgError("cannot connect to the lab database " + options.url + ": " + why, "", true);
  }
}

PgConnection::~PgConnection() {
  if (c_) PQfinish(c_);
}

bool PgConnection::ok() const {
  return c_ && PQstatus(c_) == CONNECTION_OK;
}
int PgConnection::serverVersion() const {
  return PQserverVersion(c_);
}
std::string PgConnection::describe() const {
  std::string host = PQhost(c_) ? PQhost(c_) : "";
  return std::string(PQuser(c_)) + "@" + host + ":" + PQport(c_) + "/" + PQdb(c_);
}

void PgConnection::fail(const std::string& what, pg_result* r) {
  std::string state, message;
  if (r) {
    const char* s = PQresultErrorField(r, PG_DIAG_SQLSTATE);
    state = s ? s : "";
    message = trimmed(PQresultErrorMessage(r));
    PQclear(r);
  }
  if (message.empty()) message = trimmed(PQerrorMessage(c_));
  const bool lost = PQstatus(c_) != CONNECTION_OK || state.rfind("08", 0) == 0 || state.rfind("57P", 0) == 0;
  throw PgError(what + ": " + message, state, lost);
}

void PgConnection::exec(const std::string& sql) {
  pg_result* r = PQexec(c_, sql.c_str());
  const auto status = PQresultStatus(r);
  if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) fail("lab database", r);
  PQclear(r);
}

PgResult PgConnection::query(const std::string& sql, const std::vector<PgParam>& params) {
  std::vector<const char*> values;
  values.reserve(params.size());
  for (const auto& p : params) values.push_back(p ? p->c_str() : nullptr);
  pg_result* r = PQexecParams(c_, sql.c_str(), static_cast<int>(values.size()), nullptr, values.data(),
                              nullptr, nullptr, 0);
  const auto status = PQresultStatus(r);
  if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) fail("lab database", r);
  return PgResult(r);
}

std::int64_t PgConnection::copyIn(const std::string& copy_sql, const std::string& rows) {
  beginCopy(copy_sql);
  putCopy(rows.data(), rows.size());
  return endCopy();
}

void PgConnection::beginCopy(const std::string& copy_sql) {
  pg_result* r = PQexec(c_, copy_sql.c_str());
  if (PQresultStatus(r) != PGRES_COPY_IN) fail("lab database: " + copy_sql, r);
  PQclear(r);
}

void PgConnection::putCopy(const char* data, std::size_t size) {
  // Handed over in pieces so that libpq's buffer stays small.
  constexpr std::size_t kPiece = 1 << 20;
  for (std::size_t at = 0; at < size; at += kPiece) {
    const std::size_t n = std::min(kPiece, size - at);
    if (PQputCopyData(c_, data + at, static_cast<int>(n)) != 1) fail("lab database: COPY data");
  }
}

std::int64_t PgConnection::endCopy() {
  if (PQputCopyEnd(c_, nullptr) != 1) fail("lab database: COPY end");
  std::int64_t loaded = 0;
  pg_result* failed = nullptr;
  pg_result* r;
  while ((r = PQgetResult(c_)) != nullptr) {
    if (PQresultStatus(r) != PGRES_COMMAND_OK) {
      if (failed) PQclear(failed);
      failed = r;
      continue;
    }
    const char* n = PQcmdTuples(r);
    loaded += n && *n ? std::strtoll(n, nullptr, 10) : 0;
    PQclear(r);
  }
  if (failed) fail("lab database: COPY", failed);
  return loaded;
}

std::string copyEscape(const std::string& value) {
  std::string out;
  out.reserve(value.size());
  for (char c : value) {
    switch (c) {
      case '\\': out += "\\\\"; break;
      case '\t': out += "\\t"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      default: out += c;
    }
  }
  return out;
}

PgTransaction::PgTransaction(PgConnection& c) : c_(c) {
  c_.exec("BEGIN");
}
PgTransaction::~PgTransaction() {
  if (done_) return;
  try {
    if (c_.ok()) c_.exec("ROLLBACK");
  } catch (const PgError&) {
    // The connection went away: the server has rolled back already.
  }
}
void PgTransaction::commit() {
  c_.exec("COMMIT");
  done_ = true;
}

}  // namespace metabench::daemon::lab
