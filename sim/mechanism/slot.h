// The slot drive: the linear stage moves the mechanism's handle through a pin in a slot, setting the handle's
// coordinate along the stage axis only; the other coordinate is free and the energy decides it.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "sim/mechanism/mechanism.h"

namespace metabench::sim::mechanism {

struct SlotOptions {
  // The stage axis d in the file's frame (x right, y up); normalised. Zero: the direction of the handle
  // path's start (from the handle's rest position to the first path point that differs from it).
  Eigen::Vector2d direction{0, 0};
  // How far the handle is driven along d, in cell lengths. 0: the path's extent along d (the largest
  // d · (p − handle rest) over the path points).
  double stroke_cells = 0;
  int samples = 200;         // points from 0 to the stroke, both included (>= 2)
  double cell_size_mm = 20;  // printed cell edge: one cell length of the file
  // k in N·mm per rad² per unit of the file's stiffness: a cell of file stiffness k_i stores
  // k · k_i · (alpha_i − pi/2)^2 N·mm.
  double hinge_stiffness_nmm = 1;
  bool return_stroke = true;  // also drive back from the stroke to 0
};

// The stage axis of a mechanism: the direction, the handle's rest position and the stroke (cell units).
struct SlotAxis {
  Eigen::Vector2d direction = Eigen::Vector2d::UnitX();   // unit, file frame
  Eigen::Vector2d normal = Eigen::Vector2d::UnitY();      // direction turned by +90 degrees
  Eigen::Vector2d handle_rest = Eigen::Vector2d::Zero();  // cell units
  double stroke_cells = 0;
  // File coordinates (cell units) -> bench frame (mm): x along d from the handle's rest position, y along
  // the normal; i.e. the mechanism turned so that d points along +x, scaled by the cell size.
  Eigen::Vector2d toBench(const Eigen::Vector2d& p_cells, double cell_size_mm) const {
    const Eigen::Vector2d r = p_cells - handle_rest;
    return cell_size_mm * Eigen::Vector2d(direction.dot(r), normal.dot(r));
  }
};

// The axis for `options` (direction, stroke; samples and sizes are not looked at). No solve is run. Throws
// MechanismError if the direction is not finite, the path gives no direction (fewer than two distinct
// points) when none is given, the stroke is not positive and finite, or the handle cannot move along d at
// rest ("the handle cannot move along the stage axis (d = ...)": its mobility along d is below 1e-6 of its
// largest, or it cannot move at all).
SlotAxis slotAxis(const MechanismSpec& spec, const SlotOptions& options);

// One sample of the drive. Positions are in the bench frame (SlotAxis::toBench).
struct SlotSample {
  double s_mm = 0;  // handle coordinate along d from rest (the stage's set value)
  // Force along d on the handle, F = dE/ds (N; positive: the mechanism pushes back against increasing s).
  double force_n = 0;
  double energy_nmm = 0;
  // The solve ended with Ipopt status 0 within the constraint tolerance and the handle at s. A sample that
  // did not converge keeps the last converged configuration (its positions, force and energy are that
  // configuration's) and is flagged, never dropped.
  bool converged = false;
  int iterations = 0;
  Eigen::Vector2d handle_mm = Eigen::Vector2d::Zero();  // x = s_mm where converged; y free
  std::vector<Eigen::Vector2d> tracked_mm;              // MechanismSpec::track, same order
};

struct SlotPrediction {
  SlotAxis axis;
  double cell_size_mm = 0;
  double hinge_stiffness_nmm = 0;
  double stroke_mm = 0;
  std::vector<GridVertex> track;
  std::vector<SlotSample> forward;  // s from 0 to stroke_mm
  std::vector<SlotSample> back;     // s from stroke_mm to 0 (empty without return_stroke)
  int solver_failures = 0;          // samples of both strokes that did not converge
  // Every vertex of the mechanism (MechanismSpec::vertices() order) at rest, bench frame.
  std::vector<GridVertex> vertices;
  std::vector<Eigen::Vector2d> rest_mm;
  // Each non-void cell at rest as a polygon (bottom-left, bottom-right, top-right, top-left), bench frame.
  struct CellOutline {
    int i = 0, j = 0;
    CellType type = CellType::kRigid;
    std::vector<Eigen::Vector2d> corners_mm;
  };
  std::vector<CellOutline> outlines;
};

// Drives the handle along d from 0 to the stroke (and back), each sample an energy minimisation with the
// handle held by the single row d · p = d · (p0 + s d) (the Formulation's energy mode with one direction),
// warm-started from the previous sample (state extrapolated linearly, multipliers carried over).
//
// Force: the solve's objective is the file's energy D = sum k_i (alpha_i − pi/2)^2 (rad², file stiffness
// units) and its handle row's multiplier lambda gives dD/dc = −lambda for the row's value c = d · target in
// cell lengths. With E = k D (N·mm) and s_mm = c · cell_size_mm, F = dE/ds_mm = −k lambda / cell_size_mm
// in N.
//
// Uses the reduced formulation; every Ipopt call holds the process-wide lock (sim/ipopt_lock.h). Throws
// MechanismError for the cases of slotAxis(), samples < 2, a cell size or k not positive and finite, and
// mechanisms that cannot be simulated (simulate()'s errors: unanchored parts, the size bound).
SlotPrediction predictSlot(const MechanismSpec& spec, const SlotOptions& options);

// predictSlot through a small process-wide cache of the last 16 distinct inputs (the mechanism's cells,
// stiffness, anchors, handle, path and tracked vertices, and every option, compared exactly): a run's
// prediction and its virtual print are solved once, not again at mount or for the next run of the same
// specimen. Thread-safe; the solve itself runs outside the cache's lock (two threads asking for the same
// new input may both solve it). Errors as predictSlot (not cached).
SlotPrediction predictSlotCached(const MechanismSpec& spec, const SlotOptions& options);

// The sample at handle coordinate s_mm, linear between the converged samples of `samples` (ordered by s,
// increasing or decreasing) that enclose it; clamped to the first or last converged sample outside their
// range. Precondition: at least one converged sample (else MechanismError).
SlotSample interpolateSlot(const std::vector<SlotSample>& samples, double s_mm);

}  // namespace metabench::sim::mechanism
