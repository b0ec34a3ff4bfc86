// A small RAII layer over libpq: a connection, a result, parameterised statements, transactions and COPY.
//
// Threads: a PgConnection is used by one thread at a time. Errors: every call throws PgError with the
// server's or libpq's message; connectionLost() tells a dropped connection from a refused statement.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

struct pg_conn;
struct pg_result;

namespace metabench::daemon::lab {

class PgError : public std::runtime_error {
 public:
  PgError(const std::string& what, std::string sqlstate, bool connection_lost)
      : std::runtime_error(what), sqlstate_(std::move(sqlstate)), connection_lost_(connection_lost) {}
  const std::string& sqlstate() const { return sqlstate_; }  // e.g. 23505; empty when not the server's
  bool connectionLost() const { return connection_lost_; }

 private:
  std::string sqlstate_;
  bool connection_lost_;
};

// A statement's result. Values are text (libpq's text format); isNull tells NULL from "".
class PgResult {
 public:
  explicit PgResult(pg_result* r) : r_(r) {}
  ~PgResult();
  PgResult(PgResult&& other) noexcept : r_(other.r_) { other.r_ = nullptr; }
  PgResult& operator=(PgResult&&) = delete;
  PgResult(const PgResult&) = delete;

  int rows() const;
  int columns() const;
  std::string columnName(int column) const;
  std::string text(int row, int column) const;
  bool isNull(int row, int column) const;
  std::int64_t integer(int row, int column) const;  // throws PgError when the value is not an integer
  double real(int row, int column) const;
  std::int64_t affected() const;  // rows changed by INSERT / UPDATE / DELETE

 private:
  pg_result* r_;
};

// A parameter: a text value or NULL.
using PgParam = std::optional<std::string>;

struct PgConnectOptions {
  std::string url;            // postgresql://...
  std::string password_file;  // libpq passfile; empty: libpq's own (PGPASSFILE, ~/.pgpass)
  double connect_timeout_s = 5;
  // > 0: the session's statement_timeout (sent as options=-c statement_timeout=..., which replaces any
  // `options` in the URL); a statement that runs or waits for a lock longer is cancelled by the server and
  // throws PgError (SQLSTATE 57014). 0: the server's own setting.
  double statement_timeout_s = 0;
};

class PgConnection {
 public:
  // Connects; throws PgError naming the server and the reason (wrong password, no server, no database).
  explicit PgConnection(const PgConnectOptions& options);
  ~PgConnection();
  PgConnection(const PgConnection&) = delete;
  PgConnection& operator=(const PgConnection&) = delete;

  bool ok() const;               // the connection is usable
  int serverVersion() const;     // e.g. 150004 for 15.4
  std::string describe() const;  // user@host:port/db, for messages

  // Runs SQL without parameters (several statements allowed).
  void exec(const std::string& sql);
  // Runs one statement with $1.. parameters; returns its rows.
  PgResult query(const std::string& sql, const std::vector<PgParam>& params = {});

  // COPY table(columns) FROM STDIN in text format: `rows` is the data already escaped (copyEscape),
  // tab-separated, newline-terminated. Returns the rows loaded.
  std::int64_t copyIn(const std::string& copy_sql, const std::string& rows);
  // The same in a stream, so that the server parses one piece while the next is built: beginCopy, then
  // putCopy as often as needed (whole rows or not), then endCopy, which returns the rows loaded. A failure
  // anywhere throws; the COPY is then void, and so is the transaction it is in.
  void beginCopy(const std::string& copy_sql);
  void putCopy(const char* data, std::size_t size);
  std::int64_t endCopy();

 private:
  [[noreturn]] void fail(const std::string& what, pg_result* r = nullptr);
  pg_conn* c_ = nullptr;
};

// Escapes a value for COPY's text format (backslash, tab, newline, carriage return).
std::string copyEscape(const std::string& value);

// BEGIN on construction; ROLLBACK on destruction unless commit() was called. A failed ROLLBACK (the
// connection is gone) is ignored: the server rolls back on its own.
class PgTransaction {
 public:
  explicit PgTransaction(PgConnection& c);
  ~PgTransaction();
  void commit();

 private:
  PgConnection& c_;
  bool done_ = false;
};

}  // namespace metabench::daemon::lab
