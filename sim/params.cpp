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

namespace {

double parseNumber(const std::string& key, const std::string& value) {
  try {
    std::size_t used = 0;
    double number = std::stod(value, &used);
    if (used != value.size()) throw std::invalid_argument(value);
    return number;
  } catch (const std::exception&) {
    throw ParamError("parameter '" + key + "': '" + value + "' is not a number");
  }
}

std::pair<std::string, std::string> splitAssignment(const std::string& text) {
  auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0) throw ParamError("expected key=value, got '" + text + "'");
  return {text.substr(0, eq), text.substr(eq + 1)};
}

}  // namespace

std::pair<std::string, double> parseAssignment(const std::string& text) {
  const auto [key, value] = splitAssignment(text);
  if (value == "true") return {key, 1.0};
  if (value == "false") return {key, 0.0};
  return {key, parseNumber(key, value)};
}

std::pair<std::string, std::vector<double>> parseListAssignment(const std::string& text) {
  const auto [key, value] = splitAssignment(text);
  std::vector<double> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = value.find(',', start);
    const std::string item =
        value.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (item.empty()) throw ParamError("parameter '" + key + "': empty value in list '" + value + "'");
    out.push_back(parseNumber(key, item));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return {key, out};
}

}  // namespace metabench::sim
