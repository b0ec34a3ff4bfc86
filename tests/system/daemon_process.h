// Test helper: runs metabenchd as a child process on a free loopback port, and runs the metabench CLI.
#pragma once

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <sqlite3.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "tests/fixtures/test_dir.h"
#include "tests/system/loopback.h"

namespace metabench::testing {

// TEMP/metabench-NAME-PID, empty; removed when it goes out of scope unless the test failed.
inline TestDir tempDir(const std::string& name) {
  return TestDir(name);
}

inline void writeFile(const std::filesystem::path& path, const std::string& text) {
  std::ofstream(path) << text;
}

inline std::string readFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The simulated bench's config in `time` ("simulated" or "real"), with `extra` appended.
inline std::string simConfig(const std::string& time = "simulated", const std::string& extra = "") {
  std::string text = readFile(std::string(METABENCH_SOURCE_DIR) + "/config/bench.sim.toml");
  auto pos = text.find("time = \"real\"");
  text.replace(pos, 13, "time = \"" + time + "\"");
  return text + extra;
}

// The token a daemon wrote, without its newline.
inline std::string readToken(const std::filesystem::path& file) {
  std::string t = readFile(file);
  t.erase(t.find_last_not_of("\n") + 1);
  return t;
}

// One value from the database, read-only (-1 / empty when there is none).
inline std::int64_t scalar(const std::string& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr);
  std::int64_t v = -1;
  if (st && sqlite3_step(st) == SQLITE_ROW) v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  sqlite3_close(db);
  return v;
}

inline std::string text(const std::string& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr);
  std::string v;
  if (st && sqlite3_step(st) == SQLITE_ROW) v = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
  sqlite3_finalize(st);
  sqlite3_close(db);
  return v;
}

struct CommandResult {
  int exit_code;
  std::string out;
};

// Runs a shell command line, capturing stdout (stderr goes to the test log).
inline CommandResult runCommand(const std::string& command) {
  FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) throw std::runtime_error("popen failed: " + command);
  std::string out;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, n);
  int status = ::pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

class DaemonProcess {
 public:
  // `env`: NAME=VALUE entries added to the daemon's environment.
  DaemonProcess(const std::filesystem::path& dir, const std::string& config_path, const std::string& db_path,
                std::vector<std::string> extra = {}, std::vector<std::string> env = {})
      : out_(dir / "daemon.out"), err_(dir / "daemon.err") {
    std::vector<std::string> args = {METABENCHD_PATH, "--config",    config_path, "--db",
                                     db_path,         "--log-level", "warn"};
    bool listen_given = false;
    for (const auto& a : extra) listen_given = listen_given || a == "--listen";
    if (!listen_given) args.insert(args.end(), {"--listen", "127.0.0.1:0"});
    args.insert(args.end(), extra.begin(), extra.end());
    std::filesystem::remove(out_);  // a previous daemon's address must not be read as this one's
    std::filesystem::remove(err_);
    pid_ = ::fork();
    if (pid_ == 0) {
      std::freopen(out_.c_str(), "w", stdout);
      std::freopen(err_.c_str(), "w", stderr);
      for (auto& e : env) ::putenv(e.data());
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(argv[0], argv.data());
      ::_exit(127);
    }
    auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (std::chrono::steady_clock::now() < deadline) {
      std::string text = readFile(out_);
      auto pos = text.find("listening on ");
      if (pos != std::string::npos && text.find('\n', pos) != std::string::npos) {
        url_ = text.substr(pos + 13, text.find('\n', pos) - pos - 13);
        port_ = std::stoi(url_.substr(url_.rfind(':') + 1));
        return;
      }
      int status;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
        pid_ = -1;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    throw std::runtime_error("metabenchd did not start: " + readFile(err_));
  }
  ~DaemonProcess() { stop(SIGTERM); }

  bool running() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }
  int exitCode() const { return exit_code_; }
  std::string stderrText() const { return readFile(err_); }
  std::string stdoutText() const { return readFile(out_); }  // the log goes there
  const std::string& url() const { return url_; }
  int port() const { return port_; }

  // Sends `sig` and reaps the process.
  void stop(int sig) {
    if (pid_ <= 0) return;
    ::kill(pid_, sig);
    int status;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
  }

  // Sends `sig` and reaps the process if it exits within `timeout_s` (true, exit code in exitCode()); else
  // kills it with SIGKILL and returns false.
  bool stopWithin(int sig, double timeout_s) {
    if (pid_ <= 0) return true;
    ::kill(pid_, sig);
    auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    int status = 0;
    while (std::chrono::steady_clock::now() < deadline) {
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
        pid_ = -1;
        return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    stop(SIGKILL);
    return false;
  }

  // Runs the CLI against this daemon.
  CommandResult cli(const std::string& args) const {
    return runCommand("METABENCH_SERVER=" + url_ + " " + METABENCH_CLI_PATH + " " + args);
  }

 private:
  std::filesystem::path out_, err_;
  pid_t pid_ = -1;
  int exit_code_ = 0;
  std::string url_;
  int port_ = 0;
};

// A daemon on a fresh simulated bench (simulated time) in its own folder.
struct SimBench {
  TestDir dir;  // declared first: it goes last, after the daemon
  std::string db;
  std::unique_ptr<DaemonProcess> daemon;
};

// The simulated bench with some [world] values changed: {"key = old", "key = new"} pairs; `extra` appended
// to the config (more tables: a camera, [tracking]).
inline SimBench startSimBench(const std::string& name,
                              const std::vector<std::pair<std::string, std::string>>& world = {},
                              const std::string& extra = "") {
  SimBench b;
  b.dir = tempDir(name);
  b.db = (b.dir / "bench.db").string();
  std::string config = simConfig("simulated", extra);
  for (const auto& [from, to] : world) {
    const auto at = config.find(from);
    if (at == std::string::npos) throw std::runtime_error("no '" + from + "' in the config");
    config.replace(at, from.size(), to);
  }
  writeFile(b.dir / "bench.toml", config);
  b.daemon = std::make_unique<DaemonProcess>(b.dir, (b.dir / "bench.toml").string(), b.db);
  return b;
}

}  // namespace metabench::testing
