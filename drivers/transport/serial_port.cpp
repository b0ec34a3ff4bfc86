// Serial ports: libserialport for real ttys, termios for pseudo-terminals; disconnects detected via poll().
#include <fcntl.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <climits>
#include <cstdlib>
#include <cstring>

#include "drivers/device.h"
#include "drivers/transport/byte_stream.h"

#if defined(METABENCH_WITH_SERIAL)
#include <libserialport.h>
#endif

namespace metabench::drivers::transport {
namespace {

using Clock = std::chrono::steady_clock;

// Milliseconds left, rounded up so that a wait never ends before its deadline.
int remainingMs(Clock::time_point deadline) {
  auto left = std::chrono::duration_cast<std::chrono::microseconds>(deadline - Clock::now()).count();
  return left <= 0 ? 0 : static_cast<int>((left + 999) / 1000);
}

std::string errnoText(int err) {
  return std::strerror(err);
}

std::string canonical(const std::string& path) {
  // libserialport 0.1.1 does not resolve /dev/serial/by-id symlinks itself.
  char buf[PATH_MAX];
  if (::realpath(path.c_str(), buf)) return buf;
  return path;
}

// Waits for input on `fd`. Returns ok(true) when readable, ok(false) on timeout, kIo on hang-up.
Result<bool> waitReadable(int fd, int timeout_ms, const std::string& name) {
  pollfd p{fd, POLLIN, 0};
  auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    int rc = ::poll(&p, 1, remainingMs(deadline));
    if (rc < 0) {
      if (errno == EINTR) continue;
      return DeviceError{Errc::kIo, name + ": poll failed: " + errnoText(errno)};
    }
    if (rc == 0) {
      if (Clock::now() < deadline) continue;
      return false;
    }
    if (p.revents & POLLIN) return true;
    if (p.revents & (POLLHUP | POLLERR | POLLNVAL)) {
      return DeviceError{Errc::kIo, name + ": port hung up (device unplugged or peer closed)"};
    }
  }
}

// A serial link over a plain file descriptor; used for ptys and as the read side of libserialport ports.
class FdStream : public ByteStream {
 public:
  FdStream(int fd, std::string name, std::string how)
      : fd_(fd), name_(std::move(name)), how_(std::move(how)) {}
  ~FdStream() override {
    if (fd_ >= 0) ::close(fd_);
  }

  Status write(const std::uint8_t* data, std::size_t size, int timeout_ms) override {
    auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
    std::size_t done = 0;
    while (done < size) {
      ssize_t n = ::write(fd_, data + done, size - done);
      if (n > 0) {
        done += static_cast<std::size_t>(n);
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && errno != EAGAIN) {
        return DeviceError{Errc::kIo, name_ + ": write failed: " + errnoText(errno)};
      }
      pollfd p{fd_, POLLOUT, 0};
      int rc = ::poll(&p, 1, remainingMs(deadline));
      if (rc == 0)
        return DeviceError{Errc::kTimeout,
                           name_ + ": write timed out after " + std::to_string(timeout_ms) + " ms"};
      if (rc > 0 && (p.revents & (POLLHUP | POLLERR | POLLNVAL)) && !(p.revents & POLLOUT)) {
        return DeviceError{Errc::kIo, name_ + ": port hung up"};
      }
    }
    return okStatus();
  }

  Result<std::size_t> readSome(std::uint8_t* data, std::size_t max, int timeout_ms) override {
    auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      auto ready = waitReadable(fd_, remainingMs(deadline), name_);
      if (!ready) return ready.error();
      if (!ready.value()) {
        return DeviceError{Errc::kTimeout, name_ + ": no data within " + std::to_string(timeout_ms) + " ms"};
      }
      ssize_t n = ::read(fd_, data, max);
      if (n > 0) return static_cast<std::size_t>(n);
      // read() == 0 on a readable tty means the other end hung up (this is what libserialport hides).
      if (n == 0) return DeviceError{Errc::kIo, name_ + ": port hung up (read returned 0)"};
      if (errno == EINTR || errno == EAGAIN) continue;
      return DeviceError{Errc::kIo, name_ + ": read failed: " + errnoText(errno)};
    }
  }

  void discardInput() noexcept override {
    ::tcflush(fd_, TCIFLUSH);
    std::uint8_t junk[256];
    while (::read(fd_, junk, sizeof junk) > 0) {
    }
  }

  std::string describe() const override { return name_ + " (" + how_ + ")"; }

 protected:
  int fd_;
  std::string name_;
  std::string how_;
};

speed_t termiosSpeed(int baud) {
  switch (baud) {
    case 1200:
      return B1200;
    case 2400:
      return B2400;
    case 4800:
      return B4800;
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 921600:
      return B921600;
    default:
      return 0;
  }
}

std::string framing(const SerialOptions& o) {
  char parity = o.parity == Parity::kNone ? 'N' : o.parity == Parity::kEven ? 'E' : 'O';
  return std::to_string(o.baud) + " " + std::to_string(o.data_bits) + parity + std::to_string(o.stop_bits);
}

std::unique_ptr<ByteStream> openTermios(const SerialOptions& o, const std::string& path) {
  int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw DeviceSetupError(o.path + ": cannot open: " + errnoText(errno));
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) {
    int err = errno;
    ::close(fd);
    throw DeviceSetupError(o.path + ": not a terminal: " + errnoText(err));
  }
  ::cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~(CSIZE | PARENB | PARODD | CSTOPB | CRTSCTS);
  tio.c_cflag |= o.data_bits == 7 ? CS7 : o.data_bits == 6 ? CS6 : o.data_bits == 5 ? CS5 : CS8;
  if (o.parity != Parity::kNone) tio.c_cflag |= PARENB | (o.parity == Parity::kOdd ? PARODD : 0);
  if (o.stop_bits == 2) tio.c_cflag |= CSTOPB;
  if (o.rts_cts) tio.c_cflag |= CRTSCTS;
  speed_t speed = termiosSpeed(o.baud);
  if (speed == 0) {
    ::close(fd);
    throw DeviceSetupError(o.path + ": unsupported baud rate " + std::to_string(o.baud));
  }
  ::cfsetispeed(&tio, speed);
  ::cfsetospeed(&tio, speed);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  if (::tcsetattr(fd, TCSANOW, &tio) != 0) {
    int err = errno;
    ::close(fd);
    throw DeviceSetupError(o.path + ": cannot configure " + framing(o) + ": " + errnoText(err));
  }
  if (o.exclusive) ::ioctl(fd, TIOCEXCL);
  ::tcflush(fd, TCIOFLUSH);
  bool pty = isPseudoTerminal(path);
  return std::make_unique<FdStream>(fd, o.path, pty ? "pseudo-terminal" : "termios, " + framing(o));
}

#if defined(METABENCH_WITH_SERIAL)
class SpStream final : public FdStream {
 public:
  SpStream(sp_port* port, int fd, std::string name, std::string how)
      : FdStream(fd, std::move(name), std::move(how)), port_(port) {}
  ~SpStream() override {
    sp_close(port_);
    sp_free_port(port_);
    fd_ = -1;  // owned by libserialport
  }

  Status write(const std::uint8_t* data, std::size_t size, int timeout_ms) override {
    // Never timeout 0: libserialport treats it as "wait forever".
    int rc = sp_blocking_write(port_, data, size, static_cast<unsigned>(timeout_ms < 1 ? 1 : timeout_ms));
    if (rc < 0) return DeviceError{Errc::kIo, name_ + ": write failed: " + spMessage()};
    if (static_cast<std::size_t>(rc) < size) {
      return DeviceError{Errc::kTimeout, name_ + ": write timed out (" + std::to_string(rc) + " of " +
                                             std::to_string(size) + " bytes sent)"};
    }
    return okStatus();
  }
  // Reads go through poll() on the port's descriptor (FdStream::readSome), which sees a hang-up.
  void discardInput() noexcept override { sp_flush(port_, SP_BUF_INPUT); }

 private:
  static std::string spMessage() {
    char* msg = sp_last_error_message();
    std::string text = msg ? msg : "unknown error";
    sp_free_error_message(msg);
    return text;
  }
  sp_port* port_;
};

std::unique_ptr<ByteStream> openLibserialport(const SerialOptions& o, const std::string& path) {
  sp_port* port = nullptr;
  if (sp_get_port_by_name(path.c_str(), &port) != SP_OK) {
    throw DeviceSetupError(o.path + ": no such serial port");
  }
  auto fail = [&](const std::string& what) {
    char* msg = sp_last_error_message();
    std::string text = o.path + ": " + what + ": " + (msg ? msg : "unknown error");
    sp_free_error_message(msg);
    sp_close(port);
    sp_free_port(port);
    throw DeviceSetupError(text);
  };
  if (sp_open(port, SP_MODE_READ_WRITE) != SP_OK) fail("cannot open");
  // sp_open keeps the previous baud: set everything explicitly.
  if (sp_set_baudrate(port, o.baud) != SP_OK) fail("cannot set baud " + std::to_string(o.baud));
  if (sp_set_bits(port, o.data_bits) != SP_OK) fail("cannot set data bits");
  sp_parity parity = o.parity == Parity::kNone   ? SP_PARITY_NONE
                     : o.parity == Parity::kEven ? SP_PARITY_EVEN
                                                 : SP_PARITY_ODD;
  if (sp_set_parity(port, parity) != SP_OK) fail("cannot set parity");
  if (sp_set_stopbits(port, o.stop_bits) != SP_OK) fail("cannot set stop bits");
  if (sp_set_flowcontrol(port, o.rts_cts ? SP_FLOWCONTROL_RTSCTS : SP_FLOWCONTROL_NONE) != SP_OK) {
    fail("cannot set flow control");
  }
  int fd = -1;
  if (sp_get_port_handle(port, &fd) != SP_OK || fd < 0) fail("no file descriptor");
  if (o.exclusive && ::ioctl(fd, TIOCEXCL) != 0) fail("cannot lock port");  // 0.1.1 has no exclusive open
  sp_flush(port, SP_BUF_BOTH);
  return std::make_unique<SpStream>(port, fd, o.path, "libserialport, " + framing(o));
}
#endif

}  // namespace

bool isPseudoTerminal(const std::string& path) {
  std::string real = canonical(path);
  return real.rfind("/dev/pts/", 0) == 0 || real == "/dev/ptmx";
}

std::unique_ptr<ByteStream> openSerial(const SerialOptions& options) {
  if (options.path.empty()) throw DeviceSetupError("serial port path is empty");
  std::string path = canonical(options.path);
  using Backend = SerialOptions::Backend;
#if defined(METABENCH_WITH_SERIAL)
  if (options.backend == Backend::kLibserialport ||
      (options.backend == Backend::kAuto && !isPseudoTerminal(path))) {
    return openLibserialport(options, path);
  }
#else
  if (options.backend == Backend::kLibserialport) {
    throw DeviceSetupError(options.path + ": built without libserialport (METABENCH_WITH_SERIAL)");
  }
#endif
  return openTermios(options, path);
}

}  // namespace metabench::drivers::transport
