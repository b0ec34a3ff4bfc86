// The fold-cell row model: cell geometry (seed, 6.4.2), the fitted fold-force law and sequential folding of
// cells in series under displacement control. See README.md.
#include "sim/fold/fold_model.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace metabench::sim {

namespace {

const std::vector<FoldMaterial> kMaterials = {
    {"ninjaflex", 12, "NinjaTek NinjaFlex datasheet (printed TPU measures 24-247 MPa; calibrate)"},
    {"pla", 2400, "printed PLA 2000-2900 MPa; fold forces only scaled from the NinjaFlex fit"},
};

// Seed 6.4.3: "0.4 mm folds at 3.0 N, 0.6 mm folds at 3.65 N, 0.8 mm folds at 6.4 N and 1.0 mm folds at
// 8.15 N", hinges 0.6, 0.8, 0.4, 1.0 mm from left to right.
const std::vector<ThesisFoldPoint> kThesisRow = {{0.6, 3.65}, {0.8, 6.4}, {0.4, 3.0}, {1.0, 8.15}};

const std::vector<std::string> kListNames = {kHingeThicknessKey};

// A row longer than this is a typing error, not a specimen.
constexpr std::size_t kMaxCells = 1000;
constexpr double kMaxHingeMm = 20;

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

double FoldCellLaw::compressionMm(double f) const {
  if (!folded) return f / k_pre_n_per_mm;
  // Below the residual force only the walls unload (the fold stays); in a monotonic compression the force
  // never comes down there (each drop ends above the residual force of every cell folded before).
  if (f <= residual_n) return u_fold_mm + (f - residual_n) / k_pre_n_per_mm;
  const double f_full = residual_n + k_post_n_per_mm * (u_full_mm - u_fold_mm);
  if (f <= f_full) return u_fold_mm + (f - residual_n) / k_post_n_per_mm;
  return u_full_mm + (f - f_full) / k_solid_n_per_mm;
}

double FoldCellLaw::foldCompressionMm(double f) const {
  if (!folded) return 0;
  const double f_full = residual_n + k_post_n_per_mm * (u_full_mm - u_fold_mm);
  return std::max(0.0, compressionMm(f) - std::min(f, f_full) / k_pre_n_per_mm);
}

double foldRowCompressionMm(const std::vector<FoldCellLaw>& cells, double f) {
  double u = 0;
  for (const auto& c : cells) u += c.compressionMm(f);
  return u;
}

double foldRowForceN(const std::vector<FoldCellLaw>& cells, double x_mm) {
  if (x_mm <= foldRowCompressionMm(cells, 0)) return 0;
  double lo = 0, hi = 1;
  while (foldRowCompressionMm(cells, hi) < x_mm) hi *= 2;
  for (int i = 0; i < 200 && hi - lo > 1e-12 * std::max(1.0, hi); ++i) {
    const double mid = 0.5 * (lo + hi);
    (foldRowCompressionMm(cells, mid) < x_mm ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

const std::vector<FoldMaterial>& foldMaterials() {
  return kMaterials;
}

const FoldMaterial& foldMaterial(const std::string& name) {
  for (const auto& m : kMaterials) {
    if (m.name == name) return m;
  }
  std::string names;
  for (const auto& m : kMaterials) names += (names.empty() ? "" : ", ") + m.name;
  throw ParamError("unknown material '" + name + "' (known: " + names + ")");
}

const std::vector<ThesisFoldPoint>& thesisFoldRow() {
  return kThesisRow;
}

const std::vector<std::string>& foldListParamNames() {
  return kListNames;
}

std::vector<ParamSpec> foldParamSpecs(const std::string& material) {
  const double modulus = foldMaterial(material).youngs_modulus_mpa;
  // Cell width, height and depth from the thesis (seed, 6.4: 15 × 7.5 × 7.5 mm); wall, member and middle
  // connector thickness are not given in its text and are chosen (README.md).
  return {
      {"cell_width_mm", 15, 2, 500, "c: cell width along the row (thesis: 15)"},
      {"cell_height_mm", 7.5, 0.5, 500, "cell height (thesis: 7.5); not used by the force model"},
      {"cell_depth_mm", 7.5, 0.2, 500,
       "b: cell depth across the row (thesis: 7.5); fold forces scale with it"},
      {"wall_thickness_mm", 1.0, 0.05, 100, "w: wall thickness"},
      {"member_thickness_mm", 1.5, 0.05, 100, "t: member thickness; every hinge must be thinner"},
      {"middle_connector_thickness_mm", 1.0, 0.05, 100, "m: middle-connector thickness"},
      {"youngs_modulus_mpa", modulus, 0.1, 1e6, "E: the material's modulus (default: the material table)"},
      {"fold_force_offset_n", kFoldFitOffsetN, 0, 1e5,
       "F0 of F = E/12MPa * b/7.5mm * (F0 + beta t^3) (fitted to the thesis row)"},
      {"fold_force_cubic_n_per_mm3", kFoldFitCubicNPerMm3, 0, 1e7,
       "beta of the fold-force law (fitted to the thesis row)"},
      {"prefold_compression_mm", 0.5, 0.001, 50, "compression of a cell when it folds (assumed, every cell)"},
      {"postfold_force_ratio", 0.3, 0, 0.95, "force a folded cell carries right after its snap / fold force"},
      {"postfold_stiffness_ratio", 0.05, 0.001, 1, "stiffness of a folding cell / its pre-fold stiffness"},
      {"solid_stiffness_ratio", 10, 1, 1e4, "stiffness of a fully folded cell / its pre-fold stiffness"},
  };
}

FoldRowModel::FoldRowModel(const std::string& material, const ParamValues& params, const ParamLists& lists)
    : material_(material) {
  params_ = resolveParams(foldParamSpecs(material), params);
  for (const auto& [key, values] : lists) {
    if (std::find(kListNames.begin(), kListNames.end(), key) == kListNames.end()) {
      throw ParamError("unknown list parameter '" + key + "' (known: " + kHingeThicknessKey + ")");
    }
  }
  const auto it = lists.find(kHingeThicknessKey);
  if (it == lists.end()) {
    throw ParamError(std::string("parameter '") + kHingeThicknessKey +
                     "' is required: one hinge thickness per cell, left to right");
  }
  if (it->second.empty()) {
    throw ParamError(std::string("parameter '") + kHingeThicknessKey + "' is empty: give one value per cell");
  }
  if (it->second.size() > kMaxCells) {
    throw ParamError(std::string("parameter '") + kHingeThicknessKey + "' has " +
                     std::to_string(it->second.size()) + " cells (at most " + std::to_string(kMaxCells) +
                     ")");
  }
  const double member = params_.at("member_thickness_mm");
  for (std::size_t i = 0; i < it->second.size(); ++i) {
    const double t = it->second[i];
    const std::string where = std::string("parameter '") + kHingeThicknessKey + "' cell " + std::to_string(i);
    if (!std::isfinite(t) || t <= 0) throw ParamError(where + ": " + num(t) + " mm is not positive");
    if (t > kMaxHingeMm) throw ParamError(where + ": " + num(t) + " mm is out of range (0, 20]");
    if (t >= member) {
      throw ParamError(where + ": " + num(t) +
                       " mm is not thinner than member_thickness_mm = " + num(member) + " mm");
    }
  }
  hinges_mm_ = it->second;
  const double a = plateHalfLengthMm();
  if (!(a > member)) {
    throw ParamError(
        "geometry: cell_width_mm/2 - wall_thickness_mm - middle_connector_thickness_mm = " + num(a) +
        " mm must exceed member_thickness_mm = " + num(member) + " mm (the members are too short to fold)");
  }
}

double FoldRowModel::plateHalfLengthMm() const {
  return params_.at("cell_width_mm") / 2 - params_.at("wall_thickness_mm") -
         params_.at("middle_connector_thickness_mm");
}

double FoldRowModel::amplitudeMaxMm() const {
  const double a = plateHalfLengthMm(), t = params_.at("member_thickness_mm");
  return std::sqrt(a * a - t * t);
}

double FoldRowModel::compressionRatio() const {
  const double w = params_.at("wall_thickness_mm"), t = params_.at("member_thickness_mm");
  return (2 * w + 2 * t + params_.at("middle_connector_thickness_mm")) / params_.at("cell_width_mm");
}

double FoldRowModel::foldStrokeMm() const {
  return 2 * (plateHalfLengthMm() - params_.at("member_thickness_mm"));
}

double FoldRowModel::bumpHeightMm(double s_mm) const {
  if (!(s_mm > 0)) return 0;
  if (s_mm >= foldStrokeMm()) return amplitudeMaxMm();
  const double a = plateHalfLengthMm(), l = a - s_mm / 2;
  return std::sqrt(a * a - l * l);
}

double FoldRowModel::foldForceN(std::size_t cell) const {
  const double t = hinges_mm_.at(cell);
  const double scale =
      params_.at("youngs_modulus_mpa") / kFoldFitModulusMpa * params_.at("cell_depth_mm") / kFoldFitDepthMm;
  return scale * (params_.at("fold_force_offset_n") + params_.at("fold_force_cubic_n_per_mm3") * t * t * t);
}

double FoldRowModel::prefoldStiffnessNPerMm(std::size_t cell) const {
  return foldForceN(cell) / params_.at("prefold_compression_mm");
}

double FoldRowModel::cellMaxCompressionMm() const {
  return params_.at("prefold_compression_mm") + foldStrokeMm();
}

double FoldRowModel::rowMaxCompressionMm() const {
  return static_cast<double>(cellCount()) * cellMaxCompressionMm();
}

std::vector<FoldCellLaw> FoldRowModel::cellLaws() const {
  std::vector<FoldCellLaw> cells;
  for (std::size_t i = 0; i < cellCount(); ++i) {
    FoldCellLaw c;
    c.fold_force_n = foldForceN(i);
    c.k_pre_n_per_mm = prefoldStiffnessNPerMm(i);
    c.k_post_n_per_mm = params_.at("postfold_stiffness_ratio") * c.k_pre_n_per_mm;
    c.k_solid_n_per_mm = params_.at("solid_stiffness_ratio") * c.k_pre_n_per_mm;
    c.u_fold_mm = params_.at("prefold_compression_mm");
    c.u_full_mm = cellMaxCompressionMm();
    c.residual_n = params_.at("postfold_force_ratio") * c.fold_force_n;
    cells.push_back(c);
  }
  return cells;
}

FoldRowPrediction FoldRowModel::predict(double step_mm) const {
  if (!(step_mm > 0)) throw ParamError("fold row prediction: step " + num(step_mm) + " mm is not positive");
  std::vector<FoldCellLaw> cells = cellLaws();
  FoldRowPrediction out;
  out.max_compression_mm = rowMaxCompressionMm();
  out.curve.push_back({0, 0});
  double x = 0;
  while (true) {
    // The next fold: the weakest unfolded cell (the leftmost of equals). The common force rises with the
    // compression until it reaches that cell's fold force.
    std::size_t next = cells.size();
    for (std::size_t i = 0; i < cells.size(); ++i) {
      if (!cells[i].folded && (next == cells.size() || cells[i].fold_force_n < cells[next].fold_force_n))
        next = i;
    }
    const bool done = next == cells.size();
    const double x_stop =
        done ? std::max(x, out.max_compression_mm) : foldRowCompressionMm(cells, cells[next].fold_force_n);
    for (int i = 1;; ++i) {
      const double xs = x + i * step_mm;
      if (xs >= x_stop - 1e-6 * step_mm) break;
      out.curve.push_back({xs, foldRowForceN(cells, xs)});
    }
    if (done) {
      if (x_stop > x) out.curve.push_back({x_stop, foldRowForceN(cells, x_stop)});
      out.max_compression_mm = x_stop;
      break;
    }
    const double peak = cells[next].fold_force_n;
    out.curve.push_back({x_stop, peak});
    // The snap: the cell jumps to its folded branch at the same row compression and the force drops to
    // where the row is in equilibrium again.
    cells[next].folded = true;
    const double after = foldRowForceN(cells, x_stop);
    out.curve.push_back({x_stop, after});
    out.events.push_back({next, peak, x_stop, after});
    x = x_stop;
  }
  return out;
}

}  // namespace metabench::sim
