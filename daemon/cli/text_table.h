// Plain-text tables for the CLI: columns sized to their contents within a line width, one column taking the
// room the others leave, values too long for their column cut with "…", widths counted in characters.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace metabench::cli {

struct TextColumn {
  std::string header;         // with the column's unit where it has one: "created (UTC)"
  bool right = false;         // right-aligned (numbers)
  std::size_t max_width = 0;  // cells wider than this are cut (0: as wide as the widest cell)
  bool flexible = false;      // takes what the other columns leave of the line width (at most one)
};

// Columns separated by one space; every line at most `line_width` characters as long as the fixed columns
// fit (their headers, or their max_width, are what they take at the least). Not thread-safe to share.
class TextTable {
 public:
  // Throws std::invalid_argument for no columns or more than one flexible column.
  explicit TextTable(std::vector<TextColumn> columns, std::size_t line_width = 100);
  // Throws std::invalid_argument for a row with another number of cells than columns.
  void addRow(std::vector<std::string> cells);
  // A line of text under the last row, indented past the first column and cut to the line width.
  void addNote(const std::string& text);
  // The header line and the rows, each ending in "\n", trailing spaces trimmed.
  std::string str() const;
  // Each column's width in characters for the rows added so far (cells wider are cut).
  std::vector<std::size_t> widths() const;

 private:
  struct Line {
    std::vector<std::string> cells;  // empty for a note
    std::string note;
  };
  std::vector<TextColumn> columns_;
  std::size_t line_width_;
  std::vector<Line> lines_;
};

// Characters in a UTF-8 string (code points: every character the CLI prints is one column wide).
std::size_t displayWidth(const std::string& utf8);
// `utf8` cut to at most `width` characters, its last one "…" where it was cut.
std::string cutToWidth(const std::string& utf8, std::size_t width);

}  // namespace metabench::cli
