// The process-wide Ipopt lock (see ipopt_lock.h).
#include "sim/ipopt_lock.h"

namespace metabench::sim {

std::recursive_mutex& ipoptMutex() {
  static std::recursive_mutex mutex;
  return mutex;
}

}  // namespace metabench::sim
