// The spring model registry: parameter specs, the factory and the thesis's 75-spring sweep.
#include "sim/spring/spring_model.h"

#include <cmath>

#include "sim/spring/spring_models.h"

namespace metabench::sim {

namespace {

const std::vector<ParamSpec> kCurvedBeamSpecs = {
    {"span_mm", 40, 0.01, 1000, "span l between the clamped ends"},
    {"apex_mm", 2, 0.001, 100, "apex height h of the stress-free cosine shape"},
    {"thickness_mm", 0.3, 0.001, 20, "in-plane thickness t (Q = h/t must be >= 2.31 for bistability)"},
    {"width_mm", 5, 0.01, 200, "out-of-plane width b"},
    {"youngs_modulus_mpa", 2400, 1, 1e6, "Young's modulus E (printed PLA 2000-2900 MPa)"},
    {"twin", 1, 0, 1, "1: two beams joined at the centre (second mode suppressed), 0: a single beam"},
};

// Defaults from the thesis (seed, 5.4.1 and 5.4.3): 15 mm PLA cells, the 0.18 mm spring thickness of its
// evaluation, 30 deg arms, the shortest bridge and the second strength level; see README.md.
const std::vector<ParamSpec> kBitCellSpecs = {
    {"arm_angle_deg", 30, 5, 60, "tilt of the arms from the line between the walls (thesis: 20-40)"},
    {"bridge_length_ratio", 0.45, 0.2, 0.95, "bridge length / wall distance (thesis: 0.45-0.85)"},
    {"bridge_thickness_factor", 1.25, 0.5, 4, "bridge thickness / spring thickness (thesis: 1.05-1.85)"},
    {"bridge_buckle_ratio", 0.16, 0.01, 0.5, "bridge buckle (apex) / bridge length (thesis: 0.08-0.40)"},
    {"thickness_mm", 0.18, 0.05, 3,
     "printed spring (arm) thickness (thesis: 0.4 in cells, 0.18 in the test)"},
    {"wall_distance_mm", 13, 2, 200, "distance between the cell walls the arms start from (15 mm cell)"},
    {"width_mm", 1, 0.1, 200, "out-of-plane width of the spring"},
    {"pivot_length_mm", 0.15, 0.02, 10, "length of each small-length flexural pivot of the arms"},
    {"youngs_modulus_mpa", 2400, 1, 1e6, "Young's modulus E (printed PLA 2000-2900 MPa)"},
};

constexpr double kSweepLengths[] = {0.45, 0.55, 0.65, 0.75, 0.85};
constexpr double kSweepThickness[] = {1.05, 1.25, 1.45, 1.65, 1.85};
constexpr double kSweepBuckle[] = {0.08, 0.16, 0.24, 0.32, 0.40};
constexpr double kSweepAngles[] = {20, 30, 40};

}  // namespace

std::pair<SpringPath, SpringPath> springStroke(const SpringModel& model, double travel_mm, int n_points) {
  SpringState state;
  std::pair<SpringPath, SpringPath> out;
  out.first.reserve(n_points);
  out.second.reserve(n_points);
  for (int i = 0; i < n_points; ++i) {
    const double d = travel_mm * i / (n_points - 1);
    out.first.emplace_back(d, model.forceN(d, state));
  }
  for (int i = n_points - 1; i >= 0; --i) {
    const double d = travel_mm * i / (n_points - 1);
    out.second.emplace_back(d, model.forceN(d, state));
  }
  return out;
}

std::vector<std::string> springModelNames() {
  return {"curved-beam", "bit-cell"};
}

const std::vector<ParamSpec>& springParamSpecs(const std::string& model) {
  if (model == "curved-beam") return kCurvedBeamSpecs;
  if (model == "bit-cell") return kBitCellSpecs;
  throw ParamError("unknown spring model '" + model + "' (known: curved-beam, bit-cell)");
}

std::unique_ptr<SpringModel> makeSpringModel(const std::string& model, const ParamValues& params) {
  const ParamValues resolved = resolveParams(springParamSpecs(model), params);
  if (model == "curved-beam") return std::make_unique<CurvedBeamModel>(resolved);
  return std::make_unique<BitCellModel>(resolved);
}

std::vector<ParamValues> thesisSpringSweep() {
  std::vector<ParamValues> out;
  for (double angle : kSweepAngles) {
    for (double length : kSweepLengths) {
      for (int s = 0; s < 5; ++s) {
        out.push_back({{"arm_angle_deg", angle},
                       {"bridge_length_ratio", length},
                       {"bridge_thickness_factor", kSweepThickness[s]},
                       {"bridge_buckle_ratio", kSweepBuckle[s]},
                       {"thickness_mm", 0.18}});
      }
    }
  }
  return out;
}

int thesisStrengthLevel(double factor) {
  for (int s = 0; s < 5; ++s) {
    if (std::abs(factor - kSweepThickness[s]) < 1e-9) return s;
  }
  return -1;
}

}  // namespace metabench::sim
