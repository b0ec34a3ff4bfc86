// metabenchd: the bench daemon. Owns the bench described by its config, keeps the run queue, stores every
// sample in SQLite and serves the local HTTP/JSON API.
#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>
#include <tuple>

#include <spdlog/spdlog.h>
#include <CLI/CLI.hpp>

#include "config/bench_config.h"
#include "daemon/api.h"
#include "daemon/bench.h"
#include "daemon/service.h"

namespace {

metabench::daemon::ApiServer* g_server = nullptr;

void onSignal(int) {
  if (g_server) g_server->stop();
}

std::string defaultConfig(const char* argv0) {
  // The working directory's config/, then the source tree's, then where `cmake --install` put it.
  namespace fs = std::filesystem;
  for (fs::path p :
       {fs::path("config/bench.sim.toml"), fs::path(METABENCH_SOURCE_DIR) / "config/bench.sim.toml",
        fs::path(METABENCH_DATA_DIR) / "bench.sim.toml"}) {
    if (fs::exists(p)) return p.string();
  }
  (void)argv0;
  return "config/bench.sim.toml";
}

struct AddressInUse : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Fails (AddressInUse, else std::runtime_error) when host:port cannot be bound exclusively, e.g. another
// daemon listens there.
void probePort(const std::string& host, int port) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE;
  addrinfo* found = nullptr;
  if (::getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &found) != 0 || !found)
    throw std::runtime_error("cannot resolve listen address '" + host + "'");
  int fd = ::socket(found->ai_family, found->ai_socktype | SOCK_CLOEXEC, found->ai_protocol);
  int yes = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  int rc = fd < 0 ? -1 : ::bind(fd, found->ai_addr, found->ai_addrlen);
  int err = errno;
  if (fd >= 0) ::close(fd);
  ::freeaddrinfo(found);
  if (rc != 0 && err == EADDRINUSE) {
    throw AddressInUse("cannot listen on " + host + ":" + std::to_string(port) +
                       ": the address is in use (another metabenchd or program listens there)");
  }
  if (rc != 0) {
    throw std::runtime_error("cannot listen on " + host + ":" + std::to_string(port) + ": " +
                             std::strerror(err));
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"metabenchd: the metabench bench daemon"};
  std::string config_path = defaultConfig(argv[0]);
  std::string db_path = "metabench.db";
  std::string listen;
  std::string time;
  std::string token_file;
  std::string log_level = "info";
  bool token_group_readable = false;
  app.add_option("--config", config_path,
                 "bench config (TOML); default config/bench.sim.toml, the simulated bench");
  app.add_option("--db", db_path, "SQLite database file (created if missing)");
  app.add_option("--listen", listen, "HOST:PORT of the API (default from [api] listen, 127.0.0.1:18080)");
  app.add_option("--time", time, "override [bench] time")->check(CLI::IsMember({"real", "simulated"}));
  app.add_option("--token-file", token_file, "where to write the API token (default DB.token)");
  app.add_flag("--token-group-readable", token_group_readable,
               "write the token file with mode 0640 (readable by the daemon's group; the service does)");
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;  // bad arguments are bad input, exit code 2
  }
  spdlog::set_level(spdlog::level::from_str(log_level));
  // A file-size limit (ulimit -f, systemd LimitFSIZE) reached by the database would otherwise kill the
  // daemon with SIGXFSZ, losing every sample not yet committed; ignored, the write fails with EFBIG and
  // storage treats it as any failing disk (retries, faults, stops the run, writes everything when it can).
  std::signal(SIGXFSZ, SIG_IGN);

  using namespace metabench;
  std::unique_ptr<daemon::Service> service;
  std::string host = "127.0.0.1";
  int port = 18080;
  try {
    std::ifstream in(config_path, std::ios::binary);
    if (!in) throw config::ConfigError(config_path, 0, "", "cannot open file");
    std::stringstream text;
    text << in.rdbuf();
    auto root = config::Section::parse(text.str(), config_path);
    config::BenchConfig cfg = config::parseBenchConfig(root);
    if (token_file.empty()) token_file = cfg.api.token_file.empty() ? db_path + ".token" : cfg.api.token_file;
    host = cfg.api.host;
    port = cfg.api.port;
    if (!listen.empty()) {
      try {
        std::tie(host, port) = config::parseListen(listen);
      } catch (const std::invalid_argument& e) {
        std::cerr << "metabenchd: --listen: " << e.what() << "\n";
        return 2;
      }
    }
    std::optional<config::TimeBase> override;
    if (!time.empty()) override = time == "real" ? config::TimeBase::kReal : config::TimeBase::kSimulated;
    // Refuse before anything is touched: a port another process listens on (no shared ports), then a
    // database another daemon holds (its lock, taken for this daemon's lifetime), then the devices.
    if (port != 0) probePort(host, port);
    auto storage = std::make_unique<daemon::Storage>(db_path);
    auto bench = std::make_unique<daemon::Bench>(std::move(cfg), text.str(), override);
    service = std::make_unique<daemon::Service>(std::move(bench), std::move(storage));
  } catch (const config::ConfigError& e) {
    std::cerr << "metabenchd: config error: " << e.what() << "\n";
    return 2;
  } catch (const AddressInUse& e) {
    std::cerr << "metabenchd: cannot start: " << e.what() << "\n";
    return 3;
  } catch (const daemon::DatabaseInUse& e) {
    std::cerr << "metabenchd: cannot start: " << e.what() << "\n";
    return 3;
  } catch (const std::exception& e) {
    std::cerr << "metabenchd: cannot start: " << e.what() << "\n";
    return 2;
  }

  try {
    // The token file is written only once the address is ours: a daemon that cannot start never replaces
    // the token of one that runs.
    std::string token = daemon::newToken();
    daemon::ApiServer server(*service, token, std::filesystem::absolute(token_file).string());
    if (!daemon::isLoopbackHost(host)) {
      // Reachable from other machines: the token guards reads too, and the operator is told.
      server.requireTokenForReads(true);
      std::cerr << "metabenchd: warning: the API listens on " << host
                << ", reachable beyond this machine; every request needs the bearer token from " << token_file
                << "\n";
    }
    int bound = server.bind(host, port);
    daemon::writeTokenFile(token_file, token, token_group_readable);
    g_server = &server;
    std::signal(SIGINT, onSignal);
    std::signal(SIGTERM, onSignal);
    spdlog::info("metabenchd: bench '{}' ({} time), database {}, listening on http://{}:{}",
                 service->bench().config().name, service->bench().simulatedTime() ? "simulated" : "real",
                 db_path, host, bound);
    std::cout << "listening on http://" << host << ":" << bound << std::endl;
    server.serve();
    g_server = nullptr;
  } catch (const std::exception& e) {
    std::cerr << "metabenchd: " << e.what() << "\n";
    return 2;
  }
  spdlog::info("metabenchd: stopping");
  service.reset();
  return 0;
}
