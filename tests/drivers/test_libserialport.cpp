// The libserialport path of the serial transport, exercised on a pty. libserialport 0.1.1 refuses ptys
// (no /sys/class/tty entry; TIOCMGET fails), so this test executable interposes the three libc symbols
// libserialport imports for that (__lxstat, readlink, ioctl) and fakes only: /sys/class/tty/pts/N exists
// as a virtual tty, and modem-line ioctls succeed. Everything else goes to libc.
#include <dlfcn.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdarg>
#include <cstring>
#include <string>
#include <thread>

#include "drivers/device.h"
#include "drivers/mark10/mark10_gauge.h"
#include "drivers/transport/byte_stream.h"
#include "tests/drivers/emulators/mark10_emulator.h"
#include "tests/drivers/fixtures.h"

namespace {
bool isFakeTtyPath(const char* path) {
  return path && std::strncmp(path, "/sys/class/tty/pts/", 19) == 0;
}
}  // namespace

extern "C" {

int __lxstat(int ver, const char* path, struct stat* buf) {
  using Fn = int (*)(int, const char*, struct stat*);
  static Fn real = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "__lxstat"));
  if (isFakeTtyPath(path)) {
    std::memset(buf, 0, sizeof *buf);
    buf->st_mode = S_IFLNK | 0777;
    return 0;
  }
  return real(ver, path, buf);
}

ssize_t readlink(const char* path, char* buf, size_t size) {
  using Fn = ssize_t (*)(const char*, char*, size_t);
  static Fn real = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "readlink"));
  if (isFakeTtyPath(path)) {
    std::string target = std::string("../../devices/virtual/tty/") + (path + 15);
    std::size_t n = std::min(size, target.size());
    std::memcpy(buf, target.data(), n);
    return static_cast<ssize_t>(n);
  }
  return real(path, buf, size);
}

int ioctl(int fd, unsigned long request, ...) {
  using Fn = int (*)(int, unsigned long, void*);
  static Fn real = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "ioctl"));
  va_list ap;
  va_start(ap, request);
  void* arg = va_arg(ap, void*);
  va_end(ap);
  int rc = real(fd, request, arg);
  if (rc != 0 && errno == ENOTTY &&
      (request == TIOCMGET || request == TIOCMBIS || request == TIOCMBIC || request == TIOCMSET)) {
    if (request == TIOCMGET && arg) *static_cast<int*>(arg) = 0;  // a pty has no modem lines
    return 0;
  }
  return rc;
}

}  // extern "C"

namespace metabench::drivers::transport {
namespace {

struct Pty {
  Pty() {
    master = ::posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
    ::grantpt(master);
    ::unlockpt(master);
    path = ::ptsname(master);
  }
  ~Pty() {
    if (master >= 0) ::close(master);
  }
  int master = -1;
  std::string path;
};

std::unique_ptr<ByteStream> openWithLibserialport(const std::string& path) {
  SerialOptions o;
  o.path = path;
  o.baud = 115200;
  o.backend = SerialOptions::Backend::kLibserialport;
  return openSerial(o);
}

TEST(Libserialport, OpensAPtyAndExchangesBytes) {
  Pty pty;
  auto s = openWithLibserialport(pty.path);
  EXPECT_NE(s->describe().find("libserialport"), std::string::npos) << s->describe();
  ASSERT_TRUE(s->writeText("/1 1 get pos\n", 100));
  char buf[64] = {};
  ssize_t n = -1;
  for (int i = 0; i < 100 && n <= 0; ++i) {
    n = ::read(pty.master, buf, sizeof buf);
    if (n <= 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_EQ(std::string(buf, n > 0 ? n : 0), "/1 1 get pos\n");
  ASSERT_EQ(::write(pty.master, "@01 1 OK IDLE -- 0\r\n", 20), 20);
  LineReader lines(*s, "\n", "\r");
  auto line = lines.readLine(200);
  ASSERT_TRUE(line) << line.error().describe();
  EXPECT_EQ(line.value(), "@01 1 OK IDLE -- 0");
}

TEST(Libserialport, TimeoutIsATimeoutAndHangUpIsAnIoError) {
  Pty pty;
  auto s = openWithLibserialport(pty.path);
  std::uint8_t buf[8];
  auto r = s->readSome(buf, sizeof buf, 30);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kTimeout);
  ::close(pty.master);
  pty.master = -1;
  // libserialport itself would report this as a 0-byte read (a timeout); the transport sees the hang-up.
  auto t0 = std::chrono::steady_clock::now();
  r = s->readSome(buf, sizeof buf, 500);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kIo) << r.error().describe();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(200));
  auto w = s->writeText("x", 100);
  ASSERT_FALSE(w);
  EXPECT_EQ(w.error().code, Errc::kIo);
}

TEST(Libserialport, SecondOpenOfTheSamePortIsRefused) {
  Pty pty;
  auto first = openWithLibserialport(pty.path);
  // TIOCEXCL: a second open by this (non-root) process fails; root bypasses TIOCEXCL, so only check when
  // not root.
  if (::geteuid() == 0) GTEST_SKIP() << "root ignores TIOCEXCL";
  EXPECT_THROW(openWithLibserialport(pty.path), DeviceSetupError);
}

TEST(Libserialport, Mark10GaugeRunsOverLibserialport) {
  sim::RealClock clock;
  testing::Mark10Emulator emu(mark10::Unit::kKgf);
  emu.setForceN(-19.6133);  // 2 kgF tension
  auto g = testing::makeDevice<Mark10Gauge>(
      "mark10", "port = " + testing::quoted(emu.path()) + "\nserial_backend = \"libserialport\"\n", clock);
  g->open();
  for (int i = 0; i < 20; ++i) {
    auto r = g->read();
    ASSERT_TRUE(r) << r.error().describe();
    EXPECT_NEAR(r.value().force_n, -19.6133, 0.0005);
  }
  emu.disconnect();
  auto r = g->read();
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kIo) << r.error().describe();
}

TEST(Libserialport, UnknownPortIsASetupError) {
  EXPECT_THROW(openWithLibserialport("/dev/ttyDOESNOTEXIST"), DeviceSetupError);
}

}  // namespace
}  // namespace metabench::drivers::transport
