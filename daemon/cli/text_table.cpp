// Plain-text tables for the CLI (text_table.h).
#include "daemon/cli/text_table.h"

#include <algorithm>
#include <stdexcept>

namespace metabench::cli {

std::size_t displayWidth(const std::string& utf8) {
  std::size_t n = 0;
  for (unsigned char c : utf8)
    if ((c & 0xC0) != 0x80) ++n;  // not a continuation byte
  return n;
}

std::string cutToWidth(const std::string& utf8, std::size_t width) {
  if (displayWidth(utf8) <= width) return utf8;
  if (width == 0) return "";
  // Keep width - 1 characters, then the ellipsis.
  std::size_t kept = 0, at = 0;
  while (at < utf8.size()) {
    if ((static_cast<unsigned char>(utf8[at]) & 0xC0) != 0x80) {
      if (kept == width - 1) break;
      ++kept;
    }
    ++at;
  }
  return utf8.substr(0, at) + "…";
}

TextTable::TextTable(std::vector<TextColumn> columns, std::size_t line_width)
    : columns_(std::move(columns)), line_width_(line_width) {
  if (columns_.empty()) throw std::invalid_argument("a text table needs at least one column");
  if (std::count_if(columns_.begin(), columns_.end(), [](const TextColumn& c) { return c.flexible; }) > 1)
    throw std::invalid_argument("a text table has at most one flexible column");
}

void TextTable::addRow(std::vector<std::string> cells) {
  if (cells.size() != columns_.size())
    throw std::invalid_argument("a row of " + std::to_string(cells.size()) + " cells in a table of " +
                                std::to_string(columns_.size()) + " columns");
  lines_.push_back({std::move(cells), {}});
}

void TextTable::addNote(const std::string& text) {
  lines_.push_back({{}, text});
}

std::vector<std::size_t> TextTable::widths() const {
  const std::size_t n = columns_.size();
  std::vector<std::size_t> width(n);
  for (std::size_t k = 0; k < n; ++k) {
    width[k] = displayWidth(columns_[k].header);
    for (const auto& l : lines_)
      if (!l.cells.empty()) width[k] = std::max(width[k], displayWidth(l.cells[k]));
    if (columns_[k].max_width > 0)
      width[k] = std::min(width[k], std::max(columns_[k].max_width, displayWidth(columns_[k].header)));
  }
  for (std::size_t k = 0; k < n; ++k) {
    if (!columns_[k].flexible) continue;
    std::size_t others = n - 1;  // the separators
    for (std::size_t j = 0; j < n; ++j)
      if (j != k) others += width[j];
    const std::size_t room = line_width_ > others ? line_width_ - others : 0;
    width[k] = std::max(std::min(width[k], room), displayWidth(columns_[k].header));
  }
  return width;
}

std::string TextTable::str() const {
  const std::size_t n = columns_.size();
  const std::vector<std::size_t> width = widths();
  auto row = [&](const std::vector<std::string>& cells) {
    std::string line;
    for (std::size_t k = 0; k < n; ++k) {
      const std::string cell = cutToWidth(cells[k], width[k]);
      const std::string pad(width[k] - displayWidth(cell), ' ');
      if (k > 0) line += ' ';
      line += columns_[k].right ? pad + cell : cell + pad;
    }
    line.erase(line.find_last_not_of(' ') + 1);
    return line + "\n";
  };
  std::vector<std::string> headers;
  for (const auto& c : columns_) headers.push_back(c.header);
  std::string out = row(headers);
  const std::string indent(width[0] + 1, ' ');
  for (const auto& l : lines_) {
    if (!l.cells.empty()) {
      out += row(l.cells);
    } else {
      const std::size_t room = line_width_ > indent.size() ? line_width_ - indent.size() : 1;
      out += indent + cutToWidth(l.note, room) + "\n";
    }
  }
  return out;
}

}  // namespace metabench::cli
