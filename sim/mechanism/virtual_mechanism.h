// A virtual printed mechanism for the simulated bench: the slot drive of the as-printed mechanism (hinge
// stiffness scatter, a scale error of the printed cells, a series compliance at the pin, pin friction), the
// handle force on the gauge and one marker per tracked vertex for the sim camera. See README.md ("The
// virtual mechanism").
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "sim/mechanism/mechanism.h"
#include "sim/mechanism/slot.h"
#include "sim/specimen_model.h"

namespace metabench::sim::mechanism {

// How a printed mechanism differs from its file.
struct MechanismDeviation {
  // Standard deviation of ln(printed / nominal hinge stiffness) per cell, in percent (0..100): each cell's
  // factor is exp(pct/100 · z), z a standard normal truncated to ±3.
  double hinge_scatter_pct = 10;
  // Printed / nominal hinge stiffness of the whole batch (0.1..10), every cell; the scatter is around it.
  double hinge_stiffness_factor = 1;
  double scale_factor = 1.01;  // printed cell size / nominal (0.5..2)
  // Series compliance between the slot pin and the handle (mm/N, >= 0): the handle lags the stage by F · c.
  double hinge_compliance_mm_per_n = 0.02;
  double friction_n = 0.02;  // constant friction of the pin along the stage axis, against the motion (>= 0)
  // Each cell's printed / nominal hinge stiffness, index j * cols + i (void cells 1); empty: all 1.
  std::vector<double> hinge_factor;
};

// One print: `batch` with hinge_factor drawn per cell from (seed, specimen_id, cell index) alone (the same
// print always gets the same hinges, on every platform): hinge_stiffness_factor times the cell's scatter.
// hinge_scatter_pct 0 gives every cell exactly hinge_stiffness_factor. Throws MechanismError for a scatter
// outside 0..100 or a stiffness factor outside 0.1..10 (or either not finite).
MechanismDeviation scatterMechanismDeviation(const MechanismDeviation& batch, const MechanismSpec& spec,
                                             std::uint64_t seed, std::int64_t specimen_id);

// The mechanism on the bench. At construction the nominal and the as-printed mechanism are each driven once
// over the stroke (predictSlot, forward only: the mechanism is elastic without branches, so the return
// follows the same curve), 5 % beyond it for the lag; force() and peekForce() only interpolate those
// tables, they never solve an NLP.
//
// force(d, v): the handle coordinate s (mm along the stage axis from rest) solves s + c · F(s) = d (the
// compliance c takes the mechanism's force F(s) = dE/ds of the as-printed mechanism; the table is linear
// between samples, so the root is exact within a segment; assumes 1 + c · dF/ds > 0, i.e. no snap through
// the compliance); the gauge reads F(s) + friction · sign(v). At d <= 0 the pin is not engaged: force 0,
// s = 0. Beyond the tables' last converged sample F and the positions are held at it.
//
// Not thread-safe (SpecimenModel contract: the World serialises calls).
class VirtualMechanism final : public SpecimenModel {
 public:
  // `nominal`: the file; `slot`: the drive of the nominal mechanism (axis, stroke, cell size, k, samples).
  // Marker ids: `marker_ids` (one per tracked vertex) if not empty, else marker_id_base + index in track.
  // Throws MechanismError for the drive's errors (predictSlot), a deviation out of range or a hinge_factor of
  // the wrong size, marker_ids of the wrong size, or an as-printed drive without a converged sample.
  VirtualMechanism(const MechanismSpec& nominal, const SlotOptions& slot, const MechanismDeviation& deviation,
                   int marker_id_base = 0, std::vector<int> marker_ids = {});

  double force(double deflection_mm, double velocity_mm_s) override;
  double peekForce(double deflection_mm, double velocity_mm_s) const override;
  void reset() override { s_mm_ = 0; }
  // path_scale (the scale factor), hinge_scatter_pct, hinge_factor_<i>_<j> per non-void cell (i, j),
  // hinge_compliance_mm_per_n, friction_n; handle_force_max_n: the largest gauge reading of a slow push over
  // the stroke (max F(s) over the handle positions the stroke reaches, plus the friction);
  // marker_<i>_<j>_rms_mm per tracked vertex (i, j), path_rms_mm, path_max_mm: the true paths against the
  // nominal prediction, both sampled at the same handle positions (the true drive's samples up to the end of
  // the stroke) and compared after one joint similarity alignment (comparePaths, nominal -> true);
  // stroke_mm; and the present state: handle_mm (s).
  std::map<std::string, double> truth() const override;
  // One marker per tracked vertex at its true position at the present s, in the specimen's frame (x along
  // the stage axis from the handle's rest position, y across it, turned by +90 degrees; mm).
  std::vector<SpecimenMarker> markers() const override;
  // The file's covers (MechanismSpec::covers) where their rigid cells are at the present s, same frame: each
  // polygon carried by the similarity that takes its cell's corners from rest to their present positions.
  std::vector<SpecimenOccluder> occluders() const override;

  // The handle coordinate s (mm) at stage deflection d: the lag relation above, without changing state.
  double handleAt(double deflection_mm) const;
  double handleMm() const { return s_mm_; }
  // The as-printed drive (the true vertex paths over s, bench frame, mm) and the nominal one.
  const SlotPrediction& truePath() const { return printed_; }
  const SlotPrediction& nominalPath() const { return nominal_; }
  const MechanismDeviation& deviation() const { return deviation_; }
  const std::vector<int>& markerIds() const { return marker_ids_; }

 private:
  double mechanismForce(double s_mm) const;  // F(s) from the table
  std::size_t segment(double s_mm) const;    // k with s_[k] <= s < s_[k + 1], clamped

  // A cover and how it rides: the rows of its cell's four corners among the drives' tracked positions (the
  // constructor appends them to the tracked vertices), those corners and the polygon at rest (bench frame).
  struct CoverPose {
    std::vector<std::size_t> corner_rows;
    std::vector<Eigen::Vector2d> rest_corners_mm;
    std::vector<Eigen::Vector2d> polygon_mm;
  };

  MechanismSpec spec_;  // the file (its track: the markers)
  std::vector<CoverPose> covers_;
  MechanismDeviation deviation_;
  SlotPrediction nominal_;
  SlotPrediction printed_;
  std::vector<int> marker_ids_;
  // The converged samples of the printed forward drive: s, F, tracked positions.
  std::vector<double> s_;
  std::vector<double> f_;
  std::vector<std::size_t> rows_;  // their indices in printed_.forward
  double f_min_ = 0, f_max_ = 0;
  double s_mm_ = 0;
};

}  // namespace metabench::sim::mechanism
