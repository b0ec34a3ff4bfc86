// Parsing and validation of mechanism descriptions (JSON).
#include "sim/mechanism/mechanism.h"

#include <climits>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "sim/mechanism/size_bound.h"

namespace metabench::sim::mechanism {

namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& source, const std::string& what) {
  throw MechanismError(source + ": " + what);
}

GridVertex parseVertex(const json& j, const std::string& source, const std::string& what) {
  if (!j.is_array() || j.size() != 2 || !j[0].is_number_integer() || !j[1].is_number_integer())
    fail(source, what + " must be an [i, j] pair of integers, got " + j.dump());
  for (const json& c : j)  // get<int>() would wrap larger values onto the grid
    if (c.get<double>() < INT_MIN || c.get<double>() > INT_MAX)
      fail(source, what + " " + j.dump() + " is far off the grid");
  return GridVertex{j[0].get<int>(), j[1].get<int>()};
}

void requireOnGrid(const MechanismSpec& spec, GridVertex v, const std::string& source,
                   const std::string& what) {
  if (!spec.hasVertex(v))
    fail(source, what + " [" + std::to_string(v.i) + ", " + std::to_string(v.j) +
                     "] is not a corner of any cell of the " + std::to_string(spec.cols) + " x " +
                     std::to_string(spec.rows) + " grid");
}

}  // namespace

bool MechanismSpec::hasVertex(GridVertex v) const {
  for (int di = -1; di <= 0; ++di)
    for (int dj = -1; dj <= 0; ++dj)
      if (solid(v.i + di, v.j + dj)) return true;
  return false;
}

std::vector<GridVertex> MechanismSpec::vertices() const {
  std::vector<GridVertex> out;
  for (int i = 0; i <= cols; ++i)
    for (int j = 0; j <= rows; ++j)
      if (hasVertex({i, j})) out.push_back({i, j});
  return out;
}

std::string vertexKey(GridVertex v) {
  return std::to_string(v.i) + "," + std::to_string(v.j);
}

MechanismSpec makeGrid(const std::vector<std::string>& rows_top_to_bottom) {
  const std::string source = "grid";
  if (rows_top_to_bottom.empty()) fail(source, "\"cells\" has no rows");
  MechanismSpec spec;
  spec.rows = static_cast<int>(rows_top_to_bottom.size());
  spec.cols = static_cast<int>(rows_top_to_bottom.front().size());
  if (spec.cols == 0) fail(source, "\"cells\" row 1 (top) is empty");
  spec.cells.assign(static_cast<size_t>(spec.cols) * static_cast<size_t>(spec.rows), CellType::kVoid);
  for (int r = 0; r < spec.rows; ++r) {
    const std::string& row = rows_top_to_bottom[static_cast<size_t>(r)];
    if (static_cast<int>(row.size()) != spec.cols)
      fail(source, "ragged \"cells\": row " + std::to_string(r + 1) + " (from the top) has " +
                       std::to_string(row.size()) + " cells, row 1 has " + std::to_string(spec.cols));
    const int j = spec.rows - 1 - r;
    for (int i = 0; i < spec.cols; ++i) {
      const char c = row[static_cast<size_t>(i)];
      CellType t;
      if (c == 'R' || c == 'r')
        t = CellType::kRigid;
      else if (c == 'S' || c == 's')
        t = CellType::kShear;
      else if (c == '.' || c == ' ')
        t = CellType::kVoid;
      else
        fail(source, std::string("unknown cell letter '") + c + "' in row " + std::to_string(r + 1) +
                         " (from the top), column " + std::to_string(i + 1) + "; use R, S or .");
      spec.cells[static_cast<size_t>(j * spec.cols + i)] = t;
    }
  }
  spec.stiffness.assign(spec.cells.size(), 1.0);
  return spec;
}

MechanismSpec parseMechanism(const std::string& json_text, const std::string& source) {
  json doc;
  try {
    doc = json::parse(json_text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for numbers beyond double
    fail(source, std::string("not valid JSON: ") + e.what());
  }
  if (!doc.is_object()) fail(source, "the top level must be a JSON object");
  static const std::set<std::string> kKeys{"name", "description", "cells",     "anchors", "handle",
                                           "path", "track",       "stiffness", "covers"};
  for (const auto& [key, value] : doc.items())
    if (!kKeys.count(key)) fail(source, "unknown key \"" + key + "\"");

  if (!doc.contains("cells") || !doc["cells"].is_array() || doc["cells"].empty())
    fail(source, "\"cells\" must be a non-empty array of row strings (top row first)");
  std::vector<std::string> rows;
  for (const auto& r : doc["cells"]) {
    if (!r.is_string()) fail(source, "\"cells\" rows must be strings, got " + r.dump());
    rows.push_back(r.get<std::string>());
  }
  // Before the grid is allocated (and before cols x rows could overflow).
  if (static_cast<double>(rows.size()) * static_cast<double>(rows.front().size()) > kMaxGridCells)
    fail(source, "too large for the solver: " + std::to_string(rows.front().size()) + " x " +
                     std::to_string(rows.size()) + " = " + std::to_string(rows.front().size() * rows.size()) +
                     " cells, the bound is " + std::to_string(kMaxGridCells) +
                     " (see the size bound in sim/mechanism/README.md)");
  MechanismSpec spec;
  try {
    spec = makeGrid(rows);
  } catch (const MechanismError& e) {
    std::string msg = e.what();
    fail(source, msg.substr(msg.find(": ") + 2));
  }
  bool any_solid = false;
  for (CellType t : spec.cells) any_solid = any_solid || t != CellType::kVoid;
  if (!any_solid) fail(source, "\"cells\" has only void cells");
  if (doc.contains("name") && !doc["name"].is_string()) fail(source, "\"name\" must be a string");
  spec.name = doc.value("name", std::filesystem::path(source).stem().string());

  if (!doc.contains("anchors") || !doc["anchors"].is_array() || doc["anchors"].empty())
    fail(source, "no anchors: \"anchors\" must list at least one [i, j] vertex");
  std::set<GridVertex> seen;
  for (const auto& a : doc["anchors"]) {
    GridVertex v = parseVertex(a, source, "anchor");
    requireOnGrid(spec, v, source, "anchor");
    if (seen.insert(v).second) spec.anchors.push_back(v);
  }

  if (!doc.contains("handle")) fail(source, "missing \"handle\" ([i, j] vertex)");
  spec.handle = parseVertex(doc["handle"], source, "\"handle\"");
  requireOnGrid(spec, spec.handle, source, "handle");

  if (!doc.contains("path") || !doc["path"].is_array() || doc["path"].empty())
    fail(source, "\"path\" must be a non-empty array of [x, y] points");
  if (doc["path"].size() > static_cast<size_t>(kMaxPathFrames))
    fail(source, "too large for the solver: " + std::to_string(doc["path"].size()) +
                     " path samples, the bound is " + std::to_string(kMaxPathFrames));
  for (size_t k = 0; k < doc["path"].size(); ++k) {
    const json& p = doc["path"][k];
    if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number())
      fail(source, "\"path\" point " + std::to_string(k) + " must be [x, y] numbers, got " + p.dump());
    Eigen::Vector2d q(p[0].get<double>(), p[1].get<double>());
    if (!q.allFinite() || q.cwiseAbs().maxCoeff() > kMaxPathCoordinate)
      fail(source, "\"path\" point " + std::to_string(k) + " " + p.dump() + " is not within +-" +
                       std::to_string(static_cast<int>(kMaxPathCoordinate)) + " cell lengths");
    spec.path.push_back(q);
  }

  if (doc.contains("track")) {
    if (!doc["track"].is_array()) fail(source, "\"track\" must be an array of [i, j] vertices");
    for (const auto& t : doc["track"]) {
      GridVertex v = parseVertex(t, source, "tracked vertex");
      requireOnGrid(spec, v, source, "tracked vertex");
      spec.track.push_back(v);
    }
  } else {
    spec.track = spec.vertices();
  }

  if (doc.contains("stiffness")) {
    const json& s = doc["stiffness"];
    if (!s.is_object())
      fail(source, "\"stiffness\" must be an object {\"default\": k, \"cells\": {\"i,j\": k}}");
    for (const auto& [key, value] : s.items())
      if (key != "default" && key != "cells") fail(source, "unknown key \"stiffness." + key + "\"");
    auto check = [&](const json& v, const std::string& what) {
      if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < 0 ||
          v.get<double>() > kMaxStiffness)
        fail(source, what + " must be a number from 0 to 1e6, got " + v.dump());
      return v.get<double>();
    };
    if (s.contains("default"))
      spec.stiffness.assign(spec.cells.size(), check(s["default"], "stiffness.default"));
    if (s.contains("cells")) {
      if (!s["cells"].is_object()) fail(source, "\"stiffness.cells\" must map \"i,j\" cell keys to numbers");
      for (const auto& [key, value] : s["cells"].items()) {
        int i = 0, j = 0;
        char comma = 0;
        std::istringstream in(key);
        if (!(in >> i >> comma >> j) || comma != ',' || !in.eof())
          fail(source, "\"stiffness.cells\" key \"" + key + "\" is not \"i,j\"");
        if (!spec.solid(i, j))
          fail(source, "\"stiffness.cells\" key \"" + key + "\" is not a non-void cell of the grid");
        spec.stiffness[static_cast<size_t>(j * spec.cols + i)] = check(value, "stiffness.cells." + key);
      }
    }
  }
  if (doc.contains("covers")) {
    const json& covers = doc["covers"];
    if (!covers.is_array())
      fail(source, "\"covers\" must be an array of {\"cell\": [i, j], \"polygon\": [[x, y], ...]}");
    for (std::size_t k = 0; k < covers.size(); ++k) {
      const json& c = covers[k];
      const std::string what = "\"covers\" entry " + std::to_string(k);
      if (!c.is_object()) fail(source, what + " must be an object {\"cell\": [i, j], \"polygon\": [...]}");
      for (const auto& [key, value] : c.items())
        if (key != "cell" && key != "polygon") fail(source, what + ": unknown key \"" + key + "\"");
      if (!c.contains("cell") || !c.contains("polygon"))
        fail(source, what + " needs \"cell\" and \"polygon\"");
      MechanismSpec::Cover cover;
      const json& cell = c["cell"];
      if (!cell.is_array() || cell.size() != 2 || !cell[0].is_number_integer() ||
          !cell[1].is_number_integer())
        fail(source, what + ": \"cell\" must be [i, j] integers, got " + cell.dump());
      cover.cell = {cell[0].get<int>(), cell[1].get<int>()};
      if (!spec.inGrid(cover.cell.i, cover.cell.j) ||
          spec.cell(cover.cell.i, cover.cell.j) != CellType::kRigid)
        fail(source,
             what + ": cell " + cell.dump() + " is not a rigid cell of the grid (a cover rides on one)");
      const json& poly = c["polygon"];
      if (!poly.is_array() || poly.size() < 3 || poly.size() > 64)
        fail(source, what + ": \"polygon\" must be 3 to 64 [x, y] points");
      for (const auto& p : poly) {
        if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number())
          fail(source, what + ": polygon point must be [x, y] numbers, got " + p.dump());
        Eigen::Vector2d q(p[0].get<double>(), p[1].get<double>());
        if (!q.allFinite() ||
            (q - Eigen::Vector2d(cover.cell.i + 0.5, cover.cell.j + 0.5)).cwiseAbs().maxCoeff() > 10)
          fail(source, what + ": polygon point " + p.dump() + " is more than 10 cell lengths from its cell");
        cover.polygon.push_back(q);
      }
      spec.covers.push_back(std::move(cover));
    }
  }
  requireWithinSizeBound(spec, source);
  return spec;
}

MechanismSpec loadMechanism(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw MechanismError(file.string() + ": cannot open the file");
  std::ostringstream text;
  text << in.rdbuf();
  return parseMechanism(text.str(), file.string());
}

}  // namespace metabench::sim::mechanism
