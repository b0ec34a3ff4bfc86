// Unit tests of the HTTP listener's access rules (daemon/web/access.h): Host, bearer token, sessions from
// one-time login codes, CSRF and origin checks, and the decimation of live samples for the dashboard.
#include <gtest/gtest.h>

#include "daemon/web/access.h"
#include "daemon/web/dashboard.h"

using metabench::daemon::web::Access;
using metabench::daemon::web::cookieValue;
using metabench::daemon::web::Credential;
using metabench::daemon::web::decimateSamples;
using metabench::daemon::web::RequestView;

namespace {

const std::string kToken = "0123456789abcdef0123456789abcdef";

struct Fixture {
  double now_s = 1000;
  Access access{kToken, "/var/lib/metabench/bench.db.token", [this] { return now_s; }};
  Fixture() { access.setListen("127.0.0.1", 18080); }

  RequestView request(const std::string& method = "GET") const {
    RequestView r;
    r.method = method;
    r.host = "127.0.0.1:18080";
    return r;
  }
  // A browser request carrying a session opened with a fresh login code.
  RequestView browser(const std::string& method = "GET") {
    auto session = access.redeem(access.issueLoginCode());
    EXPECT_TRUE(session);
    RequestView r = request(method);
    r.cookie = "other=1; " + access.cookieName() + "=" + session->id;
    r.csrf = session->csrf;
    r.origin = "http://127.0.0.1:18080";
    r.fetch_site = "same-origin";
    return r;
  }
};

}  // namespace

TEST(WebAccess, EveryRequestNeedsTheTokenOrASession) {
  Fixture f;
  auto none = f.access.check(f.request(), false);
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 401);
  EXPECT_EQ(none->code, "unauthorised");
  // A loopback daemon names its token file, where a local client finds the token.
  EXPECT_EQ(none->body()["error"]["token_file"], "/var/lib/metabench/bench.db.token");

  auto wrong = f.request("POST");
  wrong.authorization = "Bearer " + std::string(32, '0');
  EXPECT_EQ(f.access.check(wrong, true)->status, 401);
  auto right = f.request("POST");
  right.authorization = "Bearer " + kToken;
  EXPECT_FALSE(f.access.check(right, true));
  EXPECT_EQ(f.access.credential(right), Credential::kBearer);

  auto browser = f.browser();
  EXPECT_FALSE(f.access.check(browser, false));
  EXPECT_EQ(f.access.credential(browser), Credential::kSession);
  // A made-up session id is no session.
  browser.cookie = f.access.cookieName() + "=" + std::string(32, 'a');
  EXPECT_EQ(f.access.check(browser, false)->status, 401);
}

TEST(WebAccess, AForeignHostIsRefusedEvenWithTheToken) {
  Fixture f;
  for (const std::string host : {"127.0.0.1:18080", "localhost:18080", "LOCALHOST:18080", "[::1]:18080"}) {
    auto r = f.request();
    r.host = host;
    r.authorization = "Bearer " + kToken;
    EXPECT_FALSE(f.access.check(r, false)) << host;
  }
  for (const std::string host :
       {"evil.example:18080", "127.0.0.1:18081", "127.0.0.1", "", "localhost.evil:18080"}) {
    auto r = f.request();
    r.host = host;
    r.authorization = "Bearer " + kToken;
    auto refused = f.access.check(r, false);
    ASSERT_TRUE(refused) << host;
    EXPECT_EQ(refused->status, 403) << host;
    EXPECT_EQ(refused->code, "forbidden-host");
    EXPECT_TRUE(f.access.checkHost(r)) << host;
  }
}

TEST(WebAccess, BeyondLoopbackTheTokenMayNameAnyHostAndRefusalsHideTheTokenFile) {
  Fixture f;
  f.access.setListen("0.0.0.0", 18080);
  f.access.setWide(true);
  auto r = f.request();
  r.host = "benchpc.lab:18080";
  EXPECT_EQ(f.access.check(r, false)->status, 403);  // no token: the Host rule holds
  r.authorization = "Bearer " + kToken;
  EXPECT_FALSE(f.access.check(r, false));
  auto none = f.access.check(f.request(), false);
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 401);
  EXPECT_FALSE(none->body()["error"].contains("token_file"));
}

TEST(WebAccess, ASessionsPostNeedsItsCsrfTokenAndTheSameOrigin) {
  Fixture f;
  auto ok = f.browser("POST");
  EXPECT_FALSE(f.access.check(ok, true));

  auto missing = ok;
  missing.csrf.clear();
  EXPECT_EQ(f.access.check(missing, true)->status, 403);
  EXPECT_EQ(f.access.check(missing, true)->code, "csrf");
  EXPECT_FALSE(f.access.check(missing, false));  // a read needs no CSRF token

  auto other = f.browser("POST");  // another session's CSRF token is not this one's
  auto swapped = ok;
  swapped.csrf = other.csrf;
  EXPECT_EQ(f.access.check(swapped, true)->code, "csrf");

  auto cross = ok;
  cross.fetch_site = "cross-site";
  EXPECT_EQ(f.access.check(cross, true)->code, "cross-site");
  auto foreign = ok;
  foreign.fetch_site.clear();
  foreign.origin = "http://evil.example";
  EXPECT_EQ(f.access.check(foreign, true)->code, "cross-site");
}

TEST(WebAccess, ALoginCodeWorksOnceAndExpires) {
  Fixture f;
  const std::string code = f.access.issueLoginCode();
  EXPECT_EQ(code.size(), 32u);
  auto first = f.access.redeem(code);
  ASSERT_TRUE(first);
  EXPECT_FALSE(f.access.redeem(code));
  EXPECT_NE(first->id, first->csrf);

  const std::string late = f.access.issueLoginCode();
  f.now_s += Access::kLoginCodeLifetime_s + 1;
  EXPECT_FALSE(f.access.redeem(late));
  EXPECT_FALSE(f.access.redeem(""));
  EXPECT_FALSE(f.access.redeem("not-a-code"));

  // A session ends after its lifetime.
  const std::string fresh = f.access.issueLoginCode();
  auto s = f.access.redeem(fresh);
  ASSERT_TRUE(s);
  auto r = f.request();
  r.cookie = f.access.cookieName() + "=" + s->id;
  EXPECT_FALSE(f.access.check(r, false));
  f.now_s += Access::kSessionLifetime_s + 1;
  EXPECT_EQ(f.access.check(r, false)->status, 401);
}

TEST(WebAccess, TheCookieIsHttpOnlyStrictAndNamedForThePort) {
  Fixture f;
  auto s = f.access.redeem(f.access.issueLoginCode());
  ASSERT_TRUE(s);
  const std::string cookie = f.access.setCookie(*s);
  EXPECT_EQ(cookie.rfind("metabench_session_18080=" + s->id + ";", 0), 0u) << cookie;
  EXPECT_NE(cookie.find("HttpOnly"), std::string::npos);
  EXPECT_NE(cookie.find("SameSite=Strict"), std::string::npos);
  EXPECT_EQ(cookieValue("a=1; metabench_session_18080=xyz; b=2", "metabench_session_18080"), "xyz");
  EXPECT_EQ(cookieValue("xmetabench_session_18080=xyz", "metabench_session_18080"), "");
  EXPECT_EQ(cookieValue("", "a"), "");
}

TEST(WebAccess, DecimationKeepsPeaksAndOrder) {
  nlohmann::json samples = nlohmann::json::array();
  for (int i = 0; i < 10000; ++i) {
    const double force = i == 6789 ? 50.0 : i == 1234 ? -20.0 : 0.001 * i;
    samples.push_back({i, i * 0.001, i * 0.01, force, "push"});
  }
  auto out = decimateSamples(samples, 200);
  EXPECT_LE(out.size(), 200u);
  EXPECT_GE(out.size(), 100u);
  double max_f = -1e9, min_f = 1e9;
  std::int64_t last = -1;
  for (const auto& s : out) {
    EXPECT_GT(s[0].get<std::int64_t>(), last);
    last = s[0].get<std::int64_t>();
    max_f = std::max(max_f, s[3].get<double>());
    min_f = std::min(min_f, s[3].get<double>());
  }
  EXPECT_EQ(max_f, 50.0);
  EXPECT_EQ(min_f, -20.0);
  // Fewer samples than the bound pass unchanged.
  nlohmann::json few = nlohmann::json::array({{0, 0.0, 0.0, 1.0, "push"}, {1, 0.1, 0.1, 2.0, "push"}});
  EXPECT_EQ(decimateSamples(few, 200), few);
}
