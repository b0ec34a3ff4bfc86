// A small client of metabenchd's HTTP API with timeouts and readable errors.
#pragma once

#include <cstdint>
#include <iostream>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/cli/commands.h"

namespace metabench::cli {

// An error to show the user; `exit_code` is what the command returns (1 refused or failed, 2 bad input, 3
// unreachable daemon, 4 no token).
class CliError : public std::runtime_error {
 public:
  CliError(const std::string& message, int exit_code = 1)
      : std::runtime_error(message), exit_code_(exit_code) {}
  int exitCode() const { return exit_code_; }

 private:
  int exit_code_;
};

// The token file of metabenchd run as the system service (config/systemd/metabenchd.service: StateDirectory
// metabench, mode 0640 for the metabench group).
inline constexpr const char* kServiceTokenFile = "/var/lib/metabench/token";

// The token of the first readable file of `candidates` (empty entries skipped), and that file; ("", "")
// when none can be read. README "Command line" gives the order the client tries.
std::pair<std::string, std::string> readFirstToken(const std::vector<std::string>& candidates);

// Percent-encodes `text` for a URL path or query (letters, digits, -_.~/ stay).
std::string urlEncode(const std::string& text);

// Runs a command's `body`: a CliError becomes its message on stderr (and {"error": ...} on stdout with
// --json) and the command's exit code.
template <class F>
void guarded(Context& ctx, F&& body) {
  try {
    body();
  } catch (const CliError& e) {
    if (ctx.json) std::cout << nlohmann::json{{"error", e.what()}}.dump() << std::endl;
    std::cerr << "metabench: " << e.what() << "\n";
    ctx.exit_code = e.exitCode();
  }
}

class Client {
 public:
  explicit Client(const Context& ctx);
  // GET / POST a JSON endpoint (path below /api/v1). Throws CliError with the daemon's message on 4xx/5xx.
  nlohmann::json get(const std::string& path, double timeout_s = 30);
  nlohmann::json post(const std::string& path, const nlohmann::json& body, double timeout_s = 30);
  std::string getText(const std::string& path, double timeout_s = 300);
  // POSTs a body that is not JSON (a CSV import); the answer is JSON.
  nlohmann::json postText(const std::string& path, const std::string& body, const std::string& content_type,
                          double timeout_s = 300);

 private:
  std::string token();
  // "Bearer TOKEN" for reads once the token is known (the user named its file, or a daemon did), else "".
  std::string readAuthorization();
  // After a read without the token answered 401: takes the token file a loopback daemon names in its reply.
  // True when the read is worth repeating with the token.
  bool learnTokenFile(int status, const std::string& body);
  // Throws CliError (exit 4) for a 401 on a read without a token file.
  void explainUnauthorisedRead(int status);
  std::string host_;
  int port_ = 0;
  std::string base_;
  std::string token_file_;
  bool token_given_ = false;  // the user named the token file (--token-file, METABENCH_TOKEN_FILE)
  std::string token_;
};

// Waits for run `id` to end, with the progress line unless --json (`run --wait`, `resume --wait`,
// `calibrate-frame`), and returns its final record. Ctrl-C does not stop the bench: on a terminal the user is
// asked whether to abort the run (then it waits for the abort to end it); otherwise, or on "no", the run is
// left on the bench, the command's exit code becomes 130 and the answer is nullopt. Throws CliError.
std::optional<nlohmann::json> followRun(Context& ctx, Client& client, std::int64_t id);

}  // namespace metabench::cli
