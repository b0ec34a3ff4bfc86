// The browser dashboard on metabenchd's API listener (README "Dashboard"): its pages and embedded assets, the
// login exchange of a one-time code for a session cookie, and the routes only the dashboard uses.
//
// httplib is only forward-declared here: this header may meet Eigen in a translation unit.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace httplib {
class Server;
struct Request;
}  // namespace httplib

namespace metabench::daemon {
class Service;
}

namespace metabench::daemon::web {

class Access;
struct RequestView;

// The headers of `req` that Access decides on.
RequestView viewOf(const httplib::Request& req);

// Registers on `server` (every route checked by `access`):
//   GET  /login?code=C               the one-time code for a session cookie, then a redirect to /
//   GET  /, /runs/{id}               the dashboard and a run's page (HTML)
//   GET  /dashboard.js, /dashboard.css
//   POST /api/v1/dashboard/login-code  a fresh login code and its URL (bearer token only)
//   GET  /api/v1/dashboard/live/{id}   the live stream of a run, decimated for a browser
//   GET  /api/v1/dashboard/curve/{id}  a stored run's curve, decimated
//   GET  /api/v1/runs/{id}/report.svg  the run's report picture, as `metabench report` draws it
void addDashboardRoutes(httplib::Server& server, Service& service, Access& access);

// At most `max_points` of `samples` ([[seq, t_s, position_mm, force_n, phase], ...] in seq order): the
// samples are cut into buckets of equal count, and each bucket keeps its lowest and its highest force in
// their order, so that peaks and snaps survive. `max_points` < 2 keeps two per bucket of all.
nlohmann::json decimateSamples(const nlohmann::json& samples, std::size_t max_points);

// One file the dashboard serves, embedded in the binary at build time (daemon/web/embed.cmake).
struct Asset {
  std::string_view name;  // "index.html"
  std::string_view content_type;
  std::string_view body;
};
const std::vector<Asset>& assets();

}  // namespace metabench::daemon::web
