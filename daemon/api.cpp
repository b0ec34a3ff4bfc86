// HTTP routes over the bench service. Kept free of Eigen: httplib.h must not precede Eigen headers.
#include "daemon/api.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <sys/socket.h>

#include <cctype>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <fstream>
#include <mutex>
#include <optional>
#include <random>
#include <thread>

#include "daemon/web/access.h"
#include "daemon/web/dashboard.h"

#include <httplib.h>
#include <spdlog/spdlog.h>

namespace metabench::daemon {

namespace {

constexpr std::size_t kMaxConnections = 512;

void sendJson(httplib::Response& res, const nlohmann::json& body, int status = 200) {
  res.status = status;
  // Text that is not UTF-8 (bytes a device or an imported file slipped into a message) is replaced, not
  // allowed to make every answer that contains it an exception.
  res.set_content(body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), "application/json");
}

void sendError(httplib::Response& res, int status, const std::string& code, const std::string& message) {
  sendJson(res, {{"error", {{"code", code}, {"message", message}}}}, status);
}

std::int64_t pathId(const httplib::Request& req) {
  try {
    std::size_t used = 0;
    std::int64_t id = std::stoll(req.matches[1].str(), &used);
    if (used != req.matches[1].str().size() || id <= 0) throw std::invalid_argument("id");
    return id;
  } catch (const std::exception&) {
    throw ApiError(400, "bad-request", "'" + req.matches[1].str() + "' is not an id");
  }
}

std::int64_t queryInt(const httplib::Request& req, const char* key, std::int64_t fallback, std::int64_t min,
                      std::int64_t max) {
  if (!req.has_param(key)) return fallback;
  std::string v = req.get_param_value(key);
  try {
    std::size_t used = 0;
    std::int64_t n = std::stoll(v, &used);
    if (used != v.size() || n < min || n > max) throw std::out_of_range(v);
    return n;
  } catch (const std::exception&) {
    throw ApiError(400, "bad-request",
                   std::string("query parameter '") + key + "' must be an integer in [" +
                       std::to_string(min) + ", " + std::to_string(max) + "]");
  }
}

// Request bodies: JSON everywhere (an import may also be text/csv), at most kMaxBodyBytes (an import
// kMaxImportBytes); a JSON-library message loses its "[json.exception...]" prefix.
constexpr std::size_t kMaxBodyBytes = 1 << 20;
constexpr std::size_t kMaxImportBytes = 64 << 20;
// List pages: GET /specimens and GET /runs take limit (default, maximum) and offset.
constexpr std::int64_t kDefaultPage = 100;
constexpr std::int64_t kMaxPage = 1000;

std::string jsonMessage(const nlohmann::json::exception& e) {
  std::string text = e.what();
  if (text.rfind("[json.exception.", 0) == 0) {
    auto close = text.find("] ");
    if (close != std::string::npos) text = text.substr(close + 2);
  }
  return text;
}

// The media type of the request ("application/json"), lower case, without parameters.
std::string mediaType(const httplib::Request& req) {
  std::string type = req.get_header_value("Content-Type");
  type = type.substr(0, type.find(';'));
  while (!type.empty() && (type.back() == ' ' || type.back() == '\t')) type.pop_back();
  type.erase(0, type.find_first_not_of(" \t"));
  for (auto& c : type) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return type;
}

void requireMediaType(const httplib::Request& req, std::initializer_list<const char*> allowed) {
  std::string type = mediaType(req);
  std::string names;
  for (const char* a : allowed) {
    if (type == a) return;
    names += (names.empty() ? "" : " or ") + std::string(a);
  }
  throw ApiError(
      415, "unsupported-media-type",
      "the request body must be " + names + " (Content-Type: " + (type.empty() ? "none" : type) + ")");
}

// The JSON body of a POST; an empty body is {}. Keys outside `keys` are refused.
nlohmann::json parseBody(const httplib::Request& req, std::initializer_list<const char*> keys) {
  if (req.body.empty()) return nlohmann::json::object();
  requireMediaType(req, {"application/json"});
  nlohmann::json body;
  try {
    body = nlohmann::json::parse(req.body);
  } catch (const nlohmann::json::parse_error& e) {
    throw ApiError(400, "bad-json", "request body is not valid JSON: " + jsonMessage(e));
  }
  if (body.is_object() && keys.size() > 0) {
    for (const auto& [key, value] : body.items()) {
      bool known = false;
      std::string names;
      for (const char* k : keys) {
        known = known || key == k;
        names += (names.empty() ? "" : ", ") + std::string(k);
      }
      if (!known) throw ApiError(400, "unknown-key", "unknown key '" + key + "' (known: " + names + ")");
    }
  }
  return body;
}

// A body that must be empty or {}.
void emptyBody(const httplib::Request& req) {
  auto body = parseBody(req, {});
  if (!body.is_object() || !body.empty())
    throw ApiError(400, "unknown-key", "this request takes no body (or {})");
}

// List paging: X-Total-Count and, when more rows follow, X-Next-Offset.
void pageHeaders(httplib::Response& res, std::int64_t total, std::int64_t offset, std::size_t got) {
  res.set_header("X-Total-Count", std::to_string(total));
  if (offset + static_cast<std::int64_t>(got) < total)
    res.set_header("X-Next-Offset", std::to_string(offset + static_cast<std::int64_t>(got)));
}

// limit/offset of a list request.
std::pair<int, std::int64_t> page(const httplib::Request& req) {
  return {static_cast<int>(queryInt(req, "limit", kDefaultPage, 1, kMaxPage)),
          queryInt(req, "offset", 0, 0, INT64_MAX)};
}

bool isLoopback(const std::string& host) {
  return host == "localhost" || host == "::1" || host == "[::1]" || host.rfind("127.", 0) == 0;
}

// Connections get a thread each, at once, up to a bound: an idle or half-sent connection holds only its own
// thread (until the read timeout drops it), never the e-stop's or status's. Beyond the bound, connections
// wait for a free thread.
class ConnectionThreads final : public httplib::TaskQueue {
 public:
  explicit ConnectionThreads(std::size_t max_threads) : max_(max_threads) {}

  void enqueue(std::function<void()> fn) override {
    std::lock_guard lock(mutex_);
    if (active_ < max_) {
      ++active_;
      std::thread([this, fn = std::move(fn)]() mutable { run(std::move(fn)); }).detach();
    } else {
      backlog_.push_back(std::move(fn));
    }
  }

  void shutdown() override {
    std::unique_lock lock(mutex_);
    idle_.wait(lock, [&] { return active_ == 0; });
  }

 private:
  void run(std::function<void()> fn) {
    for (;;) {
      try {
        fn();
      } catch (...) {
      }
      std::lock_guard lock(mutex_);
      if (backlog_.empty()) {
        if (--active_ == 0) idle_.notify_all();
        return;
      }
      fn = std::move(backlog_.front());
      backlog_.pop_front();
    }
  }

  std::size_t max_;
  std::mutex mutex_;
  std::condition_variable idle_;
  std::size_t active_ = 0;
  std::deque<std::function<void()>> backlog_;
};

// Only SO_REUSEADDR (restart while old connections linger in TIME_WAIT). httplib's default adds SO_REUSEPORT,
// which lets a second daemon bind the same port and split the requests with the first.
void exclusiveSocketOptions(socket_t sock) {
  int yes = 1;
  ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
}

}  // namespace

struct ApiServer::Impl {
  Service& service;
  std::string token;
  std::string token_file;
  httplib::Server server;
  int listen_fd = -1;  // the listening socket, seen in the socket-options hook
  // Every request: the Host, then the bearer token or a dashboard session (and its CSRF token on a POST).
  web::Access access{token, token_file};

  using Handler = std::function<void(const httplib::Request&, httplib::Response&)>;

  // Wraps a handler: JSON errors for ApiError and anything unexpected; the daemon is unaffected.
  Handler wrap(Handler h, bool mutating, std::size_t max_body = kMaxBodyBytes) {
    return [this, h, mutating, max_body](const httplib::Request& req, httplib::Response& res) {
      if (auto refused = access.check(web::viewOf(req), mutating)) {
        sendJson(res, refused->body(), refused->status);
        return;
      }
      if (req.body.size() > max_body) {
        sendError(res, 413, "too-large",
                  "request body of " + std::to_string(req.body.size()) + " bytes exceeds the limit of " +
                      std::to_string(max_body) + " bytes");
        return;
      }
      try {
        h(req, res);
      } catch (const ApiError& e) {
        sendError(res, e.status(), e.code(), e.what());
      } catch (const nlohmann::json::exception& e) {
        sendError(res, 400, "bad-request", jsonMessage(e));
      } catch (const std::exception& e) {
        spdlog::error("api: {} {}: {}", req.method, req.path, e.what());
        sendError(res, 500, "internal", e.what());
      }
    };
  }

  void routes() {
    auto get = [this](const char* path, Handler h) { server.Get(path, wrap(std::move(h), false)); };
    auto post = [this](const char* path, Handler h, std::size_t max_body = kMaxBodyBytes) {
      server.Post(path, wrap(std::move(h), true, max_body));
    };
    get("/api/v1/status", [this](const httplib::Request&, httplib::Response& res) {
      auto s = service.status();
      s["token_file"] = token_file;
      sendJson(res, s);
    });
    get("/api/v1/devices",
        [this](const httplib::Request&, httplib::Response& res) { sendJson(res, service.devices()); });
    get("/api/v1/methods",
        [this](const httplib::Request&, httplib::Response& res) { sendJson(res, service.methodsInfo()); });
    get("/api/v1/specimens", [this](const httplib::Request& req, httplib::Response& res) {
      auto [limit, offset] = page(req);
      auto list = service.listSpecimens(limit, offset);
      pageHeaders(res, service.count("specimens"), offset, list.size());
      sendJson(res, list);
    });
    post("/api/v1/specimens", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.addSpecimen(parseBody(req, {})), 201);
    });
    // One request, one transaction: CSV text (text/csv, ?file=NAME for messages) or {"specimens": [...]}.
    post(
        "/api/v1/specimens/import",
        [this](const httplib::Request& req, httplib::Response& res) {
          requireMediaType(req, {"text/csv", "application/json"});
          if (mediaType(req) == "text/csv") {
            std::string file = req.has_param("file") ? req.get_param_value("file") : "import.csv";
            auto rows = parseSpecimenCsv(req.body, file);
            sendJson(res,
                     service.importSpecimens(std::move(rows),
                                             [file](int line) { return file + ":" + std::to_string(line); }),
                     201);
          } else {
            auto rows = checkSpecimenRows(parseBody(req, {"specimens"}));
            sendJson(res,
                     service.importSpecimens(std::move(rows),
                                             [](int i) { return "specimens[" + std::to_string(i) + "]"; }),
                     201);
          }
        },
        kMaxImportBytes);
    get(R"(/api/v1/specimens/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.getSpecimen(pathId(req)));
    });
    // A specimen's descriptive fields, and its label (README "Many benches": the way out of a conflict).
    post(R"(/api/v1/specimens/([^/]+)/edit)", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.editSpecimen(pathId(req), parseBody(req, {})));
    });
    post(R"(/api/v1/specimens/([^/]+)/relabel)", [this](const httplib::Request& req, httplib::Response& res) {
      auto body = parseBody(req, {"label"});
      if (!body.contains("label") || !body["label"].is_string())
        throw ApiError(400, "bad-request", "the body names the new label: {\"label\": \"...\"}");
      sendJson(res, service.relabelSpecimen(pathId(req), body["label"].get<std::string>()));
    });
    get("/api/v1/runs", [this](const httplib::Request& req, httplib::Response& res) {
      auto [limit, offset] = page(req);
      auto list = service.listRuns(limit, offset);
      pageHeaders(res, service.count("runs"), offset, list.size());
      sendJson(res, list);
    });
    post("/api/v1/runs", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(
          res,
          service.submitRun(parseBody(req, {"method", "specimen", "params", "calibration", "override_cert"})),
          201);
    });
    // Instrument certificates (README "Instrument certificates").
    post("/api/v1/instrument-certificates", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res,
               service.addCertificate(
                   parseBody(req, {"device", "id", "issued", "due", "standard", "class", "range_n", "lab"})),
               201);
    });
    get("/api/v1/instrument-certificates", [this](const httplib::Request&, httplib::Response& res) {
      sendJson(res, service.listCertificates());
    });
    // Lab replication (README "Many benches").
    get("/api/v1/lab/status",
        [this](const httplib::Request&, httplib::Response& res) { sendJson(res, service.labStatus()); });
    get("/api/v1/lab/benches",
        [this](const httplib::Request&, httplib::Response& res) { sendJson(res, service.labBenches()); });
    post("/api/v1/lab/push", [this](const httplib::Request& req, httplib::Response& res) {
      auto body = req.body.empty() ? nlohmann::json::object() : parseBody(req, {"timeout_s"});
      sendJson(res, service.labPush(body.value("timeout_s", 30.0)));
    });
    post("/api/v1/lab/fetch", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.labFetch(parseBody(req, {"runs", "specimen", "batch"})));
    });
    // What the lab database shares (README "Many benches"), through a short-lived connection of its own.
    get("/api/v1/lab/conflicts",
        [this](const httplib::Request&, httplib::Response& res) { sendJson(res, service.labConflicts()); });
    get("/api/v1/lab/specimens",
        [this](const httplib::Request&, httplib::Response& res) { sendJson(res, service.labSpecimens()); });
    get("/api/v1/lab/calibrations", [this](const httplib::Request&, httplib::Response& res) {
      sendJson(res, service.labCalibrations());
    });
    post(R"(/api/v1/lab/calibrations/([^/]+)/activate)",
         [this](const httplib::Request& req, httplib::Response& res) {
           emptyBody(req);
           sendJson(res, service.setLabCalibrationState(pathId(req), "active"));
         });
    post(R"(/api/v1/lab/calibrations/([^/]+)/retire)",
         [this](const httplib::Request& req, httplib::Response& res) {
           emptyBody(req);
           sendJson(res, service.setLabCalibrationState(pathId(req), "retired"));
         });
    // Calibrations (README "Calibration"): fit, list, show, activate, retire; stored runs predicted again.
    post("/api/v1/calibrations", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res,
               service.calibrate(parseBody(
                   req, {"model", "runs", "params", "scope", "validate_runs", "kfold", "note", "activate"})),
               201);
    });
    // The frame calibration is a job: accepted once its run is queued, then followed at its location.
    post("/api/v1/calibrations/frame", [this](const httplib::Request& req, httplib::Response& res) {
      auto job = service.calibrateFrame(parseBody(req, {"params", "stiffness_n_per_mm", "note"}));
      res.set_header("Location", job["location"].get<std::string>());
      sendJson(res, job, 202);
    });
    get(R"(/api/v1/calibrations/frame/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.frameCalibration(pathId(req)));
    });
    get("/api/v1/calibrations", [this](const httplib::Request&, httplib::Response& res) {
      sendJson(res, service.listCalibrations());
    });
    get(R"(/api/v1/calibrations/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.getCalibration(pathId(req)));
    });
    get(R"(/api/v1/calibrations/([^/]+)/report-data)",
        [this](const httplib::Request& req, httplib::Response& res) {
          sendJson(res, service.calibrationReportData(pathId(req)));
        });
    post(R"(/api/v1/calibrations/([^/]+)/activate)",
         [this](const httplib::Request& req, httplib::Response& res) {
           emptyBody(req);
           sendJson(res, service.setCalibrationState(pathId(req), "active"));
         });
    post(R"(/api/v1/calibrations/([^/]+)/retire)",
         [this](const httplib::Request& req, httplib::Response& res) {
           emptyBody(req);
           sendJson(res, service.setCalibrationState(pathId(req), "retired"));
         });
    post("/api/v1/repredict", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.repredict(parseBody(req, {"runs", "calibration"})));
    });
    // A recording made elsewhere (text/csv), stored as an imported run: ?specimen=N&method=M[&file=NAME]
    // [&map_force_n=HEADER&map_position_mm=HEADER&map_t_s=HEADER][&rate_hz=R][&invert_force=1].
    post(
        "/api/v1/runs/import",
        [this](const httplib::Request& req, httplib::Response& res) {
          requireMediaType(req, {"text/csv"});
          RecordingImport r;
          r.specimen = queryInt(req, "specimen", 0, 1, INT64_MAX);
          if (!req.has_param("specimen"))
            throw ApiError(400, "bad-request", "query parameter 'specimen' is required");
          if (!req.has_param("method"))
            throw ApiError(400, "bad-request", "query parameter 'method' is required");
          r.method = req.get_param_value("method");
          if (req.has_param("file")) r.file = req.get_param_value("file");
          if (req.has_param("map_force_n")) r.options.map.force_n = req.get_param_value("map_force_n");
          if (req.has_param("map_position_mm"))
            r.options.map.position_mm = req.get_param_value("map_position_mm");
          if (req.has_param("map_t_s")) r.options.map.t_s = req.get_param_value("map_t_s");
          if (req.has_param("rate_hz")) {
            const std::string v = req.get_param_value("rate_hz");
            char* end = nullptr;
            r.options.rate_hz = std::strtod(v.c_str(), &end);
            if (v.empty() || *end != '\0' || !(r.options.rate_hz > 0) || !std::isfinite(r.options.rate_hz))
              throw ApiError(400, "bad-request", "query parameter 'rate_hz' must be a positive number");
          }
          r.options.invert_force =
              req.has_param("invert_force") && req.get_param_value("invert_force") == "1";
          r.text = req.body;
          sendJson(res, service.importRecording(r), 201);
        },
        kMaxImportBytes);
    // A dataset file (application/json, config/datasets/): published results stored as an imported run of
    // its specimen, registered if needed: ?file=NAME[&specimen=N].
    post("/api/v1/runs/import-dataset", [this](const httplib::Request& req, httplib::Response& res) {
      requireMediaType(req, {"application/json"});
      const std::string file = req.has_param("file") ? req.get_param_value("file") : "dataset.json";
      const std::int64_t specimen =
          req.has_param("specimen") ? queryInt(req, "specimen", 0, 1, INT64_MAX) : std::int64_t{0};
      sendJson(res, service.importDataset(parseDataset(req.body, file), specimen), 201);
    });
    get(R"(/api/v1/runs/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.getRun(pathId(req)));
    });
    get(R"(/api/v1/runs/([^/]+)/samples)", [this](const httplib::Request& req, httplib::Response& res) {
      std::int64_t id = pathId(req);
      if (req.has_param("format") && req.get_param_value("format") == "csv") {
        res.set_content(service.runSamplesCsv(id), "text/csv");
        return;
      }
      sendJson(res, service.runSamples(id, queryInt(req, "after", -1, -1, INT64_MAX),
                                       static_cast<int>(queryInt(req, "limit", 100000, 1, 10000000))));
    });
    get(R"(/api/v1/runs/([^/]+)/tracks)", [this](const httplib::Request& req, httplib::Response& res) {
      std::int64_t id = pathId(req);
      if (req.has_param("format") && req.get_param_value("format") == "csv") {
        res.set_content(service.runTracksCsv(id), "text/csv");
        return;
      }
      sendJson(res, service.runTracks(id));
    });
    get(R"(/api/v1/runs/([^/]+)/live)", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.live(pathId(req), queryInt(req, "after", -1, -1, INT64_MAX),
                                 static_cast<int>(queryInt(req, "wait_ms", 500, 0, 30000))));
    });
    get(R"(/api/v1/runs/([^/]+)/report-data)", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.reportData(pathId(req)));
    });
    post(R"(/api/v1/runs/([^/]+)/abort)", [this](const httplib::Request& req, httplib::Response& res) {
      emptyBody(req);
      sendJson(res, service.abortRun(pathId(req)));
    });
    post(R"(/api/v1/runs/([^/]+)/resume)", [this](const httplib::Request& req, httplib::Response& res) {
      auto body = parseBody(req, {"override_cert"});
      if (!body.is_object()) throw ApiError(400, "bad-request", "the body must be an object (or empty)");
      std::string override_cert;
      if (body.contains("override_cert")) {
        const auto& o = body["override_cert"];
        if (!o.is_string() || o.get<std::string>().find_first_not_of(" \t") == std::string::npos)
          throw ApiError(422, "bad-input",
                         "override_cert: the reason for running without a valid certificate");
        override_cert = o.get<std::string>();
      }
      sendJson(res, service.resumeRun(pathId(req), override_cert));
    });
    get(R"(/api/v1/runs/([^/]+)/cycles)", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.runCycles(pathId(req), queryInt(req, "after", -1, -1, INT64_MAX),
                                      static_cast<int>(queryInt(req, "limit", 100000, 1, 1000000))));
    });
    post("/api/v1/estop", [this](const httplib::Request& req, httplib::Response& res) {
      // A malformed body still stops the bench: the e-stop never waits on a parse; the error follows.
      std::string reason;
      std::optional<ApiError> refused;
      try {
        auto body = parseBody(req, {"reason"});
        if (!body.is_object()) throw ApiError(400, "bad-request", "expected a JSON object");
        if (body.contains("reason")) {
          if (!body["reason"].is_string()) throw ApiError(400, "bad-request", "'reason' must be a string");
          reason = body["reason"].get<std::string>();
        }
      } catch (const ApiError& e) {
        refused = e;
      }
      auto state = service.estop(reason);
      if (refused)
        throw ApiError(refused->status(), refused->code(),
                       std::string(refused->what()) + " (the emergency stop is latched all the same)");
      sendJson(res, state);
    });
    post("/api/v1/estop/reset", [this](const httplib::Request& req, httplib::Response& res) {
      emptyBody(req);
      sendJson(res, service.resetEstop());
    });
    post("/api/v1/jog", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.jog(parseBody(req, {"distance_mm", "speed_mm_s"})));
    });
    post("/api/v1/retract", [this](const httplib::Request& req, httplib::Response& res) {
      sendJson(res, service.retract(parseBody(req, {"distance_mm", "speed_mm_s"})));
    });
    post("/api/v1/home", [this](const httplib::Request& req, httplib::Response& res) {
      emptyBody(req);
      sendJson(res, service.home());
    });
    web::addDashboardRoutes(server, service, access);
    server.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
      if (!res.body.empty()) return;
      // An unknown path or method is no answer for a foreign Host either.
      if (res.status == 404 || res.status == 405) {
        if (auto refused = access.checkHost(web::viewOf(req)))
          return sendJson(res, refused->body(), refused->status);
      }
      switch (res.status) {
        case 404: sendError(res, 404, "not-found", "no such endpoint: " + req.method + " " + req.path); break;
        case 405:
          sendError(res, 405, "method-not-allowed", req.method + " is not allowed on " + req.path);
          break;
        case 413:
          sendError(res, 413, "too-large",
                    "request body exceeds the limit of " + std::to_string(kMaxImportBytes) +
                        " bytes (an import; other requests " + std::to_string(kMaxBodyBytes) + ")");
          break;
        case 414: sendError(res, 414, "uri-too-long", "request URI too long"); break;
        case 400: sendError(res, 400, "bad-request", "malformed HTTP request"); break;
        default:
          sendError(res, res.status, "error",
                    "HTTP " + std::to_string(res.status) + " from the daemon's HTTP layer");
      }
    });
    server.set_payload_max_length(kMaxImportBytes);
    // Bounded per connection: a request's bytes must keep coming (each read waits at most 2 s), an idle
    // keep-alive connection is closed after 2 s, and one connection serves at most 100 requests.
    server.set_read_timeout(2, 0);
    server.set_write_timeout(5, 0);
    server.set_keep_alive_timeout(2);
    server.set_keep_alive_max_count(100);
    server.set_socket_options([this](socket_t sock) {
      exclusiveSocketOptions(sock);
      listen_fd = sock;
    });
    server.new_task_queue = [] { return new ConnectionThreads(kMaxConnections); };
  }
};

ApiServer::ApiServer(Service& service, std::string token, std::string token_file)
    : impl_(new Impl{service, std::move(token), std::move(token_file), {}}) {
  impl_->routes();
}

ApiServer::~ApiServer() {
  stop();
}

int ApiServer::bind(const std::string& host, int port) {
  int bound = port;
  if (port == 0) {
    bound = impl_->server.bind_to_any_port(host.c_str());
    if (bound < 0) throw std::runtime_error("cannot bind " + host + " to any port");
  } else if (!impl_->server.bind_to_port(host.c_str(), port)) {
    throw std::runtime_error("cannot listen on " + host + ":" + std::to_string(port) +
                             " (address in use or not available)");
  }
  // httplib listens with a backlog of 5: a burst of connections would have its SYNs dropped and retried a
  // second later, e-stop included. A second listen() on the same socket raises the backlog.
  if (impl_->listen_fd >= 0) ::listen(impl_->listen_fd, static_cast<int>(kMaxConnections));
  impl_->access.setListen(host, bound);
  return bound;
}

void ApiServer::requireTokenForReads(bool required) {
  impl_->access.setWide(required);
}

bool isLoopbackHost(const std::string& host) {
  return isLoopback(host);
}

void ApiServer::serve() {
  impl_->server.listen_after_bind();
}
void ApiServer::stop() {
  if (impl_) impl_->server.stop();
}

std::string newToken() {
  std::random_device rd;
  std::string token;
  static const char* hex = "0123456789abcdef";
  for (int i = 0; i < 32; ++i) {
    unsigned v = rd();
    token += hex[v & 15];
    token += hex[(v >> 4) & 15];
  }
  return token;
}

void writeTokenFile(const std::string& path, const std::string& token, bool group_readable) {
  // Written beside, then renamed over: a reader never sees a half-written token.
  std::string tmp = path + ".new";
  ::unlink(tmp.c_str());
  const mode_t mode = group_readable ? 0640 : 0600;
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) throw std::runtime_error("cannot write token file '" + path + "'");
  ::fchmod(fd, mode);
  std::string line = token + "\n";
  bool ok = ::write(fd, line.data(), line.size()) == static_cast<ssize_t>(line.size());
  ::close(fd);
  if (!ok || ::rename(tmp.c_str(), path.c_str()) != 0) {
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot write token file '" + path + "'");
  }
}

}  // namespace metabench::daemon
