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
  bool integer = false;  // a whole number (e.g. a marker id)
};

using ParamValues = std::map<std::string, double>;
// Parameters with one value per element (a fold row's hinge thickness per cell), in order.
using ParamLists = std::map<std::string, std::vector<double>>;

// Thrown for unknown names, unparsable values and values outside [min, max]; the message names the key.
class ParamError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// Defaults overlaid with `given`; throws ParamError for unknown keys or out-of-range values.
ParamValues resolveParams(const std::vector<ParamSpec>& specs, const ParamValues& given);
// Parses "key=value" (value a number, or true/false); throws ParamError.
std::pair<std::string, double> parseAssignment(const std::string& text);
// Parses "key=v1,v2,..." (numbers, comma-separated, at least one); throws ParamError naming the key and the
// value that is not a number.
std::pair<std::string, std::vector<double>> parseListAssignment(const std::string& text);

}  // namespace metabench::sim
