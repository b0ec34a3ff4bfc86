// Who may use metabenchd's HTTP listener (README "Dashboard"): the bearer token, dashboard sessions opened
// with a one-time login code, the Host check against DNS rebinding, and the CSRF token of browser requests.
//
// Pure logic over request headers (no HTTP library), so that every rule is unit-tested without a socket.
// Thread-safe: every method may be called from any connection thread.
#pragma once

#include <cstddef>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace metabench::daemon::web {

// The headers a decision depends on; an absent header is "".
struct RequestView {
  std::string method;         // "GET", "POST", ...
  std::string host;           // Host
  std::string authorization;  // Authorization
  std::string cookie;         // Cookie
  std::string csrf;           // X-CSRF-Token
  std::string origin;         // Origin
  std::string fetch_site;     // Sec-Fetch-Site
};

// Why a request is refused: 401 (no or wrong credential) or 403 (a foreign Host, a cross-site request, a
// missing or wrong CSRF token).
struct Refusal {
  int status = 0;
  std::string code;
  std::string message;
  std::string token_file;  // named in a 401 of a loopback daemon, where a local client finds its token
  // {"error": {"code", "message"[, "token_file"]}}
  nlohmann::json body() const;
};

// A browser's session: its id travels in an HttpOnly, SameSite=Strict cookie; `csrf` comes with the page and
// must come back as X-CSRF-Token on every POST.
struct Session {
  std::string id;
  std::string csrf;
  double expires_s = 0;
};

enum class Credential { kNone, kBearer, kSession };

class Access {
 public:
  static constexpr double kLoginCodeLifetime_s = 120;
  static constexpr double kSessionLifetime_s = 12 * 3600;
  static constexpr std::size_t kMaxLoginCodes = 16;  // outstanding; the oldest is dropped beyond
  static constexpr std::size_t kMaxSessions = 32;    // the oldest is dropped beyond

  // `now_s`: a monotonic clock in seconds (steady_clock by default; tests pass their own).
  Access(std::string token, std::string token_file, std::function<double()> now_s = {});

  // The address the listener is bound to (before any request is served). The Host header must name it:
  // 127.0.0.1, localhost or [::1] with `port`, or `host` itself when it is a specific address.
  void setListen(const std::string& host, int port);
  // Listening beyond loopback: requests with the bearer token may name any Host (a remote CLI names the
  // machine), and a 401 does not say where the token file is.
  void setWide(bool wide);

  // Nothing when `r` may proceed. Checks, in order: the Host (403 forbidden-host), a credential (the bearer
  // token, else a session cookie; 401 unauthorised), and for a `mutating` request on a session the origin
  // (403 cross-site) and the CSRF token (403 csrf).
  std::optional<Refusal> check(const RequestView& r, bool mutating) const;
  // Only the Host rule (for the login page, which needs no credential).
  std::optional<Refusal> checkHost(const RequestView& r) const;

  Credential credential(const RequestView& r) const;
  // The live session named by the request's cookie.
  std::optional<Session> session(const RequestView& r) const;

  // A fresh one-time login code, valid for kLoginCodeLifetime_s.
  std::string issueLoginCode();
  // Exchanges a code for a new session: nothing when the code is unknown, used or expired. Single use: a
  // code is gone after its first redemption, successful or not.
  std::optional<Session> redeem(const std::string& code);

  // metabench_session_<port>: cookies are per host, not per port, so two daemons keep apart.
  std::string cookieName() const;
  // The Set-Cookie value that opens `s` in a browser.
  std::string setCookie(const Session& s) const;
  // http://127.0.0.1:PORT (the loopback address a browser on this machine opens).
  std::string loopbackUrl() const;

 private:
  struct Code {
    std::string code;
    double expires_s;
  };
  bool bearer(const RequestView& r) const;
  bool hostAllowed(const std::string& host) const;
  std::optional<Session> findSession(const std::string& id) const;
  double now() const;

  const std::string token_;
  const std::string token_file_;
  std::function<double()> now_s_;
  int port_ = 0;
  bool wide_ = false;
  std::vector<std::string> hosts_;  // allowed Host values, lower case
  mutable std::mutex mutex_;
  std::vector<Code> codes_;
  std::vector<Session> sessions_;
};

// A cookie's value from a Cookie header ("a=1; b=2"), "" when absent.
std::string cookieValue(const std::string& header, const std::string& name);
// 128 random bits as 32 hex digits.
std::string randomHex();

}  // namespace metabench::daemon::web
