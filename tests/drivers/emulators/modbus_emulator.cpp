// Modbus TCP/RTU server emulator.
#include "tests/drivers/emulators/modbus_emulator.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <stdexcept>

namespace metabench::testing {

std::uint16_t modbusCrc(const std::uint8_t* data, std::size_t size) {
  std::uint16_t crc = 0xFFFF;
  for (std::size_t i = 0; i < size; ++i) {
    crc ^= data[i];
    for (int b = 0; b < 8; ++b) crc = (crc & 1) ? (crc >> 1) ^ 0xA001 : crc >> 1;
  }
  return crc;
}

std::unique_ptr<ModbusEmulator> ModbusEmulator::tcp(int unit) {
  std::unique_ptr<ModbusEmulator> e(new ModbusEmulator());
  e->unit_ = unit;
  e->tcp_ = true;
  e->listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  int one = 1;
  ::setsockopt(e->listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  if (::bind(e->listen_fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      ::listen(e->listen_fd_, 4) != 0) {
    throw std::runtime_error("cannot listen on 127.0.0.1");
  }
  socklen_t len = sizeof a;
  ::getsockname(e->listen_fd_, reinterpret_cast<sockaddr*>(&a), &len);
  e->port_ = ntohs(a.sin_port);
  e->running_ = true;
  e->thread_ = std::thread([p = e.get()] { p->run(); });
  return e;
}

std::unique_ptr<ModbusEmulator> ModbusEmulator::rtu(int unit) {
  std::unique_ptr<ModbusEmulator> e(new ModbusEmulator());
  e->unit_ = unit;
  e->tcp_ = false;
  e->master_ = ::posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
  if (e->master_ < 0 || ::grantpt(e->master_) != 0 || ::unlockpt(e->master_) != 0) {
    throw std::runtime_error("posix_openpt failed");
  }
  e->pty_path_ = ::ptsname(e->master_);
  e->keep_slave_ = ::open(e->pty_path_.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK);
  termios tio{};
  ::tcgetattr(e->keep_slave_, &tio);
  ::cfmakeraw(&tio);
  ::tcsetattr(e->keep_slave_, TCSANOW, &tio);
  e->running_ = true;
  e->thread_ = std::thread([p = e.get()] { p->run(); });
  return e;
}

ModbusEmulator::~ModbusEmulator() {
  running_ = false;
  if (thread_.joinable()) thread_.join();
  for (int fd : {listen_fd_, client_fd_, master_, keep_slave_}) {
    if (fd >= 0) ::close(fd);
  }
}

void ModbusEmulator::allow(int start, int count) {
  std::lock_guard lock(bank_mutex_);
  allowed_.emplace_back(start, count);
}
void ModbusEmulator::set(int a, std::uint16_t v) {
  std::lock_guard lock(bank_mutex_);
  bank_[a] = v;
}
std::uint16_t ModbusEmulator::get(int a) {
  std::lock_guard lock(bank_mutex_);
  return getLocked(a);
}
void ModbusEmulator::set32(int a, std::int32_t v) {
  std::lock_guard lock(bank_mutex_);
  set32Locked(a, v);
}
std::int32_t ModbusEmulator::get32(int a) {
  std::lock_guard lock(bank_mutex_);
  return get32Locked(a);
}
std::uint16_t ModbusEmulator::getLocked(int a) const {
  auto it = bank_.find(a);
  return it == bank_.end() ? 0 : it->second;
}
void ModbusEmulator::setLocked(int a, std::uint16_t v) {
  bank_[a] = v;
}
std::int32_t ModbusEmulator::get32Locked(int a) const {
  return static_cast<std::int32_t>((static_cast<std::uint32_t>(getLocked(a)) << 16) | getLocked(a + 1));
}
void ModbusEmulator::set32Locked(int a, std::int32_t v) {
  auto u = static_cast<std::uint32_t>(v);
  bank_[a] = static_cast<std::uint16_t>(u >> 16);
  bank_[a + 1] = static_cast<std::uint16_t>(u & 0xFFFF);
}

void ModbusEmulator::disconnect() {
  std::lock_guard lock(fd_mutex_);
  if (tcp_) {
    if (client_fd_ >= 0) ::shutdown(client_fd_, SHUT_RDWR);
  } else {
    disconnect_requested_ = true;  // closed by the server thread, outside poll() (see PtyEmulator)
  }
}

bool ModbusEmulator::valid(int address, int count) const {
  if (allowed_.empty()) return true;
  for (auto [s, n] : allowed_) {
    if (address >= s && address + count <= s + n) return true;
  }
  return false;
}

std::vector<std::uint8_t> ModbusEmulator::handle(const std::vector<std::uint8_t>& pdu) {
  auto be16 = [&](std::size_t i) { return static_cast<int>((pdu[i] << 8) | pdu[i + 1]); };
  std::uint8_t fc = pdu[0];
  auto exception = [&](std::uint8_t code) {
    return std::vector<std::uint8_t>{static_cast<std::uint8_t>(fc | 0x80), code};
  };
  if (int e = faults_.exception.load(); e != 0) return exception(static_cast<std::uint8_t>(e));
  std::lock_guard lock(bank_mutex_);
  if ((fc == 3 || fc == 4) && pdu.size() >= 5) {
    int a = be16(1), n = be16(3);
    if (n < 1 || n > 125) return exception(3);
    if (!valid(a, n)) return exception(2);
    std::vector<std::uint8_t> out{fc, static_cast<std::uint8_t>(2 * n)};
    for (int i = 0; i < n; ++i) {
      std::uint16_t v = getLocked(a + i);
      out.push_back(v >> 8);
      out.push_back(v & 0xFF);
    }
    return out;
  }
  if (fc == 6 && pdu.size() >= 5) {
    int a = be16(1);
    if (!valid(a, 1)) return exception(2);
    setLocked(a, static_cast<std::uint16_t>(be16(3)));
    if (on_write) on_write(a, 1);
    return {pdu.begin(), pdu.begin() + 5};
  }
  if (fc == 16 && pdu.size() >= 6) {
    int a = be16(1), n = be16(3);
    if (n < 1 || n > 123 || pdu[5] != 2 * n || pdu.size() < static_cast<std::size_t>(6 + 2 * n))
      return exception(3);
    if (!valid(a, n)) return exception(2);
    for (int i = 0; i < n; ++i) setLocked(a + i, static_cast<std::uint16_t>(be16(6 + 2 * i)));
    if (on_write) on_write(a, n);
    return {pdu.begin(), pdu.begin() + 5};
  }
  return exception(1);
}

void ModbusEmulator::writeAll(int fd, const std::vector<std::uint8_t>& out) {
  std::size_t done = 0;
  auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(200);
  while (done < out.size() && std::chrono::steady_clock::now() < deadline) {
    ssize_t n = ::write(fd, out.data() + done, out.size() - done);
    if (n > 0) {
      done += static_cast<std::size_t>(n);
    } else {
      pollfd p{fd, POLLOUT, 0};
      ::poll(&p, 1, 5);
    }
  }
}

void ModbusEmulator::serveTcp(std::vector<std::uint8_t>& in, int fd) {
  while (in.size() >= 7) {
    std::size_t len = (in[4] << 8) | in[5];
    if (len < 2 || len > 254) {  // not Modbus: drop the connection like a real server
      in.clear();
      ::shutdown(fd, SHUT_RDWR);
      return;
    }
    if (in.size() < 6 + len) return;
    std::vector<std::uint8_t> frame(in.begin(), in.begin() + 6 + len);
    in.erase(in.begin(), in.begin() + 6 + len);
    ++requests_;
    if (faults_.drop_next.exchange(false)) {
      ::shutdown(fd, SHUT_RDWR);
      return;
    }
    if (frame[6] != unit_ && frame[6] != 0xFF) continue;  // a gateway would not answer for another unit
    if (faults_.no_reply) continue;
    if (int d = faults_.delay_ms.load(); d > 0) std::this_thread::sleep_for(std::chrono::milliseconds(d));
    std::vector<std::uint8_t> pdu(frame.begin() + 7, frame.end());
    auto reply = handle(pdu);
    std::vector<std::uint8_t> out{frame[0],
                                  frame[1],
                                  0,
                                  0,
                                  static_cast<std::uint8_t>((reply.size() + 1) >> 8),
                                  static_cast<std::uint8_t>((reply.size() + 1) & 0xFF),
                                  static_cast<std::uint8_t>(faults_.wrong_unit ? unit_ + 1 : frame[6])};
    out.insert(out.end(), reply.begin(), reply.end());
    writeAll(fd, out);
  }
}

void ModbusEmulator::serveRtu(std::vector<std::uint8_t>& in) {
  while (in.size() >= 8) {
    std::size_t need = 0;
    std::uint8_t fc = in[1];
    if (fc == 3 || fc == 4 || fc == 6) need = 8;
    if (fc == 16) need = 9 + in[6];
    if (need == 0) {  // unknown function: resynchronise by dropping a byte
      in.erase(in.begin());
      continue;
    }
    if (in.size() < need) return;
    std::uint16_t crc = modbusCrc(in.data(), need - 2);
    if ((crc & 0xFF) != in[need - 2] || (crc >> 8) != in[need - 1]) {
      in.erase(in.begin());  // a real slave ignores a frame with a bad CRC
      continue;
    }
    std::vector<std::uint8_t> frame(in.begin(), in.begin() + need);
    in.erase(in.begin(), in.begin() + need);
    ++requests_;
    if (frame[0] != unit_) continue;  // addressed to another slave on the bus
    if (faults_.no_reply) continue;
    if (int d = faults_.delay_ms.load(); d > 0) std::this_thread::sleep_for(std::chrono::milliseconds(d));
    std::vector<std::uint8_t> pdu(frame.begin() + 1, frame.end() - 2);
    auto reply = handle(pdu);
    std::vector<std::uint8_t> out{static_cast<std::uint8_t>(faults_.wrong_unit ? unit_ + 1 : unit_)};
    out.insert(out.end(), reply.begin(), reply.end());
    std::uint16_t c = modbusCrc(out.data(), out.size());
    if (faults_.bad_crc) c ^= 0x5A5A;
    out.push_back(c & 0xFF);
    out.push_back(c >> 8);
    std::lock_guard lock(fd_mutex_);
    if (master_ >= 0) writeAll(master_, out);
  }
}

void ModbusEmulator::run() {
  std::vector<std::uint8_t> in;
  auto last = std::chrono::steady_clock::now();
  while (running_) {
    pollfd fds[2];
    int nfds = 0;
    {
      std::lock_guard lock(fd_mutex_);
      if (disconnect_requested_.exchange(false) && master_ >= 0) {
        ::close(master_);
        master_ = -1;
      }
      if (tcp_) {
        fds[nfds++] = {listen_fd_, POLLIN, 0};
        if (client_fd_ >= 0) fds[nfds++] = {client_fd_, POLLIN, 0};
      } else if (master_ >= 0) {
        fds[nfds++] = {master_, POLLIN, 0};
      }
    }
    if (nfds == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    } else {
      ::poll(fds, nfds, 1);
    }
    for (int i = 0; i < nfds; ++i) {
      if (!(fds[i].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      if (tcp_ && fds[i].fd == listen_fd_) {
        int c = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
        if (c >= 0) {
          int one = 1;
          ::setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
          std::lock_guard lock(fd_mutex_);
          if (client_fd_ >= 0) ::close(client_fd_);  // one client at a time: the newest wins (a reconnect)
          client_fd_ = c;
          in.clear();
        }
        continue;
      }
      std::uint8_t buf[512];
      ssize_t n = ::read(fds[i].fd, buf, sizeof buf);
      if (n <= 0) {
        if (tcp_) {
          std::lock_guard lock(fd_mutex_);
          if (client_fd_ == fds[i].fd) {
            ::close(client_fd_);
            client_fd_ = -1;
          }
          in.clear();
        } else {
          std::this_thread::sleep_for(std::chrono::milliseconds(1));  // no slave open right now
        }
        continue;
      }
      in.insert(in.end(), buf, buf + n);
      if (tcp_) {
        serveTcp(in, fds[i].fd);
      } else {
        serveRtu(in);
      }
    }
    auto now = std::chrono::steady_clock::now();
    double dt = std::chrono::duration<double>(now - last).count();
    if (dt >= 0.001) {
      last = now;
      std::lock_guard lock(bank_mutex_);
      if (on_tick) on_tick(dt);
    }
  }
}

}  // namespace metabench::testing
