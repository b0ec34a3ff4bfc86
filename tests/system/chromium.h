// Test helper: headless Chromium driven through the DevTools protocol over a pipe (--remote-debugging-pipe:
// the browser reads NUL-terminated JSON commands on fd 3 and writes replies and events on fd 4).
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

namespace metabench::testing {

inline constexpr const char* kChromiumPath = "/usr/bin/chromium";

class Chromium {
 public:
  // Starts the browser with a fresh profile in `profile_dir`; its output goes to `log`.
  Chromium(const std::filesystem::path& profile_dir, const std::filesystem::path& log) {
    int to_browser[2], from_browser[2];
    if (::pipe(to_browser) != 0 || ::pipe(from_browser) != 0) throw std::runtime_error("pipe failed");
    std::vector<std::string> args = {kChromiumPath,
                                     "--headless",
                                     "--no-sandbox",
                                     "--disable-gpu",
                                     "--disable-quic",
                                     "--no-first-run",
                                     "--disable-background-networking",
                                     "--disable-component-update",
                                     "--disable-sync",
                                     "--disable-extensions",
                                     "--remote-debugging-pipe",
                                     "--user-data-dir=" + profile_dir.string(),
                                     "about:blank"};
    pid_ = ::fork();
    if (pid_ == 0) {
      // Out of the way of 3 and 4 first, then onto them (dup2 leaves them open across exec).
      const int in = ::fcntl(to_browser[0], F_DUPFD, 10), out = ::fcntl(from_browser[1], F_DUPFD, 10);
      ::dup2(in, 3);
      ::dup2(out, 4);
      const int log_fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(log_fd, 1);
      ::dup2(log_fd, 2);
      for (int fd = 5; fd < 1024; ++fd) ::close(fd);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(argv[0], argv.data());
      ::_exit(127);
    }
    ::close(to_browser[0]);
    ::close(from_browser[1]);
    write_fd_ = to_browser[1];
    read_fd_ = from_browser[0];
    ::fcntl(write_fd_, F_SETFD, FD_CLOEXEC);
    ::fcntl(read_fd_, F_SETFD, FD_CLOEXEC);
  }

  ~Chromium() {
    if (pid_ > 0) {
      try {
        send("Browser.close", nlohmann::json::object(), "", 5);
      } catch (...) {
      }
      for (int i = 0; i < 100; ++i) {
        int status;
        if (::waitpid(pid_, &status, WNOHANG) == pid_) {
          pid_ = -1;
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      if (pid_ > 0) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, nullptr, 0);
      }
    }
    if (write_fd_ >= 0) ::close(write_fd_);
    if (read_fd_ >= 0) ::close(read_fd_);
  }
  Chromium(const Chromium&) = delete;
  Chromium& operator=(const Chromium&) = delete;

  // Sends a command (to a page when `session` is given) and returns its "result"; throws on an error reply
  // or when no reply comes within `timeout_s`.
  nlohmann::json send(const std::string& method, const nlohmann::json& params = nlohmann::json::object(),
                      const std::string& session = "", double timeout_s = 30) {
    const int id = ++next_id_;
    nlohmann::json message{{"id", id}, {"method", method}, {"params", params}};
    if (!session.empty()) message["sessionId"] = session;
    std::string text = message.dump();
    text.push_back('\0');
    for (std::size_t done = 0; done < text.size();) {
      const ssize_t n = ::write(write_fd_, text.data() + done, text.size() - done);
      if (n <= 0) throw std::runtime_error("the browser's pipe closed (" + method + ")");
      done += static_cast<std::size_t>(n);
    }
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                               std::chrono::duration<double>(timeout_s));
    for (;;) {
      nlohmann::json reply = nextMessage(deadline, method);
      if (!reply.contains("id") || reply["id"] != id) continue;  // an event, or another command's reply
      if (reply.contains("error")) throw std::runtime_error(method + ": " + reply["error"].dump());
      return reply.value("result", nlohmann::json::object());
    }
  }

  // A new tab in `context` ("" the default one), attached in flat mode: returns its session id.
  std::string openPage(const std::string& context = "") {
    nlohmann::json params{{"url", "about:blank"}};
    if (!context.empty()) params["browserContextId"] = context;
    const std::string target = send("Target.createTarget", params)["targetId"];
    return send("Target.attachToTarget", {{"targetId", target}, {"flatten", true}})["sessionId"];
  }

  // Evaluates `expression` in the page (awaiting a promise) and returns its value.
  nlohmann::json evaluate(const std::string& session, const std::string& expression) {
    auto r = send("Runtime.evaluate",
                  {{"expression", expression}, {"returnByValue", true}, {"awaitPromise", true}}, session);
    if (r.contains("exceptionDetails"))
      throw std::runtime_error("page script failed: " + r["exceptionDetails"].dump());
    return r["result"].value("value", nlohmann::json());
  }

  // Evaluates `expression` until it is true, at most `timeout_s`; false when it never was.
  bool waitFor(const std::string& session, const std::string& expression, double timeout_s) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < deadline) {
      try {
        if (evaluate(session, "!!(" + expression + ")") == true) return true;
      } catch (const std::runtime_error&) {
        // The page may be between documents.
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }

 private:
  nlohmann::json nextMessage(std::chrono::steady_clock::time_point deadline, const std::string& what) {
    for (;;) {
      const auto nul = buffer_.find('\0');
      if (nul != std::string::npos) {
        std::string text = buffer_.substr(0, nul);
        buffer_.erase(0, nul + 1);
        return nlohmann::json::parse(text);
      }
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) throw std::runtime_error("no reply from the browser to " + what);
      pollfd p{read_fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      char chunk[65536];
      const ssize_t n = ::read(read_fd_, chunk, sizeof chunk);
      if (n <= 0) throw std::runtime_error("the browser's pipe closed (" + what + ")");
      buffer_.append(chunk, static_cast<std::size_t>(n));
    }
  }

  pid_t pid_ = -1;
  int write_fd_ = -1, read_fd_ = -1;
  int next_id_ = 0;
  std::string buffer_;
};

// Decodes base64 (as Page.captureScreenshot sends its picture).
inline std::string base64Decode(const std::string& text) {
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  std::string out;
  unsigned bits = 0;
  int count = 0;
  for (char c : text) {
    const int v = value(c);
    if (v < 0) continue;
    bits = (bits << 6) | static_cast<unsigned>(v);
    count += 6;
    if (count >= 8) {
      count -= 8;
      out.push_back(static_cast<char>((bits >> count) & 0xff));
    }
  }
  return out;
}

}  // namespace metabench::testing
