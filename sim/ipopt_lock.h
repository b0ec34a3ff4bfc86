// The one process-wide lock every Ipopt solve goes through (Ipopt 3.11's MUMPS is not thread-safe).
#pragma once

#include <mutex>

namespace metabench::sim {

// The mutex that serialises all Ipopt use in the process (creating an IpoptApplication, setting options,
// OptimizeTNLP). It is recursive so that code holding it (e.g. a calibration fit) may call a simulator that
// takes it again on the same thread. Any thread may call this; the object lives for the whole process.
std::recursive_mutex& ipoptMutex();

// RAII guard: holds ipoptMutex() for its lifetime. Blocks until the lock is free.
class IpoptGuard {
 public:
  IpoptGuard() : lock_(ipoptMutex()) {}
  IpoptGuard(const IpoptGuard&) = delete;
  IpoptGuard& operator=(const IpoptGuard&) = delete;

 private:
  std::lock_guard<std::recursive_mutex> lock_;
};

}  // namespace metabench::sim
