// A metamaterial mechanism on a cell grid: cell types, anchors, handle path, tracked vertices, stiffness.
#pragma once

#include <compare>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace metabench::sim::mechanism {

enum class CellType : char { kVoid = '.', kRigid = 'R', kShear = 'S' };

// A grid vertex: column i (x = i), row j (y = j), origin at the bottom-left corner, y up, cell size 1.
struct GridVertex {
  int i = 0;
  int j = 0;
  auto operator<=>(const GridVertex&) const = default;
};

// Thrown for every invalid mechanism description; the message names the source and the problem.
class MechanismError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// A validated mechanism. Cell (i, j) is column i from the left, row j from the bottom.
// Invariants (established by the parsers and makeGrid): cols, rows >= 1; every anchor, the handle and every
// tracked vertex is a corner of a non-void cell; at least one anchor; stiffness >= 0 and finite.
struct MechanismSpec {
  std::string name;
  int cols = 0;
  int rows = 0;
  std::vector<CellType> cells;  // index j * cols + i
  std::vector<double>
      stiffness;  // per cell, same index; hinge stiffness k_i of the energy k_i (alpha_i - pi/2)^2
  std::vector<GridVertex> anchors;
  GridVertex handle;
  std::vector<Eigen::Vector2d> path;  // handle targets in cell units
  std::vector<GridVertex> track;      // vertices reported per frame (default: all vertices)
  // Plates printed on top of a rigid cell, moving with it, that can hide markers of other vertices from a
  // camera (they do not take part in the mechanics).
  struct Cover {
    GridVertex cell;                       // (i, j) of a rigid cell
    std::vector<Eigen::Vector2d> polygon;  // file frame, cell units, at rest; simple, >= 3 points
  };
  std::vector<Cover> covers;

  CellType cell(int i, int j) const { return cells[static_cast<size_t>(j * cols + i)]; }
  bool inGrid(int i, int j) const { return i >= 0 && j >= 0 && i < cols && j < rows; }
  bool solid(int i, int j) const { return inGrid(i, j) && cell(i, j) != CellType::kVoid; }
  // True if the vertex is a corner of at least one non-void cell.
  bool hasVertex(GridVertex v) const;
  // All existing vertices, ordered by (i, j).
  std::vector<GridVertex> vertices() const;
};

// Builds a spec from rows listed top to bottom (letters R, S, .), uniform stiffness 1, no anchors, handle at
// (0, 0), empty path. Throws MechanismError for ragged rows or unknown letters. Mainly for enumeration and
// tests.
MechanismSpec makeGrid(const std::vector<std::string>& rows_top_to_bottom);

// Parses the JSON mechanism format (see sim/mechanism/README.md). `source` names the text in errors.
// Throws MechanismError naming the problem (ragged rows, unknown letters, anchors/handle/track off the grid,
// no anchors, malformed path, unknown keys, bad stiffness).
MechanismSpec parseMechanism(const std::string& json_text, const std::string& source = "mechanism");
// Reads and parses a file; throws MechanismError (also when the file cannot be read).
MechanismSpec loadMechanism(const std::filesystem::path& file);

// "i,j" key used in outputs.
std::string vertexKey(GridVertex v);

}  // namespace metabench::sim::mechanism
