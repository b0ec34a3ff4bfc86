// HTTP client of the daemon API.
#include "daemon/cli/client.h"

#include <cctype>
#include <cstdio>
#include <fstream>

#include <httplib.h>

namespace metabench::cli {

namespace {

void parseUrl(const std::string& url, std::string& host, int& port) {
  std::string rest = url;
  const std::string scheme = "http://";
  if (rest.compare(0, scheme.size(), scheme) == 0)
    rest = rest.substr(scheme.size());
  else if (rest.find("://") != std::string::npos)
    throw CliError("only http:// servers are supported: " + url, 2);
  while (!rest.empty() && rest.back() == '/') rest.pop_back();
  auto colon = rest.rfind(':');
  if (colon == std::string::npos) {
    host = rest;
    port = 80;
    return;
  }
  host = rest.substr(0, colon);
  try {
    port = std::stoi(rest.substr(colon + 1));
  } catch (const std::exception&) {
    throw CliError("bad server address '" + url + "' (expected http://HOST:PORT)", 2);
  }
}

httplib::Headers readHeaders(const std::string& authorization) {
  if (authorization.empty()) return {};
  return {{"Authorization", authorization}};
}

// The exit code for a refusal (README "Command line"): 2 for bad input, 4 for a missing or wrong token,
// 1 for anything refused or failed.
int exitCodeFor(int status, const std::string& code) {
  if (status == 401) return 4;
  if (status == 400 || status == 413 || status == 414 || status == 415) return 2;
  if (code == "bad-parameter" || code == "bad-input" || code == "unknown-method" || code == "unsupported")
    return 2;
  return 1;
}

const char* statusText(int status) {
  switch (status) {
    case 400: return "bad request";
    case 401: return "unauthorised";
    case 404: return "not found";
    case 405: return "method not allowed";
    case 408: return "request timeout";
    case 413: return "request body too large";
    case 414: return "request URI too long";
    case 415: return "unsupported content type";
    case 422: return "refused";
    case 500: return "internal error of the daemon";
    case 503: return "daemon busy";
    default: return "error";
  }
}

nlohmann::json decode(const httplib::Result& res, const std::string& what, const std::string& base) {
  if (!res) {
    throw CliError("cannot reach metabenchd at " + base + " (" + httplib::to_string(res.error()) +
                       "); is it running? Set METABENCH_SERVER or --server.",
                   3);
  }
  const int status = res->status;
  nlohmann::json body = nlohmann::json::parse(res->body, nullptr, false);
  if (status >= 400) {
    std::string code, message;
    if (body.is_object() && body.contains("error") && body["error"].is_object()) {
      code = body["error"].value("code", "");
      message = body["error"].value("message", "");
    }
    if (message.empty()) {
      // No JSON error from the daemon (a proxy, another server on the port, a cut-off reply): say so.
      std::string snippet = res->body.substr(0, 200);
      message = what + ": HTTP " + std::to_string(status) + " (" + statusText(status) + ")" +
                (snippet.empty() ? " with an empty reply" : ": " + snippet);
    }
    throw CliError(message, exitCodeFor(status, code));
  }
  if (body.is_discarded()) {
    throw CliError(what + ": the daemon sent a reply that is not JSON" +
                   (res->body.empty() ? std::string(" (an empty body)") : std::string()));
  }
  return body;
}

}  // namespace

Client::Client(const Context& ctx)
    : base_(ctx.server), token_file_(ctx.token_file), token_given_(!ctx.token_file.empty()) {
  parseUrl(ctx.server, host_, port_);
}

std::string Client::readAuthorization() {
  // Every request needs the token: send it once it is known. Before that, a loopback daemon's 401 says where
  // its token file is (learnTokenFile); a daemon listening beyond loopback does not.
  return token_given_ || !token_.empty() ? "Bearer " + token() : std::string();
}

bool Client::learnTokenFile(int status, const std::string& body) {
  if (status != 401 || token_given_ || !token_.empty()) return false;
  auto reply = nlohmann::json::parse(body, nullptr, false);
  if (!reply.is_object() || !reply.contains("error") || !reply["error"].is_object()) return false;
  const auto& error = reply["error"];
  if (!error.contains("token_file") || !error["token_file"].is_string()) return false;
  token_file_ = error["token_file"].get<std::string>();
  token();  // reads it, or says why it cannot (exit 4)
  return true;
}

void Client::explainUnauthorisedRead(int status) {
  if (status == 401 && !token_given_ && token_.empty()) {
    throw CliError(
        "metabenchd at " + base_ +
            " requires the API token for every request (it listens beyond loopback); give --token-file or "
            "METABENCH_TOKEN_FILE",
        4);
  }
}

std::pair<std::string, std::string> readFirstToken(const std::vector<std::string>& candidates) {
  for (const auto& path : candidates) {
    if (path.empty()) continue;
    std::ifstream in(path);
    std::string token;
    if (in && (in >> token)) return {token, path};
  }
  return {"", ""};
}

std::string Client::token() {
  if (!token_.empty()) return token_;
  // The order of README "Command line": the file named (--token-file, METABENCH_TOKEN_FILE) and nothing
  // else; otherwise the file the daemon names (a loopback daemon's 401 names it, see learnTokenFile), then
  // the system service's.
  std::vector<std::string> candidates;
  if (token_given_) {
    candidates = {token_file_};
  } else {
    if (token_file_.empty()) {
      auto status = get("/status", 10);
      if (!token_.empty()) return token_;
      token_file_ = status.value("token_file", "");
    }
    candidates = {token_file_, kServiceTokenFile};
  }
  auto [token, path] = readFirstToken(candidates);
  if (token.empty()) {
    std::string tried;
    for (const auto& c : candidates)
      if (!c.empty()) tried += (tried.empty() ? "'" : ", '") + c + "'";
    throw CliError(
        "cannot read the API token from " + tried +
            " (it is readable only by the daemon's user, or the metabench group for the service; set "
            "--token-file or METABENCH_TOKEN_FILE)",
        4);
  }
  token_ = token;
  return token_;
}

nlohmann::json Client::get(const std::string& path, double timeout_s) {
  httplib::Client http(host_, port_);
  http.set_connection_timeout(5, 0);
  http.set_read_timeout(static_cast<time_t>(timeout_s), 0);
  auto res = http.Get(("/api/v1" + path).c_str(), readHeaders(readAuthorization()));
  if (res && learnTokenFile(res->status, res->body))
    res = http.Get(("/api/v1" + path).c_str(), readHeaders(readAuthorization()));
  if (res) explainUnauthorisedRead(res->status);
  return decode(res, "GET " + path, base_);
}

nlohmann::json Client::post(const std::string& path, const nlohmann::json& body, double timeout_s) {
  std::string auth = "Bearer " + token();
  httplib::Client http(host_, port_);
  http.set_connection_timeout(5, 0);
  http.set_read_timeout(static_cast<time_t>(timeout_s), 0);
  httplib::Headers headers{{"Authorization", auth}};
  return decode(http.Post(("/api/v1" + path).c_str(), headers, body.dump(), "application/json"),
                "POST " + path, base_);
}

nlohmann::json Client::postText(const std::string& path, const std::string& body,
                                const std::string& content_type, double timeout_s) {
  std::string auth = "Bearer " + token();
  httplib::Client http(host_, port_);
  http.set_connection_timeout(5, 0);
  http.set_read_timeout(static_cast<time_t>(timeout_s), 0);
  http.set_write_timeout(static_cast<time_t>(timeout_s), 0);
  httplib::Headers headers{{"Authorization", auth}};
  return decode(http.Post(("/api/v1" + path).c_str(), headers, body, content_type.c_str()), "POST " + path,
                base_);
}

std::string Client::getText(const std::string& path, double timeout_s) {
  httplib::Client http(host_, port_);
  http.set_connection_timeout(5, 0);
  http.set_read_timeout(static_cast<time_t>(timeout_s), 0);
  auto res = http.Get(("/api/v1" + path).c_str(), readHeaders(readAuthorization()));
  if (res && learnTokenFile(res->status, res->body))
    res = http.Get(("/api/v1" + path).c_str(), readHeaders(readAuthorization()));
  if (res) explainUnauthorisedRead(res->status);
  if (!res)
    throw CliError("cannot reach metabenchd at " + base_ + " (" + httplib::to_string(res.error()) + ")", 3);
  if (res->status >= 400) decode(res, "GET " + path, base_);
  return res->body;
}

std::string urlEncode(const std::string& text) {
  std::string out;
  for (unsigned char c : text) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~' || c == '/') {
      out += static_cast<char>(c);
    } else {
      char buf[4];
      std::snprintf(buf, sizeof buf, "%%%02X", c);
      out += buf;
    }
  }
  return out;
}

}  // namespace metabench::cli
