// Fault injection for a daemon under test, loaded with LD_PRELOAD: write errors on chosen files (a full disk,
// a failing disk) and a jumping wall clock, switched at run time through a control file.
//
// Environment: METABENCH_SHIM_CONTROL names the control file; METABENCH_SHIM_PATHS is a path prefix: only
// writes to files under it fail. The control file holds whitespace-separated "key value" pairs:
//   write_errno N      writes (write, pwrite, pwrite64) to those files fail with errno N (0: they work)
//   wall_offset_s X    CLOCK_REALTIME (clock_gettime, gettimeofday, time) runs X seconds off the real time
// The file is read again whenever its modification time changes, at most every 5 ms of monotonic time. The
// monotonic clocks are never touched: the daemon must not notice a wall-clock step in its timing.
#include <dlfcn.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/types.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>

namespace {

using ClockGettime = int (*)(clockid_t, struct timespec*);
using Write = ssize_t (*)(int, const void*, size_t);
using Pwrite = ssize_t (*)(int, const void*, size_t, off_t);
using Pwrite64 = ssize_t (*)(int, const void*, size_t, off64_t);

template <class F>
F next(const char* name) {
  return reinterpret_cast<F>(::dlsym(RTLD_NEXT, name));
}

struct Control {
  ClockGettime real_clock_gettime = next<ClockGettime>("clock_gettime");
  Write real_write = next<Write>("write");
  Pwrite real_pwrite = next<Pwrite>("pwrite");
  Pwrite64 real_pwrite64 = next<Pwrite64>("pwrite64");
  const char* control = std::getenv("METABENCH_SHIM_CONTROL");
  const char* prefix = std::getenv("METABENCH_SHIM_PATHS");
  std::atomic<int> write_errno{0};
  std::atomic<std::int64_t> wall_offset_ns{0};
  std::atomic<std::int64_t> next_check_ns{0};
  std::mutex refresh_mutex;
  struct timespec mtime {};

  std::int64_t monotonicNs() {
    struct timespec t {};
    real_clock_gettime(CLOCK_MONOTONIC, &t);
    return static_cast<std::int64_t>(t.tv_sec) * 1000000000 + t.tv_nsec;
  }

  // Reads the control file again if it changed (rate-limited; never blocks a caller on another's refresh).
  void refresh() {
    if (!control) return;
    const std::int64_t now = monotonicNs();
    if (now < next_check_ns.load(std::memory_order_relaxed)) return;
    std::unique_lock lock(refresh_mutex, std::try_to_lock);
    if (!lock) return;
    next_check_ns.store(now + 5000000, std::memory_order_relaxed);
    struct stat st {};
    if (::stat(control, &st) != 0) {
      write_errno = 0;
      wall_offset_ns = 0;
      return;
    }
    if (st.st_mtim.tv_sec == mtime.tv_sec && st.st_mtim.tv_nsec == mtime.tv_nsec) return;
    mtime = st.st_mtim;
    int fd = ::open(control, O_RDONLY | O_CLOEXEC);
    if (fd < 0) return;
    char buf[512];
    ssize_t n = ::read(fd, buf, sizeof buf - 1);
    ::close(fd);
    if (n < 0) return;
    buf[n] = 0;
    int err = 0;
    double offset_s = 0;
    char key[64];
    double value = 0;
    int used = 0;
    for (const char* p = buf; std::sscanf(p, "%63s %lf%n", key, &value, &used) == 2; p += used) {
      if (std::strcmp(key, "write_errno") == 0) err = static_cast<int>(value);
      if (std::strcmp(key, "wall_offset_s") == 0) offset_s = value;
    }
    write_errno = err;
    wall_offset_ns = static_cast<std::int64_t>(std::llround(offset_s * 1e9));
  }

  // The errno a write to `fd` fails with now, 0 when it goes through.
  int writeFault(int fd) {
    refresh();
    int err = write_errno.load(std::memory_order_relaxed);
    if (err == 0 || !prefix) return 0;
    char link[64], target[4096];
    std::snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
    ssize_t n = ::readlink(link, target, sizeof target - 1);
    if (n <= 0) return 0;
    target[n] = 0;
    return std::strncmp(target, prefix, std::strlen(prefix)) == 0 ? err : 0;
  }
};

Control& control() {
  static Control c;
  return c;
}

}  // namespace

extern "C" {

int clock_gettime(clockid_t clock, struct timespec* tp) {
  Control& c = control();
  int rc = c.real_clock_gettime(clock, tp);
  if (rc != 0 || (clock != CLOCK_REALTIME && clock != CLOCK_REALTIME_COARSE)) return rc;
  c.refresh();
  std::int64_t ns =
      static_cast<std::int64_t>(tp->tv_sec) * 1000000000 + tp->tv_nsec + c.wall_offset_ns.load();
  tp->tv_sec = ns / 1000000000;
  tp->tv_nsec = ns % 1000000000;
  return 0;
}

int gettimeofday(struct timeval* tv, void*) {
  struct timespec t {};
  int rc = clock_gettime(CLOCK_REALTIME, &t);
  // glibc declares `tv` nonnull: a caller must pass one, so a null check would be dead code.
  tv->tv_sec = t.tv_sec;
  tv->tv_usec = t.tv_nsec / 1000;
  return rc;
}

time_t time(time_t* out) {
  struct timespec t {};
  clock_gettime(CLOCK_REALTIME, &t);
  if (out) *out = t.tv_sec;
  return t.tv_sec;
}

ssize_t write(int fd, const void* buf, size_t count) {
  Control& c = control();
  if (int err = c.writeFault(fd)) {
    errno = err;
    return -1;
  }
  return c.real_write(fd, buf, count);
}

ssize_t pwrite(int fd, const void* buf, size_t count, off_t offset) {
  Control& c = control();
  if (int err = c.writeFault(fd)) {
    errno = err;
    return -1;
  }
  return c.real_pwrite(fd, buf, count, offset);
}

ssize_t pwrite64(int fd, const void* buf, size_t count, off64_t offset) {
  Control& c = control();
  if (int err = c.writeFault(fd)) {
    errno = err;
    return -1;
  }
  return c.real_pwrite64(fd, buf, count, offset);
}

}  // extern "C"
