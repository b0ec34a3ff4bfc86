// Fold cells (seed, chapter 6): the geometry of one cell, its fold force, and a row of cells in series
// compressed under displacement control, folding one after the other. See README.md.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "sim/params.h"

namespace metabench::sim {

// A printable material of fold cells. Only the modulus enters the model: fold forces scale with it.
struct FoldMaterial {
  std::string name;  // "ninjaflex", "pla"
  double youngs_modulus_mpa;
  std::string note;  // where the value comes from
};

// The material table, in a fixed order; `ninjaflex` first (the default, the thesis's material).
const std::vector<FoldMaterial>& foldMaterials();
// Throws ParamError naming the material and the known ones.
const FoldMaterial& foldMaterial(const std::string& name);
inline constexpr const char* kDefaultFoldMaterial = "ninjaflex";

// The thesis's row test (seed, 6.4.3, Fig. 6.11), cells left to right: hinge thickness and the force at
// which that cell folded.
struct ThesisFoldPoint {
  double hinge_thickness_mm;
  double fold_force_n;
};
const std::vector<ThesisFoldPoint>& thesisFoldRow();

// The fold-force law F = (E / E_ref) (b / b_ref) (F0 + β t³), t the hinge thickness, E the modulus, b the
// cell depth. F0 and β are a least-squares fit to thesisFoldRow() at the thesis's material and depth
// (README.md); they are the defaults of the parameters fold_force_offset_n and fold_force_cubic_n_per_mm3.
inline constexpr double kFoldFitOffsetN = 2.7445;       // F0, fitted
inline constexpr double kFoldFitCubicNPerMm3 = 5.7042;  // β, fitted
inline constexpr double kFoldFitModulusMpa = 12;        // E_ref: NinjaFlex datasheet modulus
inline constexpr double kFoldFitDepthMm = 7.5;          // b_ref: the thesis's cell depth

// The list parameter of a row: one hinge thickness per cell, left to right (cell 0 is the leftmost).
inline constexpr const char* kHingeThicknessKey = "hinge_thickness_mm";
// Names of the fold row's list parameters ({"hinge_thickness_mm"}).
const std::vector<std::string>& foldListParamNames();
// The scalar parameters; the default of youngs_modulus_mpa is that of `material`. Throws ParamError for an
// unknown material.
std::vector<ParamSpec> foldParamSpecs(const std::string& material = kDefaultFoldMaterial);

// A fold: which cell, the force at which it snapped, where (compression from contact), the force right after.
struct FoldEvent {
  std::size_t cell;
  double force_n;
  double position_mm;
  double force_after_n;
};

struct FoldCurvePoint {
  double position_mm;  // compression of the row from contact
  double force_n;      // force the stage pushes with
};

// The predicted compression of a row: the force–compression curve in the order travelled (a fold appears as
// two points at the same position, the peak and the force after the drop) and the folds in order.
struct FoldRowPrediction {
  std::vector<FoldCurvePoint> curve;
  std::vector<FoldEvent> events;
  double max_compression_mm;  // where the curve ends
};

// One cell of a row under the common force F, on its present branch (README.md, "A row under displacement
// control"). Every branch is increasing in F, so a row's total compression is an increasing function of F.
struct FoldCellLaw {
  double fold_force_n = 0;
  double k_pre_n_per_mm = 1, k_post_n_per_mm = 1, k_solid_n_per_mm = 1;
  double u_fold_mm = 0;   // compression at the fold (the end of the pre-fold line)
  double u_full_mm = 0;   // compression when fully folded
  double residual_n = 0;  // force on the folded branch at u_fold_mm (postfold ratio × fold force)
  bool folded = false;

  // The cell's compression in mm at force `force_n` >= 0. Before the fold: F / k_pre. Folded: below the
  // residual force the walls unload elastically (k_pre) with the fold kept, so an unloaded folded cell
  // keeps the compression restMm() > 0; from the residual force it keeps folding (k_post) to u_full_mm,
  // then it is solid (k_solid).
  double compressionMm(double force_n) const;
  // The compression at zero force: 0 before the fold, u_fold_mm − residual_n / k_pre after it.
  double restMm() const { return folded ? u_fold_mm - residual_n / k_pre_n_per_mm : 0; }
  // The fold compression s (the plates' part of the compression, for bumpHeightMm): 0 before the fold;
  // after it, the compression less the walls' elastic part F / k_pre (the walls take no more once the
  // cell is fully folded); never below 0.
  double foldCompressionMm(double force_n) const;
};

// The total compression of cells in series at the common force `force_n`.
double foldRowCompressionMm(const std::vector<FoldCellLaw>& cells, double force_n);
// The common force at total compression `compression_mm`: 0 where the cells at zero force are already
// that short (a folded row unloaded below its set), else the root of foldRowCompressionMm (bisection).
double foldRowForceN(const std::vector<FoldCellLaw>& cells, double compression_mm);

// A row of fold cells of one geometry and material, differing only in hinge thickness. Immutable after
// construction; const methods may be called from any thread.
class FoldRowModel {
 public:
  // `params`: scalar parameters (foldParamSpecs), missing ones take their defaults; `lists` must hold
  // hinge_thickness_mm with at least one value. Throws ParamError (naming the key) for an unknown material or
  // key, a value out of range, a missing or empty hinge list, a hinge that is not positive or not thinner
  // than the members, and a geometry whose members are too short to fold.
  FoldRowModel(const std::string& material, const ParamValues& params, const ParamLists& lists);

  const std::string& material() const { return material_; }
  const ParamValues& params() const { return params_; }  // resolved scalars
  const std::vector<double>& hingeThicknessMm() const { return hinges_mm_; }
  std::size_t cellCount() const { return hinges_mm_.size(); }

  // Half-length a = c/2 − w − m of the plates that fold up (c cell width, w wall, m middle connector).
  double plateHalfLengthMm() const;
  // amplitude_max = √((c/2 − w − m)² − t²), t the member thickness (seed, 6.4.2).
  double amplitudeMaxMm() const;
  // compression_cell = (2w + 2t + m) / c (seed, 6.4.2).
  double compressionRatio() const;
  // Bump height h = √(a² − l²) of a cell whose plates have been folded by `fold_compression_mm` (the
  // half-span l = a − s/2 shrinks); 0 at s <= 0, amplitudeMaxMm() at and beyond the full fold s = 2 (a − t).
  double bumpHeightMm(double fold_compression_mm) const;
  // The compression of the fold mechanism from flat to fully folded: 2 (a − t).
  double foldStrokeMm() const;

  // The force at which cell `cell` folds (the law above). Precondition: cell < cellCount().
  double foldForceN(std::size_t cell) const;
  // Its stiffness before the fold: every cell reaches its fold force at prefold_compression_mm.
  double prefoldStiffnessNPerMm(std::size_t cell) const;
  // The compression of one cell, elastic pre-fold part plus fold stroke, when fully folded.
  double cellMaxCompressionMm() const;
  // Every cell fully folded: cellCount() × cellMaxCompressionMm().
  double rowMaxCompressionMm() const;

  // The laws of the cells, left to right, none folded.
  std::vector<FoldCellLaw> cellLaws() const;

  // The row compressed from contact to rowMaxCompressionMm() (or through its last fold, if that comes later),
  // with curve points about `step_mm` apart between the folds. Precondition: step_mm > 0.
  FoldRowPrediction predict(double step_mm = 0.05) const;

 private:
  std::string material_;
  ParamValues params_;
  std::vector<double> hinges_mm_;
};

}  // namespace metabench::sim
