// The virtual fold row: as-printed hinges and modulus, sequential folding with memory, relaxation after each
// snap, and the cells' markers.
#include "sim/fold/virtual_fold_row.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "sim/seeded_random.h"

namespace metabench::sim {

namespace {

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

void require(bool ok, const std::string& message) {
  if (!ok) throw ParamError("fold row deviation: " + message);
}

// A printed hinge keeps at least this share of its nominal thickness, whatever the draw.
constexpr double kMinHingeShare = 0.5;
// Largest hinge scatter taken as a print's (beyond it the row is not the design any more).
constexpr double kMaxHingeScatterMm = 0.5;
// Largest systematic hinge error of a batch.
constexpr double kMaxHingeOffsetMm = 0.2;

const FoldRowDeviation& checked(const FoldRowDeviation& d, std::size_t cells) {
  require(d.modulus_factor > 0 && std::isfinite(d.modulus_factor),
          "modulus_factor must be > 0, got " + num(d.modulus_factor));
  require(d.hinge_scatter_mm >= 0 && d.hinge_scatter_mm <= kMaxHingeScatterMm,
          "hinge_scatter_mm must be in [0, 0.5] mm, got " + num(d.hinge_scatter_mm));
  require(std::abs(d.hinge_offset_mm) <= kMaxHingeOffsetMm,
          "hinge_offset_mm must be in [-0.2, 0.2] mm, got " + num(d.hinge_offset_mm));
  require(d.relaxation_fraction >= 0 && d.relaxation_fraction <= 0.9,
          "relaxation_fraction must be in [0, 0.9], got " + num(d.relaxation_fraction));
  require(d.relaxation_s > 0 && std::isfinite(d.relaxation_s),
          "relaxation_s must be > 0 s, got " + num(d.relaxation_s));
  require(d.viscous_n_s_per_mm >= 0 && std::isfinite(d.viscous_n_s_per_mm),
          "viscous_n_s_per_mm must be >= 0, got " + num(d.viscous_n_s_per_mm));
  require(d.hinge_error_mm.empty() || d.hinge_error_mm.size() == cells,
          "hinge_error_mm has " + std::to_string(d.hinge_error_mm.size()) + " values for " +
              std::to_string(cells) + " cells");
  for (std::size_t i = 0; i < d.hinge_error_mm.size(); ++i) {
    require(std::isfinite(d.hinge_error_mm[i]),
            "hinge_error_mm of cell " + std::to_string(i) + " is not finite");
  }
  return d;
}

FoldRowModel printedRow(const FoldRowModel& nominal, const FoldRowDeviation& d) {
  ParamValues params = nominal.params();
  params["youngs_modulus_mpa"] *= d.modulus_factor;
  std::vector<double> hinges = nominal.hingeThicknessMm();
  for (std::size_t i = 0; i < d.hinge_error_mm.size(); ++i) hinges[i] += d.hinge_error_mm[i];
  try {
    return FoldRowModel(nominal.material(), params, {{kHingeThicknessKey, hinges}});
  } catch (const ParamError& e) {
    throw ParamError(std::string("as-printed fold row: ") + e.what());
  }
}

}  // namespace

FoldRowDeviation scatterFoldRowDeviation(const FoldRowDeviation& batch,
                                         const std::vector<double>& nominal_hinges_mm, std::uint64_t seed,
                                         std::int64_t specimen_id) {
  require(batch.hinge_scatter_mm >= 0 && batch.hinge_scatter_mm <= kMaxHingeScatterMm,
          "hinge_scatter_mm must be in [0, 0.5] mm, got " + num(batch.hinge_scatter_mm));
  require(std::abs(batch.hinge_offset_mm) <= kMaxHingeOffsetMm,
          "hinge_offset_mm must be in [-0.2, 0.2] mm, got " + num(batch.hinge_offset_mm));
  FoldRowDeviation d = batch;
  d.hinge_error_mm.assign(nominal_hinges_mm.size(), 0.0);
  auto clamped = [&](double error, std::size_t i) {
    return std::max(error, -(1 - kMinHingeShare) * nominal_hinges_mm[i]);
  };
  if (batch.hinge_scatter_mm == 0) {
    for (std::size_t i = 0; i < nominal_hinges_mm.size(); ++i)
      d.hinge_error_mm[i] = clamped(batch.hinge_offset_mm, i);
    return d;
  }
  // A stream of its own (the seed mixed with a fixed tag), apart from the spring draws of the same
  // specimen; then one state per cell from the cell index, so a cell's draw does not depend on the others.
  std::uint64_t state = seed ^ 0x666f6c64726f7721ULL;
  state = splitMix64(state) ^ static_cast<std::uint64_t>(specimen_id);
  const std::uint64_t print_state = splitMix64(state);
  for (std::size_t i = 0; i < nominal_hinges_mm.size(); ++i) {
    std::uint64_t cell_state = print_state ^ (0xd1b54a32d192ed03ULL * (static_cast<std::uint64_t>(i) + 1));
    splitMix64(cell_state);
    const double r = std::sqrt(-2.0 * std::log(unitOpen(cell_state)));
    const double z = std::clamp(r * std::cos(2.0 * M_PI * unitOpen(cell_state)), -3.0, 3.0);
    d.hinge_error_mm[i] = clamped(batch.hinge_offset_mm + batch.hinge_scatter_mm * z, i);
  }
  return d;
}

VirtualFoldRow::VirtualFoldRow(const std::string& material, const ParamValues& nominal,
                               const ParamLists& nominal_lists, const FoldRowDeviation& deviation,
                               int marker_id_base)
    : nominal_(material, nominal, nominal_lists),
      deviation_(checked(deviation, nominal_.cellCount())),
      printed_(printedRow(nominal_, deviation_)),
      marker_id_base_(marker_id_base) {
  reset();
}

void VirtualFoldRow::reset() {
  memory_ = Memory{};
  memory_.cells = printed_.cellLaws();
  now_s_ = 0;
  timed_ = false;
}

double VirtualFoldRow::evaluate(double d, double v, Memory& m) const {
  // Relaxation first, up to the present time (the snap below, if any, then starts it afresh).
  // A time earlier than the last one (not the World's order) does not undo any decay.
  if (timed_ && (!m.timed || now_s_ > m.time_s)) {
    if (m.timed) m.relaxation *= std::exp(-(now_s_ - m.time_s) / deviation_.relaxation_s);
    m.time_s = now_s_;
    m.timed = true;
  }
  double elastic = foldRowForceN(m.cells, d);
  // Snaps at this deflection: the weakest unfolded cell (the leftmost of equals) folds if the common force
  // has reached its fold force; the force drops, and the next may fold too if it is still above its own.
  bool snapped = false;
  while (true) {
    std::size_t next = m.cells.size();
    for (std::size_t i = 0; i < m.cells.size(); ++i) {
      if (!m.cells[i].folded &&
          (next == m.cells.size() || m.cells[i].fold_force_n < m.cells[next].fold_force_n))
        next = i;
    }
    if (next == m.cells.size() || elastic < m.cells[next].fold_force_n) break;
    m.cells[next].folded = true;
    snapped = true;
    elastic = foldRowForceN(m.cells, d);
  }
  if (snapped) {
    const double phi = deviation_.relaxation_fraction;
    m.relaxation = phi / (1 - phi);
  }
  m.deflection_mm = d;
  m.elastic_n = elastic;
  // Out of touch (within the set, or behind the rest position) the row pushes with nothing.
  if (!(elastic > 0)) return 0;
  return std::max(0.0, elastic * (1 + m.relaxation) + deviation_.viscous_n_s_per_mm * v);
}

double VirtualFoldRow::force(double deflection_mm, double velocity_mm_s) {
  return evaluate(deflection_mm, velocity_mm_s, memory_);
}

double VirtualFoldRow::peekForce(double deflection_mm, double velocity_mm_s) const {
  Memory copy = memory_;
  return evaluate(deflection_mm, velocity_mm_s, copy);
}

std::vector<bool> VirtualFoldRow::foldedCells() const {
  std::vector<bool> out;
  for (const auto& c : memory_.cells) out.push_back(c.folded);
  return out;
}

std::vector<double> VirtualFoldRow::bumpHeightsMm() const {
  std::vector<double> out;
  for (const auto& c : memory_.cells)
    out.push_back(printed_.bumpHeightMm(c.foldCompressionMm(memory_.elastic_n)));
  return out;
}

std::vector<double> VirtualFoldRow::cellCentresMm() const {
  // The far end rests on the frame at n · c; every cell is c minus its compression long, so the row's end on
  // the stage side is at the sum of the compressions (the deflection while it touches).
  const double c = printed_.params().at("cell_width_mm");
  const double f = memory_.elastic_n;
  double x = foldRowCompressionMm(memory_.cells, f);
  std::vector<double> out;
  for (const auto& cell : memory_.cells) {
    const double length = c - cell.compressionMm(f);
    out.push_back(x + length / 2);
    x += length;
  }
  return out;
}

std::vector<SpecimenMarker> VirtualFoldRow::markers() const {
  const double height = printed_.params().at("cell_height_mm");
  const auto x = cellCentresMm();
  const auto bump = bumpHeightsMm();
  std::vector<SpecimenMarker> out;
  for (std::size_t i = 0; i < x.size(); ++i) {
    out.push_back({marker_id_base_ + static_cast<int>(i), x[i], height + bump[i]});
  }
  return out;
}

std::map<std::string, double> VirtualFoldRow::truth() const {
  std::map<std::string, double> out;
  const auto& hinges = printed_.hingeThicknessMm();
  for (std::size_t i = 0; i < hinges.size(); ++i) out["hinge_" + std::to_string(i) + "_mm"] = hinges[i];
  out["cell_count"] = static_cast<double>(hinges.size());
  out["modulus_mpa"] = printed_.params().at("youngs_modulus_mpa");
  out["modulus_factor"] = deviation_.modulus_factor;
  out["hinge_offset_mm"] = deviation_.hinge_offset_mm;
  out["hinge_scatter_mm"] = deviation_.hinge_scatter_mm;
  out["relaxation_fraction"] = deviation_.relaxation_fraction;
  out["relaxation_s"] = deviation_.relaxation_s;
  out["viscous_n_s_per_mm"] = deviation_.viscous_n_s_per_mm;
  // The folds do not depend on the curve's step: one step over the whole travel keeps the curve short.
  const FoldRowPrediction p = quasiStatic(printed_.rowMaxCompressionMm());
  out["fold_count"] = static_cast<double>(p.events.size());
  for (std::size_t k = 0; k < p.events.size(); ++k) {
    const std::string key = "fold_" + std::to_string(k + 1) + "_";
    out[key + "force_n"] = p.events[k].force_n;
    out[key + "position_mm"] = p.events[k].position_mm;
    out[key + "cell"] = static_cast<double>(p.events[k].cell);
    out[key + "force_after_n"] = p.events[k].force_after_n;
  }
  // Cells in series before any fold: compliances add.
  double compliance_mm_per_n = 0;
  for (std::size_t i = 0; i < hinges.size(); ++i)
    compliance_mm_per_n += 1 / printed_.prefoldStiffnessNPerMm(i);
  out["stiffness_n_per_mm"] = 1 / compliance_mm_per_n;
  double folded = 0;
  for (const auto& c : memory_.cells) folded += c.folded ? 1 : 0;
  out["folded_count"] = folded;
  return out;
}

}  // namespace metabench::sim
