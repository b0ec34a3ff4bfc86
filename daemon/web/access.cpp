// Access rules of the HTTP listener: bearer token, login codes, sessions, Host and CSRF checks.
#include "daemon/web/access.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <random>

namespace metabench::daemon::web {

namespace {

// Compares without an early exit, so that the time taken does not tell how much of a secret matched.
bool sameSecret(const std::string& a, const std::string& b) {
  if (a.size() != b.size() || a.empty()) return false;
  unsigned diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned>(a[i] ^ b[i]);
  return diff == 0;
}

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool wildcard(const std::string& host) {
  return host.empty() || host == "0.0.0.0" || host == "::" || host == "[::]";
}

}  // namespace

nlohmann::json Refusal::body() const {
  nlohmann::json error{{"code", code}, {"message", message}};
  if (!token_file.empty()) error["token_file"] = token_file;
  return {{"error", error}};
}

std::string randomHex() {
  std::random_device rd;
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (int i = 0; i < 16; ++i) {
    const unsigned v = rd();
    out += hex[v & 15];
    out += hex[(v >> 4) & 15];
  }
  return out;
}

std::string cookieValue(const std::string& header, const std::string& name) {
  std::size_t at = 0;
  while (at < header.size()) {
    std::size_t end = header.find(';', at);
    if (end == std::string::npos) end = header.size();
    std::string pair = header.substr(at, end - at);
    pair.erase(0, pair.find_first_not_of(" \t"));
    const auto eq = pair.find('=');
    if (eq != std::string::npos && pair.compare(0, eq, name) == 0 && eq == name.size()) {
      std::string value = pair.substr(eq + 1);
      while (!value.empty() && (value.back() == ' ' || value.back() == '\t')) value.pop_back();
      return value;
    }
    at = end + 1;
  }
  return "";
}

Access::Access(std::string token, std::string token_file, std::function<double()> now_s)
    : token_(std::move(token)), token_file_(std::move(token_file)), now_s_(std::move(now_s)) {
  if (!now_s_) {
    now_s_ = [] {
      return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    };
  }
}

double Access::now() const {
  return now_s_();
}

void Access::setListen(const std::string& host, int port) {
  port_ = port;
  hosts_.clear();
  std::vector<std::string> names = {"127.0.0.1", "localhost", "[::1]"};
  if (!wildcard(host)) {
    const std::string h = lower(host);
    names.push_back(h.find(':') != std::string::npos && h.front() != '[' ? "[" + h + "]" : h);
  }
  for (const auto& n : names) {
    hosts_.push_back(n + ":" + std::to_string(port));
    if (port == 80) hosts_.push_back(n);  // a client may leave out the default port
  }
}

void Access::setWide(bool wide) {
  wide_ = wide;
}

bool Access::hostAllowed(const std::string& host) const {
  const std::string h = lower(host);
  return std::find(hosts_.begin(), hosts_.end(), h) != hosts_.end();
}

bool Access::bearer(const RequestView& r) const {
  const std::string prefix = "Bearer ";
  if (r.authorization.compare(0, prefix.size(), prefix) != 0) return false;
  return sameSecret(r.authorization.substr(prefix.size()), token_);
}

std::optional<Session> Access::findSession(const std::string& id) const {
  if (id.empty()) return std::nullopt;
  std::lock_guard lock(mutex_);
  std::optional<Session> found;
  const double t = now();
  for (const auto& s : sessions_)  // every entry compared: no early exit on a match
    if (sameSecret(s.id, id) && s.expires_s > t) found = s;
  return found;
}

std::optional<Session> Access::session(const RequestView& r) const {
  return findSession(cookieValue(r.cookie, cookieName()));
}

Credential Access::credential(const RequestView& r) const {
  if (bearer(r)) return Credential::kBearer;
  if (session(r)) return Credential::kSession;
  return Credential::kNone;
}

std::optional<Refusal> Access::checkHost(const RequestView& r) const {
  if (hostAllowed(r.host)) return std::nullopt;
  return Refusal{403, "forbidden-host",
                 "Host '" + r.host + "' is not this daemon's address (" + loopbackUrl() +
                     "): refused, as a page of another site could reach it through its own name",
                 ""};
}

std::optional<Refusal> Access::check(const RequestView& r, bool mutating) const {
  const bool with_token = bearer(r);
  if (!(wide_ && with_token)) {
    if (auto refused = checkHost(r)) return refused;
  }
  if (with_token) return std::nullopt;
  auto s = session(r);
  if (!s) {
    const std::string why =
        r.authorization.empty() ? "missing bearer token or dashboard session" : "wrong bearer token";
    return Refusal{401, "unauthorised",
                   why + (wide_ ? " (this daemon listens beyond loopback)" : "") +
                       ": every request needs the token (see " + token_file_ +
                       ") or a dashboard session (`metabench dashboard`)",
                   wide_ ? "" : token_file_};
  }
  if (!mutating) return std::nullopt;
  // A session's POST must come from the dashboard's own pages: the browser says where a request comes from,
  // and only the page knows the CSRF token.
  if (!r.fetch_site.empty() && r.fetch_site != "same-origin") {
    return Refusal{403, "cross-site", "a " + r.fetch_site + " request may not change the bench", ""};
  }
  if (!r.origin.empty() && lower(r.origin) != "http://" + lower(r.host)) {
    return Refusal{403, "cross-site", "a request from " + r.origin + " may not change the bench", ""};
  }
  if (!sameSecret(r.csrf, s->csrf)) {
    return Refusal{403, "csrf",
                   r.csrf.empty() ? "missing X-CSRF-Token header (a dashboard session's POST needs it)"
                                  : "wrong X-CSRF-Token",
                   ""};
  }
  return std::nullopt;
}

std::string Access::issueLoginCode() {
  Code c{randomHex(), now() + kLoginCodeLifetime_s};
  std::lock_guard lock(mutex_);
  const double t = now();
  codes_.erase(std::remove_if(codes_.begin(), codes_.end(), [t](const Code& k) { return k.expires_s <= t; }),
               codes_.end());
  if (codes_.size() >= kMaxLoginCodes) codes_.erase(codes_.begin());
  codes_.push_back(c);
  return c.code;
}

std::optional<Session> Access::redeem(const std::string& code) {
  std::lock_guard lock(mutex_);
  const double t = now();
  bool valid = false;
  for (auto it = codes_.begin(); it != codes_.end();) {
    if (sameSecret(it->code, code)) {
      valid = it->expires_s > t;
      it = codes_.erase(it);
    } else {
      ++it;
    }
  }
  if (!valid) return std::nullopt;
  sessions_.erase(
      std::remove_if(sessions_.begin(), sessions_.end(), [t](const Session& s) { return s.expires_s <= t; }),
      sessions_.end());
  if (sessions_.size() >= kMaxSessions) sessions_.erase(sessions_.begin());
  Session s{randomHex(), randomHex(), t + kSessionLifetime_s};
  sessions_.push_back(s);
  return s;
}

std::string Access::cookieName() const {
  return "metabench_session_" + std::to_string(port_);
}

std::string Access::setCookie(const Session& s) const {
  return cookieName() + "=" + s.id + "; Path=/; HttpOnly; SameSite=Strict; Max-Age=" +
         std::to_string(static_cast<long long>(kSessionLifetime_s));
}

std::string Access::loopbackUrl() const {
  return "http://127.0.0.1:" + std::to_string(port_);
}

}  // namespace metabench::daemon::web
