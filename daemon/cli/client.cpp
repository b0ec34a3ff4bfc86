// HTTP client of the daemon API.
#include "daemon/cli/client.h"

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

nlohmann::json decode(const httplib::Result& res, const std::string& what, const std::string& base) {
  if (!res) {
    throw CliError("cannot reach metabenchd at " + base + " (" + httplib::to_string(res.error()) +
                       "); is it running? Set METABENCH_SERVER or --server.",
                   3);
  }
  nlohmann::json body;
  try {
    body = nlohmann::json::parse(res->body);
  } catch (const std::exception&) {
    if (res->status >= 400) throw CliError(what + ": HTTP " + std::to_string(res->status) + " " + res->body);
    throw CliError(what + ": the daemon sent a reply that is not JSON");
  }
  if (res->status >= 400) {
    std::string msg = body.contains("error") ? body["error"].value("message", res->body) : res->body;
    throw CliError(msg);
  }
  return body;
}

}  // namespace

Client::Client(const Context& ctx) : base_(ctx.server), token_file_(ctx.token_file) {
  parseUrl(ctx.server, host_, port_);
}

std::string Client::token() {
  if (!token_.empty()) return token_;
  if (token_file_.empty()) {
    auto status = get("/status", 10);
    token_file_ = status.value("token_file", "");
  }
  std::ifstream in(token_file_);
  if (!in || !(in >> token_)) {
    throw CliError(
        "cannot read the API token from '" + token_file_ +
            "' (it is readable only by the daemon's user; set --token-file or METABENCH_TOKEN_FILE)",
        4);
  }
  return token_;
}

nlohmann::json Client::get(const std::string& path, double timeout_s) {
  httplib::Client http(host_, port_);
  http.set_connection_timeout(5, 0);
  http.set_read_timeout(static_cast<time_t>(timeout_s), 0);
  return decode(http.Get(("/api/v1" + path).c_str()), "GET " + path, base_);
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

std::string Client::getText(const std::string& path, double timeout_s) {
  httplib::Client http(host_, port_);
  http.set_connection_timeout(5, 0);
  http.set_read_timeout(static_cast<time_t>(timeout_s), 0);
  auto res = http.Get(("/api/v1" + path).c_str());
  if (!res)
    throw CliError("cannot reach metabenchd at " + base_ + " (" + httplib::to_string(res.error()) + ")", 3);
  if (res->status >= 400) decode(res, "GET " + path, base_);
  return res->body;
}

}  // namespace metabench::cli
