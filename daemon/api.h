// The local HTTP/JSON API of metabenchd (documented in README.md "API").
//
// Reads are open to local clients; every mutating request (POST) needs "Authorization: Bearer <token>",
// with the token the daemon writes at start to a file only its user can read. Errors are JSON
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
  // Every request, GETs included, needs the token (for a listen address beyond loopback). Call before
  // serve().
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
