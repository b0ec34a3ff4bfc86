// A virtual printed fold row for the simulated bench: the nominal fold-row model with hidden "as printed"
// hinges and modulus, folding under the stage with memory (folded cells stay folded), viscoelastic relaxation
// after each snap, and a marker on each cell's top for the sim camera. See README.md ("The virtual row").
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "sim/fold/fold_model.h"
#include "sim/specimen_model.h"

namespace metabench::sim {

// How a printed row differs from its nominal design, and its losses.
struct FoldRowDeviation {
  double modulus_factor = 1.08;  // as-printed modulus / nominal (> 0)
  // Systematic error of every printed hinge of the batch (mm, in [-0.2, 0.2]): a nozzle that over- or
  // under-extrudes thin walls by about the same amount whatever their width. scatterFoldRowDeviation adds
  // it to each cell's own draw.
  double hinge_offset_mm = 0;
  // Standard deviation of a hinge's thickness error (mm, >= 0): the batch value from which
  // scatterFoldRowDeviation draws each cell's error. A 0.4 mm nozzle prints thin walls to about
  // ±0.02–0.05 mm (an assumption, README.md).
  double hinge_scatter_mm = 0.03;
  // Share of the force right after a snap that relaxes (TPU), in [0, 0.9], and its time constant (s, > 0).
  double relaxation_fraction = 0.08;
  double relaxation_s = 0.8;
  double viscous_n_s_per_mm = 0.002;  // force per stage speed (>= 0)
  // Each cell's hinge error, as printed − nominal (mm), left to right; empty: the hinges print as drawn.
  std::vector<double> hinge_error_mm;
};

// One print of a batch: `batch` with hinge_error_mm filled, one value per cell of `nominal_hinges_mm`: cell i
// gets hinge_offset_mm + hinge_scatter_mm · z_i, z_i a standard normal truncated to ±3 drawn from (seed,
// specimen_id, i) alone (the same print always gets the same hinges, on every platform; a longer row keeps
// the draws of the cells it shares with a shorter one), clamped so the printed hinge keeps at least half its
// nominal thickness. hinge_scatter_mm 0 gives every cell the offset alone. Throws ParamError for a scatter
// below 0, above 0.5 mm or not finite, or an offset outside [-0.2, 0.2] mm.
FoldRowDeviation scatterFoldRowDeviation(const FoldRowDeviation& batch,
                                         const std::vector<double>& nominal_hinges_mm, std::uint64_t seed,
                                         std::int64_t specimen_id);

// The row under the stage. Cells in series, cell 0 at the end the stage pushes (the leftmost), the other end
// on the frame. The elastic force F_el(d) at deflection d is the as-printed FoldRowModel's law
// (foldRowForceN over the cells' present branches); a cell folds when F_el reaches its fold force, the
// weakest unfolded cell first, possibly several in one call. Folded cells never unfold: unloading, a folded
// cell keeps its fold and the row its set (the sum of the folded cells' rest compressions); at a deflection
// within the set the row no longer touches and pushes with 0.
//
// force(d, v) = F_el(d) · (1 + g) + viscous · v, never below 0, and 0 where F_el is 0. g is the relaxation:
// g = φ / (1 − φ) right after each snap (φ = relaxation_fraction), decaying as exp(−Δt / relaxation_s) with
// the time given by setTime(), while held or moving; a snap sets it afresh. Held after a snap, the force so
// relaxes by φ of its post-snap value to the elastic one. Without setTime() time stands still (no
// relaxation). Folds are decided on F_el, so they happen where the quasi-static row folds at any speed.
//
// Not thread-safe (SpecimenModel contract: the World serialises calls).
class VirtualFoldRow final : public SpecimenModel {
 public:
  // `nominal`, `nominal_lists`: the design, as for FoldRowModel. `deviation.hinge_error_mm` must be empty or
  // hold one value per cell. Marker ids are marker_id_base + cell. Throws ParamError (naming the key or
  // field) for bad nominal parameters, a deviation out of range, or as-printed hinges or modulus the model
  // refuses (e.g. a hinge printed as thick as the members).
  VirtualFoldRow(const std::string& material, const ParamValues& nominal, const ParamLists& nominal_lists,
                 const FoldRowDeviation& deviation, int marker_id_base = 0);

  double force(double deflection_mm, double velocity_mm_s) override;
  // Never changes state (a snap it would cause is not kept).
  double peekForce(double deflection_mm, double velocity_mm_s) const override;
  // As mounted: no cell folded, no relaxation, no time yet (the next setTime() starts the clock).
  void reset() override;
  void setTime(double t_s) override { now_s_ = t_s, timed_ = true; }
  // The hidden values: hinge_<i>_mm per cell i (0-based, as printed), modulus_mpa (as printed),
  // modulus_factor, hinge_offset_mm, hinge_scatter_mm, relaxation_fraction, relaxation_s, viscous_n_s_per_mm,
  // cell_count; the quasi-static fold sequence of a monotonic compression from contact without frame
  // compliance (quasiStatic()): fold_count, and for K = 1..fold_count in order of occurrence fold_K_force_n,
  // fold_K_position_mm (compression from contact), fold_K_cell, fold_K_force_after_n;
  // stiffness_n_per_mm (the row's before its first fold); and the present state: folded_count.
  std::map<std::string, double> truth() const override;
  // One marker per cell on its top: id marker_id_base + cell, x the cell centre, y cell_height_mm + its
  // bump height.
  std::vector<SpecimenMarker> markers() const override;

  // The quasi-static compression of a fresh copy of this print (FoldRowModel::predict of the as-printed
  // model; no relaxation, no viscous part). Precondition: step_mm > 0 (else ParamError).
  FoldRowPrediction quasiStatic(double step_mm = 0.05) const { return printed_.predict(step_mm); }

  // Each cell's bump height (mm) at the present state: 0 before it folds, then bumpHeightMm of its fold
  // compression.
  std::vector<double> bumpHeightsMm() const;
  // Each cell centre's x (mm) from the contact point at the present state (the row's end on the stage side
  // sits at the deflection while it touches, at the set when it does not).
  std::vector<double> cellCentresMm() const;
  std::vector<bool> foldedCells() const;
  // The deflection, the elastic force and the relaxation g of the last force() call.
  double deflectionMm() const { return memory_.deflection_mm; }
  double elasticForceN() const { return memory_.elastic_n; }
  double relaxation() const { return memory_.relaxation; }

  const FoldRowModel& nominalModel() const { return nominal_; }
  const FoldRowModel& printedModel() const { return printed_; }
  const FoldRowDeviation& deviation() const { return deviation_; }
  int markerIdBase() const { return marker_id_base_; }

 private:
  struct Memory {
    std::vector<FoldCellLaw> cells;  // with their folded flags
    double relaxation = 0;           // g
    double time_s = 0;               // when g was last brought up to date
    bool timed = false;              // time_s is set
    double deflection_mm = 0;        // of the last call
    double elastic_n = 0;            // F_el of the last call
  };
  double evaluate(double deflection_mm, double velocity_mm_s, Memory& memory) const;

  FoldRowModel nominal_;
  FoldRowDeviation deviation_;
  FoldRowModel printed_;
  int marker_id_base_;
  Memory memory_;
  double now_s_ = 0;
  bool timed_ = false;
};

}  // namespace metabench::sim
