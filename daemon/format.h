// Numbers in the daemon's messages (refusals, events, stop reasons): `significant` significant digits, the
// shortest form (4 → "12.35", "0.001235", "1.235e+05").
#pragma once

#include <sstream>
#include <string>

namespace metabench::daemon {

inline std::string fmt(double v, int significant = 4) {
  std::ostringstream out;
  out.precision(significant);
  out << v;
  return out.str();
}

}  // namespace metabench::daemon
