// The local HTTP/JSON API of metabenchd (documented in README.md "API").
//
// Every request needs "Authorization: Bearer <token>", with the token the daemon writes at start to a file
// only its user can read, or the session cookie of the dashboard (daemon/web, README "Dashboard"), whose
// POSTs also carry its CSRF token; a Host header that does not name the daemon is refused. Errors are JSON
// {"error": {"code": "...", "message": "..."}} with a 4xx status (5xx only for internal faults).
#pragma once

#include <memory>
#include <string>

#include "daemon/service.h"

namespace metabench::daemon {

class ApiServer {
 public:
  ApiServer(Service& service, std::string token, std::string token_file);
  ~ApiServer();
  // Binds host:port; throws std::runtime_error when the address cannot be bound. Port 0 picks a free port.
  int bind(const std::string& host, int port);
  // A listen address beyond loopback: token requests may name any Host, and a 401 does not say where the
  // token file is. Call before serve().
  void requireTokenForReads(bool required);
  // Serves until stop(); blocks.
  void serve();
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// True for localhost, 127.0.0.0/8 and ::1.
bool isLoopbackHost(const std::string& host);

// A fresh random token (128 bits, hex).
std::string newToken();
// Writes `token` to `path` with mode 0600, or 0640 with `group_readable` (the service's token, read by the
// members of its group), atomically: a new file renamed over the old. Throws std::runtime_error.
void writeTokenFile(const std::string& path, const std::string& token, bool group_readable = false);

}  // namespace metabench::daemon
