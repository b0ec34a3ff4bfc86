// Specimen import and list paging through the HTTP API, in process: build/tests/bench/bench_import [ROWS]
// (default 200000). Prints the time of each step; exits non-zero when a step does not do what it should.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <httplib.h>
#include <spdlog/spdlog.h>

#include "config/bench_config.h"
#include "daemon/api.h"
#include "daemon/bench.h"
#include "daemon/service.h"
#include "daemon/specimen_import.h"
#include "tests/fixtures/scratch_dir.h"

using namespace metabench;
using Clock = std::chrono::steady_clock;

namespace {

double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string csvRows(int rows) {
  std::string csv =
      "label,type,model,material,batch,arm_angle_deg,bridge_length_ratio,bridge_thickness_factor\n";
  csv.reserve(static_cast<std::size_t>(rows) * 64);
  char line[160];
  for (int i = 0; i < rows; ++i) {
    std::snprintf(line, sizeof line, "IMP-%07d,bistable_spring,bit-cell,PLA,bench,%d,%.2f,%.2f\n", i,
                  30 + i % 11, 0.2 + 0.01 * (i % 20), 0.8 + 0.02 * (i % 10));
    csv += line;
  }
  return csv;
}

}  // namespace

int main(int argc, char** argv) {
  const int rows = argc > 1 ? std::atoi(argv[1]) : 200000;
  spdlog::set_level(spdlog::level::warn);
  metabench::testing::ScratchDir dir("import-bench");  // kept when a check fails
  const std::string config_path = std::string(METABENCH_SOURCE_DIR) + "/config/bench.sim.toml";
  std::ifstream in(config_path);
  std::stringstream text;
  text << in.rdbuf();
  auto cfg = config::parseBenchConfig(config::Section::parse(text.str(), config_path));
  auto bench = std::make_unique<daemon::Bench>(std::move(cfg), text.str(), config::TimeBase::kSimulated);
  daemon::Service service(std::move(bench), (dir / "bench.db").string());
  const std::string token = "bench-token";
  daemon::ApiServer server(service, token, (dir / "token").string());
  const int port = server.bind("127.0.0.1", 0);
  std::thread serving([&] { server.serve(); });

  httplib::Client http("127.0.0.1", port);
  http.set_read_timeout(600, 0);
  http.set_write_timeout(600, 0);
  httplib::Headers auth{{"Authorization", "Bearer " + token}};
  for (int i = 0; i < 200 && !http.Get("/api/v1/status"); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));

  int failures = 0;
  auto t0 = Clock::now();
  const std::string csv = csvRows(rows);
  std::printf("generated %d rows, %.1f MB of CSV in %.2f s\n", rows, csv.size() / 1e6, since(t0));

  t0 = Clock::now();
  auto parsed = daemon::parseSpecimenCsv(csv, "bench.csv");
  std::printf("parse and check only (no storage):        %7.2f s  (%zu rows)\n", since(t0), parsed.size());

  t0 = Clock::now();
  auto res = http.Post("/api/v1/specimens/import?file=bench.csv", auth, csv, "text/csv");
  double import_s = since(t0);
  bool ok = res && res->status == 201 && nlohmann::json::parse(res->body)["imported"] == rows;
  failures += !ok;
  std::printf("POST /specimens/import, one transaction:  %7.2f s  (%.0f rows/s) %s\n", import_s,
              rows / import_s, ok ? "ok" : "FAILED");

  t0 = Clock::now();
  res = http.Post("/api/v1/specimens/import?file=bench.csv", auth, csv, "text/csv");
  ok = res && res->status == 409;
  failures += !ok;
  std::printf("the same file again, refused whole (409): %7.2f s  %s\n", since(t0), ok ? "ok" : "FAILED");

  t0 = Clock::now();
  std::size_t listed = 0;
  int pages = 0;
  for (std::int64_t offset = 0;; ++pages) {
    auto page = http.Get(("/api/v1/specimens?limit=1000&offset=" + std::to_string(offset)).c_str(), auth);
    if (!page || page->status != 200) break;
    auto list = nlohmann::json::parse(page->body);
    listed += list.size();
    offset += static_cast<std::int64_t>(list.size());
    if (list.size() < 1000) break;
  }
  ok = listed == static_cast<std::size_t>(rows);
  failures += !ok;
  std::printf("GET /specimens, every page of 1000:       %7.2f s  (%d pages, %zu rows) %s\n", since(t0),
              pages + 1, listed, ok ? "ok" : "FAILED");

  server.stop();
  serving.join();
  if (failures) dir.keep();
  return failures ? 1 : 0;
}
