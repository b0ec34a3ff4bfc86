// Named, unit-carrying model parameters with defaults and ranges, settable as key=value strings.
#pragma once

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace metabench::sim {

struct ParamSpec {
  std::string name;  // with its unit in the name: "thickness_mm", "youngs_modulus_mpa", "twin" (0/1)
  double fallback;
  double min;
  double max;
  std::string help;
};

using ParamValues = std::map<std::string, double>;

// Thrown for unknown names, unparsable values and values outside [min, max]; the message names the key.
class ParamError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// Defaults overlaid with `given`; throws ParamError for unknown keys or out-of-range values.
ParamValues resolveParams(const std::vector<ParamSpec>& specs, const ParamValues& given);
// Parses "key=value" (value a number, or true/false); throws ParamError.
std::pair<std::string, double> parseAssignment(const std::string& text);

}  // namespace metabench::sim
