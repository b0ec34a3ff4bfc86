// Dashboard routes: pages, assets, login, the decimated live stream and the report picture.
#include "daemon/web/dashboard.h"

#include <algorithm>
#include <cmath>

#include "daemon/cli/output.h"
#include "daemon/service.h"
#include "daemon/web/access.h"

// Last: httplib.h must not precede Eigen headers.
#include <httplib.h>

namespace metabench::daemon::web {

namespace {

const Asset* findAsset(std::string_view name) {
  for (const auto& a : assets())
    if (a.name == name) return &a;
  return nullptr;
}

// What every dashboard answer carries: never cached (pages hold the CSRF token), never framed, no script or
// style from elsewhere, and no Referer that could carry a login code away.
void pageHeaders(httplib::Response& res) {
  res.set_header("Cache-Control", "no-store");
  res.set_header("X-Frame-Options", "DENY");
  res.set_header("X-Content-Type-Options", "nosniff");
  res.set_header("Referrer-Policy", "no-referrer");
  res.set_header("Content-Security-Policy",
                 "default-src 'self'; img-src 'self' data: blob:; style-src 'self'; script-src 'self'; "
                 "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'");
}

void sendJson(httplib::Response& res, const nlohmann::json& body, int status = 200) {
  res.status = status;
  res.set_content(body.dump(), "application/json");
}

std::string escapeHtml(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

// A refusal or failure as a small page a person can read.
void sendPage(httplib::Response& res, int status, const std::string& title, const std::string& message) {
  pageHeaders(res);
  res.status = status;
  res.set_content(
      "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>metabench: " +
          escapeHtml(title) + "</title><link rel=\"stylesheet\" href=\"/dashboard.css\"></head>" +
          "<body class=\"message\"><h1>" + escapeHtml(title) + "</h1><p>" + escapeHtml(message) +
          "</p><p>Open the dashboard with <code>metabench dashboard</code>: it prints a link with a "
          "fresh one-time login code.</p></body></html>",
      "text/html; charset=utf-8");
}

std::int64_t pathId(const httplib::Request& req) {
  const std::string text = req.matches[1].str();
  try {
    std::size_t used = 0;
    const std::int64_t id = std::stoll(text, &used);
    if (used == text.size() && id > 0) return id;
  } catch (const std::exception&) {
  }
  throw ApiError(400, "bad-request", "'" + text + "' is not an id");
}

std::int64_t queryInt(const httplib::Request& req, const char* key, std::int64_t fallback, std::int64_t min,
                      std::int64_t max) {
  if (!req.has_param(key)) return fallback;
  const std::string v = req.get_param_value(key);
  try {
    std::size_t used = 0;
    const std::int64_t n = std::stoll(v, &used);
    if (used == v.size() && n >= min && n <= max) return n;
  } catch (const std::exception&) {
  }
  throw ApiError(400, "bad-request",
                 std::string("query parameter '") + key + "' must be an integer in [" + std::to_string(min) +
                     ", " + std::to_string(max) + "]");
}

using Handler = std::function<void(const httplib::Request&, httplib::Response&)>;

// An API route of the dashboard: the access rules, then JSON errors for whatever the handler throws.
Handler apiRoute(Access& access, bool mutating, Handler h) {
  return [&access, mutating, h = std::move(h)](const httplib::Request& req, httplib::Response& res) {
    if (auto refused = access.check(viewOf(req), mutating))
      return sendJson(res, refused->body(), refused->status);
    try {
      h(req, res);
    } catch (const ApiError& e) {
      sendJson(res, {{"error", {{"code", e.code()}, {"message", e.what()}}}}, e.status());
    } catch (const std::exception& e) {
      sendJson(res, {{"error", {{"code", "internal"}, {"message", e.what()}}}}, 500);
    }
  };
}

// A page or asset: the same rules, refusals as pages.
Handler pageRoute(Access& access, Handler h) {
  return [&access, h = std::move(h)](const httplib::Request& req, httplib::Response& res) {
    if (auto refused = access.check(viewOf(req), false)) {
      return sendPage(res, refused->status, refused->status == 401 ? "Not logged in" : "Refused",
                      refused->message);
    }
    pageHeaders(res);
    h(req, res);
  };
}

void serveAsset(httplib::Response& res, std::string_view name) {
  const Asset* a = findAsset(name);
  if (!a) return sendPage(res, 404, "Not found", std::string(name) + " is not part of this dashboard");
  res.set_content(std::string(a->body), std::string(a->content_type).c_str());
}

// index.html with the session's CSRF token where the page expects it (a bearer request has none).
void serveIndex(const httplib::Request& req, httplib::Response& res, const Access& access) {
  const Asset* a = findAsset("index.html");
  std::string html(a->body);
  const auto session = access.session(viewOf(req));
  const std::string marker = "{{csrf_token}}";
  const auto at = html.find(marker);
  if (at != std::string::npos) html.replace(at, marker.size(), session ? session->csrf : std::string());
  res.set_content(html, std::string(a->content_type).c_str());
}

}  // namespace

RequestView viewOf(const httplib::Request& req) {
  RequestView v;
  v.method = req.method;
  v.host = req.get_header_value("Host");
  v.authorization = req.get_header_value("Authorization");
  v.cookie = req.get_header_value("Cookie");
  v.csrf = req.get_header_value("X-CSRF-Token");
  v.origin = req.get_header_value("Origin");
  v.fetch_site = req.get_header_value("Sec-Fetch-Site");
  return v;
}

nlohmann::json decimateSamples(const nlohmann::json& samples, std::size_t max_points) {
  const std::size_t n = samples.size();
  if (max_points < 2) max_points = 2;
  if (n <= max_points) return samples;
  const std::size_t buckets = max_points / 2;
  nlohmann::json out = nlohmann::json::array();
  for (std::size_t b = 0; b < buckets; ++b) {
    const std::size_t begin = b * n / buckets, end = (b + 1) * n / buckets;
    if (begin >= end) continue;
    std::size_t lo = begin, hi = begin;
    for (std::size_t i = begin; i < end; ++i) {
      const double f = samples[i][3].get<double>();
      if (f < samples[lo][3].get<double>()) lo = i;
      if (f > samples[hi][3].get<double>()) hi = i;
    }
    out.push_back(samples[std::min(lo, hi)]);
    if (lo != hi) out.push_back(samples[std::max(lo, hi)]);
  }
  return out;
}

void addDashboardRoutes(httplib::Server& server, Service& service, Access& access) {
  server.Get("/login", [&access](const httplib::Request& req, httplib::Response& res) {
    if (auto refused = access.checkHost(viewOf(req)))
      return sendPage(res, refused->status, "Refused", refused->message);
    const std::string code = req.has_param("code") ? req.get_param_value("code") : "";
    auto session = access.redeem(code);
    if (!session) {
      return sendPage(res, 401, "Login code not accepted",
                      code.empty() ? "This link has no login code."
                                   : "The login code is unknown, expired or already used (each code works "
                                     "once, for two minutes).");
    }
    pageHeaders(res);
    res.set_header("Set-Cookie", access.setCookie(*session));
    res.set_redirect("/", 303);
  });
  server.Get("/", pageRoute(access, [&access](const httplib::Request& req, httplib::Response& res) {
               serveIndex(req, res, access);
             }));
  server.Get(R"(/runs/(\d+))",
             pageRoute(access, [&access](const httplib::Request& req, httplib::Response& res) {
               serveIndex(req, res, access);
             }));
  server.Get("/dashboard.js", pageRoute(access, [](const httplib::Request&, httplib::Response& res) {
               serveAsset(res, "dashboard.js");
             }));
  server.Get("/dashboard.css", pageRoute(access, [](const httplib::Request&, httplib::Response& res) {
               serveAsset(res, "dashboard.css");
             }));
  // The CLI's way in (`metabench dashboard`): only the bearer token may ask, not a browser session.
  server.Post("/api/v1/dashboard/login-code",
              apiRoute(access, true, [&access](const httplib::Request& req, httplib::Response& res) {
                if (access.credential(viewOf(req)) != Credential::kBearer)
                  throw ApiError(403, "forbidden", "a login code is given for the bearer token only");
                if (!req.body.empty() && req.body != "{}")
                  throw ApiError(400, "unknown-key", "this request takes no body (or {})");
                const std::string code = access.issueLoginCode();
                sendJson(res,
                         {{"code", code},
                          {"url", access.loopbackUrl() + "/login?code=" + code},
                          {"expires_s", Access::kLoginCodeLifetime_s}},
                         201);
              }));
  server.Get(R"(/api/v1/dashboard/live/(\d+))",
             apiRoute(access, false, [&service](const httplib::Request& req, httplib::Response& res) {
               const auto max_points = static_cast<std::size_t>(queryInt(req, "max_points", 500, 2, 20000));
               const std::int64_t after = queryInt(req, "after", -1, -1, INT64_MAX);
               auto live =
                   service.live(pathId(req), after, static_cast<int>(queryInt(req, "wait_ms", 500, 0, 5000)));
               // Where the next poll goes on: after the last sample sent before decimation, which may have
               // dropped it.
               live["next_after"] = after;
               if (live.contains("samples") && !live["samples"].empty()) {
                 live["next_after"] = live["samples"].back()[0];
                 live["decimated_from"] = live["samples"].size();
                 live["samples"] = decimateSamples(live["samples"], max_points);
               }
               sendJson(res, live);
             }));
  // A stored run's curve (its first kCurveSamples samples), decimated: what the dashboard shows of a run that
  // is no longer live.
  server.Get(R"(/api/v1/dashboard/curve/(\d+))",
             apiRoute(access, false, [&service](const httplib::Request& req, httplib::Response& res) {
               constexpr int kCurveSamples = 200000;
               const auto max_points = static_cast<std::size_t>(queryInt(req, "max_points", 1000, 2, 20000));
               const std::int64_t id = pathId(req);
               auto run = service.getRun(id);
               auto samples = service.runSamples(id, -1, kCurveSamples);
               const auto& rows =
                   samples.is_object() && samples.contains("samples") ? samples["samples"] : samples;
               sendJson(res, {{"run", id},
                              {"state", run["state"]},
                              {"sample_count", run["sample_count"]},
                              {"samples", decimateSamples(rows, max_points)}});
             }));
  server.Get(R"(/api/v1/runs/(\d+)/report\.svg)",
             apiRoute(access, false, [&service](const httplib::Request& req, httplib::Response& res) {
               const auto data = service.reportData(pathId(req));
               std::string svg;
               try {
                 svg = cli::runReportSvg(data);
               } catch (const std::exception& e) {
                 throw ApiError(422, "no-report", e.what());
               }
               res.set_header("Cache-Control", "no-store");
               res.set_content(svg, "image/svg+xml");
             }));
}

}  // namespace metabench::daemon::web
