// Resolving named parameters against their specs.
#include "sim/params.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace metabench::sim {

ParamValues resolveParams(const std::vector<ParamSpec>& specs, const ParamValues& given) {
  ParamValues out;
  for (const auto& spec : specs) out[spec.name] = spec.fallback;
  for (const auto& [key, value] : given) {
    const ParamSpec* spec = nullptr;
    for (const auto& s : specs) {
      if (s.name == key) spec = &s;
    }
    if (!spec) {
      std::string names;
      for (const auto& s : specs) names += (names.empty() ? "" : ", ") + s.name;
      throw ParamError("unknown parameter '" + key + "' (known: " + names + ")");
    }
    if (!std::isfinite(value) || value < spec->min || value > spec->max) {
      std::ostringstream msg;
      msg << "parameter '" << key << "' = " << value << " is out of range [" << spec->min << ", " << spec->max
          << "]";
      throw ParamError(msg.str());
    }
    out[key] = value;
  }
  return out;
}

std::pair<std::string, double> parseAssignment(const std::string& text) {
  auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0) throw ParamError("expected key=value, got '" + text + "'");
  std::string key = text.substr(0, eq);
  std::string value = text.substr(eq + 1);
  if (value == "true") return {key, 1.0};
  if (value == "false") return {key, 0.0};
  try {
    std::size_t used = 0;
    double number = std::stod(value, &used);
    if (used != value.size()) throw std::invalid_argument(value);
    return {key, number};
  } catch (const std::exception&) {
    throw ParamError("parameter '" + key + "': '" + value + "' is not a number");
  }
}

}  // namespace metabench::sim
