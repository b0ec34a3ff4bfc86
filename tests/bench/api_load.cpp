// API latency under hostile load: metabenchd on the simulated bench, with N idle connections and M half-sent
// requests held open, answering GET /status and POST /estop (+ reset). Prints p50 / p99 / max latency.
//
//   build/tests/bench/bench_api_load [idle=32] [half_sent=100] [trials=200]
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <httplib.h>

#include "tests/fixtures/scratch_dir.h"
#include "tests/system/loopback.h"

namespace {

std::string readFile(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void summary(const char* what, std::vector<double> ms) {
  std::sort(ms.begin(), ms.end());
  auto at = [&](double q) { return ms[std::min(ms.size() - 1, static_cast<std::size_t>(q * ms.size()))]; };
  std::printf("%-22s n=%zu  p50 %.2f ms  p99 %.2f ms  max %.2f ms\n", what, ms.size(), at(0.5), at(0.99),
              ms.back());
}

}  // namespace

int main(int argc, char** argv) {
  int idle = argc > 1 ? std::atoi(argv[1]) : 32;
  int half = argc > 2 ? std::atoi(argv[2]) : 100;
  int trials = argc > 3 ? std::atoi(argv[3]) : 200;
  metabench::testing::ScratchDir dir("api-load");  // kept when the daemon does not answer
  std::string config = std::string(METABENCH_SOURCE_DIR) + "/config/bench.sim.toml";
  std::string db = (dir / "bench.db").string();
  pid_t pid = ::fork();
  if (pid == 0) {
    std::freopen((dir / "out").c_str(), "w", stdout);
    std::freopen((dir / "err").c_str(), "w", stderr);
    ::execl(METABENCHD_PATH, METABENCHD_PATH, "--config", config.c_str(), "--db", db.c_str(), "--listen",
            "127.0.0.1:0", "--log-level", "warn", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  int port = 0;
  for (int i = 0; i < 500 && port == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    std::string out = readFile(dir / "out");
    auto pos = out.find("listening on http://127.0.0.1:");
    if (pos != std::string::npos && out.find('\n', pos) != std::string::npos)
      port = std::atoi(out.c_str() + pos + 30);
  }
  if (port == 0) {
    std::fprintf(stderr, "metabenchd did not start: %s\n", readFile(dir / "err").c_str());
    return 1;
  }
  std::string token = readFile(db + ".token");
  token.erase(token.find_last_not_of('\n') + 1);

  std::vector<int> held;
  for (int i = 0; i < idle; ++i) held.push_back(metabench::testing::connectLoopback(port));
  for (int i = 0; i < half; ++i) {
    int fd = metabench::testing::connectLoopback(port);
    std::string partial = "POST /api/v1/runs HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n{\"meth";
    if (fd >= 0) (void)::send(fd, partial.data(), partial.size(), 0);
    held.push_back(fd);
  }
  std::printf("load: %d idle connections, %d half-sent requests (re-opened as the daemon drops them)\n", idle,
              half);
  std::vector<double> status_ms, estop_ms;
  httplib::Headers auth{{"Authorization", "Bearer " + token}};
  for (int t = 0; t < trials; ++t) {
    // Keep the load up: the daemon closes stalled connections after its read timeout.
    if (t % 20 == 0) {
      for (int& fd : held) {
        char probe;
        if (fd < 0 || ::recv(fd, &probe, 1, MSG_PEEK | MSG_DONTWAIT) == 0) {
          if (fd >= 0) ::close(fd);
          fd = metabench::testing::connectLoopback(port);
        }
      }
    }
    httplib::Client http("127.0.0.1", port);  // a fresh connection each time, as the CLI makes
    auto t0 = std::chrono::steady_clock::now();
    auto s = http.Get("/api/v1/status", auth);
    auto t1 = std::chrono::steady_clock::now();
    auto e = http.Post("/api/v1/estop", auth, "{}", "application/json");
    auto t2 = std::chrono::steady_clock::now();
    if (!s || s->status != 200 || !e || e->status != 200) {
      std::fprintf(stderr, "request failed at trial %d\n", t);
      break;
    }
    http.Post("/api/v1/estop/reset", auth, "{}", "application/json");
    status_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    estop_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
  for (int fd : held)
    if (fd >= 0) ::close(fd);
  ::kill(pid, SIGTERM);
  ::waitpid(pid, nullptr, 0);
  if (status_ms.empty()) {
    dir.keep();
    return 1;
  }
  summary("GET /status", status_ms);
  summary("POST /estop", estop_ms);
  return 0;
}
