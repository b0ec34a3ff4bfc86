// Pseudo-terminal emulator base.
#include "tests/drivers/emulators/pty_emulator.h"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <cstdlib>
#include <stdexcept>

namespace metabench::testing {

PtyEmulator::PtyEmulator(std::string terminators) : terminators_(std::move(terminators)) {
  master_ = ::posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (master_ < 0 || ::grantpt(master_) != 0 || ::unlockpt(master_) != 0)
    throw std::runtime_error("posix_openpt failed");
  slave_path_ = ::ptsname(master_);
  keep_slave_ = ::open(slave_path_.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (keep_slave_ < 0) throw std::runtime_error("cannot open pty slave");
  termios tio{};
  ::tcgetattr(keep_slave_, &tio);
  ::cfmakeraw(&tio);
  ::tcsetattr(keep_slave_, TCSANOW, &tio);
}

PtyEmulator::~PtyEmulator() {
  stopThread();
  if (master_ >= 0) ::close(master_);
  if (keep_slave_ >= 0) ::close(keep_slave_);
}

void PtyEmulator::start(int tick_ms) {
  running_ = true;
  thread_ = std::thread([this, tick_ms] { run(tick_ms); });
}

void PtyEmulator::stopThread() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
}

void PtyEmulator::disconnect() {
  // The emulator thread may be inside poll() on the master, which keeps the file alive after a close()
  // here and delays the hang-up. So the thread closes it itself; wait until it has.
  if (!running_) {
    std::lock_guard lock(write_mutex_);
    if (master_ >= 0) ::close(master_);
    master_ = -1;
    return;
  }
  disconnect_requested_ = true;
  while (true) {
    {
      std::lock_guard lock(write_mutex_);
      if (master_ < 0) return;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
}

void PtyEmulator::record(const std::string& text) {
  std::lock_guard lock(log_mutex_);
  log_.emplace_back(std::chrono::steady_clock::now(), text);
}

std::vector<std::string> PtyEmulator::received() {
  std::lock_guard lock(log_mutex_);
  std::vector<std::string> out;
  for (auto& [t, s] : log_) out.push_back(s);
  return out;
}

void PtyEmulator::clearReceived() {
  std::lock_guard lock(log_mutex_);
  log_.clear();
}

std::chrono::steady_clock::time_point PtyEmulator::receivedAt(const std::string& needle,
                                                              std::chrono::steady_clock::time_point since) {
  std::lock_guard lock(log_mutex_);
  for (auto& [t, s] : log_) {
    if (t >= since && s.find(needle) != std::string::npos) return t;
  }
  return {};
}

bool PtyEmulator::sendRaw(const std::string& text) {
  std::lock_guard lock(write_mutex_);
  if (master_ < 0) return false;
  std::size_t done = 0;
  auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(200);
  while (done < text.size()) {
    ssize_t n = ::write(master_, text.data() + done, text.size() - done);
    if (n > 0) {
      done += static_cast<std::size_t>(n);
      continue;
    }
    if (std::chrono::steady_clock::now() > deadline) return false;
    pollfd p{master_, POLLOUT, 0};
    ::poll(&p, 1, 5);
  }
  return true;
}

void PtyEmulator::reply(const std::string& text) {
  if (faults_.no_reply) return;
  if (int d = faults_.delay_ms.load(); d > 0) std::this_thread::sleep_for(std::chrono::milliseconds(d));
  if (faults_.overlong) sendRaw(std::string(1000, 'x'));
  if (faults_.garbage || faults_.garbage_only) sendRaw("\x01\xfe#~garbage!\r\n");
  if (faults_.garbage_only) return;
  if (faults_.partial) {
    sendRaw(text.substr(0, text.size() / 2));
    return;
  }
  sendRaw(text);
}

void PtyEmulator::run(int tick_ms) {
  auto next_tick = std::chrono::steady_clock::now();
  while (running_) {
    int fd;
    {
      std::lock_guard lock(write_mutex_);
      if (disconnect_requested_.exchange(false) && master_ >= 0) {
        ::close(master_);  // no poll() is running on it now: the slaves hang up at once
        master_ = -1;
      }
      fd = master_;
    }
    if (fd < 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
      continue;
    }
    auto now = std::chrono::steady_clock::now();
    int wait =
        static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(next_tick - now).count());
    pollfd p{fd, POLLIN, 0};
    int rc = ::poll(&p, 1, wait < 0 ? 0 : (wait > 10 ? 10 : wait));
    if (rc > 0 && (p.revents & POLLIN)) {
      char buf[512];
      ssize_t n;
      {
        std::lock_guard lock(write_mutex_);
        n = master_ >= 0 ? ::read(master_, buf, sizeof buf) : -1;
      }
      for (ssize_t i = 0; i < n; ++i) {
        auto b = static_cast<std::uint8_t>(buf[i]);
        {
          std::lock_guard lock(state_mutex_);
          if (onByte(b)) {
            record(std::string(1, static_cast<char>(b)));
            continue;
          }
        }
        if (terminators_.find(static_cast<char>(b)) != std::string::npos) {
          if (!pending_.empty()) {
            std::string line;
            line.swap(pending_);
            record(line);
            std::lock_guard lock(state_mutex_);
            onLine(line);
          }
        } else if (pending_.size() < 4096) {
          pending_.push_back(static_cast<char>(b));
        }
      }
    } else if (rc > 0 && (p.revents & (POLLHUP | POLLERR))) {
      // No slave open at the moment (between driver close and reopen): avoid a busy loop.
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    if (std::chrono::steady_clock::now() >= next_tick) {
      next_tick += std::chrono::milliseconds(tick_ms);
      if (next_tick < std::chrono::steady_clock::now()) next_tick = std::chrono::steady_clock::now();
      std::lock_guard lock(state_mutex_);
      onTick();
    }
  }
}

}  // namespace metabench::testing
