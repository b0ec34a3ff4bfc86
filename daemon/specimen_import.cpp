// Checking specimen bodies and imports (CSV text, JSON rows).
#include "daemon/specimen_import.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <unordered_map>

#include "daemon/request_body.h"
#include "sim/cells/cell_type.h"

namespace metabench::daemon {

namespace {

const char* const kTextFields[] = {"label", "type", "model", "material", "printer", "batch", "notes"};

std::string* textField(SpecimenFields& s, std::string_view key) {
  if (key == "label") return &s.label;
  if (key == "type") return &s.type;
  if (key == "model") return &s.model;
  if (key == "material") return &s.material;
  if (key == "printer") return &s.printer;
  if (key == "batch") return &s.batch;
  if (key == "notes") return &s.notes;
  return nullptr;
}

// Cell type, model and parameters through the cell-type registry: resolves `given` (and the list
// parameters) into s.params / s.lists. Throws ApiError 422.
void checkModel(SpecimenFields& s, const sim::ParamValues& given, const sim::ParamLists& lists = {}) {
  if (s.type.empty()) s.type = "bistable_spring";
  const sim::CellType* type = sim::findCellType(s.type);
  if (!type) {
    throw ApiError(422, "unsupported",
                   "cell type '" + s.type + "' is not supported (supported: " + sim::cellTypeNames() + ")");
  }
  if (type->needsDesign() && s.design.empty()) {
    throw ApiError(422, "bad-parameter",
                   "a " + s.type + " specimen needs its design document ('design': the mechanism file)");
  }
  if (!type->needsDesign() && !s.design.empty())
    throw ApiError(422, "bad-parameter", "a " + s.type + " specimen takes no design document");
  try {
    sim::CellSpec spec{s.type, s.model, s.material, given, lists, s.design, {}};
    spec = type->resolve(std::move(spec));
    s.model = spec.model;
    if (!type->materials().empty()) s.material = spec.material;
    s.params = std::move(spec.params);
    s.lists = std::move(spec.lists);
  } catch (const sim::ParamError& e) {
    throw ApiError(422, "bad-parameter", e.what());
  }
}

// Where the first byte of `text` that is not UTF-8 is, or npos. Overlong forms, surrogates and code points
// above U+10FFFF are not UTF-8.
std::size_t invalidUtf8(std::string_view text) {
  const auto* p = reinterpret_cast<const unsigned char*>(text.data());
  std::size_t n = text.size(), i = 0;
  while (i < n) {
    unsigned c = p[i];
    if (c < 0x80) {
      ++i;
      continue;
    }
    std::size_t len;
    unsigned cp;
    if (c >= 0xC2 && c <= 0xDF) {
      len = 2, cp = c & 0x1F;
    } else if (c >= 0xE0 && c <= 0xEF) {
      len = 3, cp = c & 0x0F;
    } else if (c >= 0xF0 && c <= 0xF4) {
      len = 4, cp = c & 0x07;
    } else {
      return i;
    }
    if (i + len > n) return i;
    for (std::size_t k = 1; k < len; ++k) {
      if ((p[i + k] & 0xC0) != 0x80) return i;
      cp = (cp << 6) | (p[i + k] & 0x3F);
    }
    if ((len == 3 && (cp < 0x800 || (cp >= 0xD800 && cp <= 0xDFFF))) ||
        (len == 4 && (cp < 0x10000 || cp > 0x10FFFF)))
      return i;
    i += len;
  }
  return std::string_view::npos;
}

struct Record {
  int line = 0;  // where it starts
  std::vector<std::string> cells;
};

class CsvReader {
 public:
  CsvReader(std::string_view text, const std::string& file) : text_(text), file_(file) {}

  // The next record; false at the end. Throws ApiError 400 for an unterminated quote.
  bool next(Record& r) {
    r.cells.clear();
    if (pos_ >= text_.size()) return false;
    r.line = line_;
    std::string cell;
    bool quoted = false;
    while (pos_ < text_.size()) {
      char c = text_[pos_++];
      if (quoted) {
        if (c == '"') {
          if (pos_ < text_.size() && text_[pos_] == '"') {
            cell += '"';
            ++pos_;
          } else {
            quoted = false;
          }
        } else {
          if (c == '\n') ++line_;
          cell += c;
        }
      } else if (c == '"') {
        quoted = true;
      } else if (c == ',') {
        r.cells.push_back(std::move(cell));
        cell.clear();
      } else if (c == '\n') {
        ++line_;
        r.cells.push_back(std::move(cell));
        return true;
      } else if (c != '\r') {
        cell += c;
      }
    }
    if (quoted) {
      throw ApiError(
          400, "bad-input",
          file_ + ":" + std::to_string(r.line) + ": a quoted cell is not closed before the end of the file");
    }
    r.cells.push_back(std::move(cell));
    return true;
  }

 private:
  std::string_view text_;
  const std::string& file_;
  std::size_t pos_ = 0;
  int line_ = 1;
};

bool blank(const Record& r) {
  return r.cells.size() == 1 && r.cells[0].find_first_not_of(" \t") == std::string::npos;
}

std::string_view trim(std::string_view s) {
  auto b = s.find_first_not_of(" \t");
  if (b == std::string_view::npos) return {};
  auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

bool parseNumber(std::string_view s, double& out) {
  s = trim(s);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && end == s.data() + s.size() && std::isfinite(out);
}

// "0.6,0.8,0.4" (or separated by semicolons or spaces): at least two numbers, each parsed as parseNumber.
bool parseNumberList(std::string_view s, std::vector<double>& out) {
  out.clear();
  std::size_t start = 0;
  while (start <= s.size()) {
    std::size_t end = s.find_first_of(",; ", start);
    if (end == std::string_view::npos) end = s.size();
    std::string_view item = s.substr(start, end - start);
    if (!trim(item).empty()) {
      double v;
      if (!parseNumber(item, v)) return false;
      out.push_back(v);
    }
    start = end + 1;
  }
  return out.size() >= 2;
}

// Collects problems and throws them as one ApiError.
class Problems {
 public:
  void add(std::string message) {
    ++count_;
    if (messages_.size() < kMaxImportErrors) messages_.push_back(std::move(message));
  }
  bool empty() const { return count_ == 0; }
  [[noreturn]] void raise() const {
    std::string text;
    if (count_ == 1) {
      text = messages_[0] + "; nothing was imported";
    } else {
      text = std::to_string(count_) + " problems, nothing was imported:";
      for (const auto& m : messages_) text += "\n" + m;
      if (count_ > messages_.size())
        text += "\n... and " + std::to_string(count_ - messages_.size()) + " more";
    }
    throw ApiError(422, "bad-input", text);
  }

 private:
  std::vector<std::string> messages_;
  std::size_t count_ = 0;
};

// No label twice; `where(line)` names a row in messages.
template <class Where>
void checkLabels(const std::vector<SpecimenFields>& rows, Problems& problems, Where where) {
  std::unordered_map<std::string, int> seen;
  seen.reserve(rows.size());
  for (const auto& s : rows) {
    if (s.label.empty()) continue;
    auto [it, fresh] = seen.emplace(s.label, s.line);
    if (!fresh) problems.add(where(s.line) + ": label '" + s.label + "' repeats " + where(it->second));
  }
}

}  // namespace

const std::vector<std::string>& specimenKeys() {
  static const std::vector<std::string> keys = {"label", "type",  "model",  "material", "printer",
                                                "batch", "notes", "params", "design"};
  return keys;
}

SpecimenFields checkSpecimen(const nlohmann::json& body) {
  if (!body.is_object()) throw ApiError(400, "bad-request", "expected a JSON object");
  SpecimenFields s;
  sim::ParamValues given;
  sim::ParamLists lists;
  for (const auto& [key, value] : body.items()) {
    if (std::string* field = textField(s, key)) {
      if (!value.is_string()) throw ApiError(400, "bad-request", "'" + key + "' must be a string");
      *field = value.get<std::string>();
    } else if (key == "design") {
      // The design document (a mechanism's JSON file): as its text, or as the JSON object itself.
      if (value.is_string()) {
        s.design = value.get<std::string>();
      } else if (value.is_object()) {
        s.design = value.dump();
      } else {
        throw ApiError(400, "bad-request", "'design' must be the document's text or its JSON object");
      }
    } else if (key == "params") {
      if (!value.is_object()) throw ApiError(400, "bad-request", "'params' must be an object");
      for (const auto& [k, v] : value.items()) {
        if (v.is_boolean()) {
          given[k] = v.get<bool>() ? 1.0 : 0.0;
        } else if (v.is_number()) {
          given[k] = v.get<double>();
        } else if (v.is_array()) {
          auto& list = lists[k];
          for (const auto& item : v) {
            if (!item.is_number())
              throw ApiError(400, "bad-request", "parameter '" + k + "' must be a list of numbers");
            list.push_back(item.get<double>());
          }
        } else {
          throw ApiError(400, "bad-request", "parameter '" + k + "' must be a number or a list of numbers");
        }
      }
    } else {
      std::string known;
      for (const auto& k : specimenKeys()) known += (known.empty() ? "" : ", ") + k;
      throw ApiError(400, "unknown-key", "unknown key '" + key + "' (known: " + known + ")");
    }
  }
  if (s.type.empty()) s.type = "bistable_spring";
  checkModel(s, given, lists);
  return s;
}

std::vector<SpecimenFields> parseSpecimenCsv(std::string_view text, const std::string& file) {
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);  // Excel's byte-order mark
  if (auto bad = invalidUtf8(text); bad != std::string_view::npos) {
    std::string_view before = text.substr(0, bad);
    auto line = 1 + std::count(before.begin(), before.end(), '\n');
    auto line_start = before.rfind('\n');
    auto column = bad - (line_start == std::string_view::npos ? 0 : line_start + 1) + 1;
    char byte[8];
    std::snprintf(byte, sizeof byte, "0x%02X", static_cast<unsigned char>(text[bad]));
    throw ApiError(400, "bad-encoding",
                   file + ":" + std::to_string(line) + ": not UTF-8 (byte " + byte + " at character " +
                       std::to_string(column) + "); save the file as UTF-8 CSV");
  }
  CsvReader reader(text, file);
  Record header;
  do {
    if (!reader.next(header))
      throw ApiError(400, "bad-input", file + ": empty file (expected a header line)");
  } while (blank(header));
  std::string at = file + ":" + std::to_string(header.line) + ": ";
  std::vector<std::string> columns;
  for (auto& h : header.cells) {
    std::string name(trim(h));
    if (name.empty()) throw ApiError(400, "bad-input", at + "empty column name");
    for (const auto& c : columns) {
      if (c == name) throw ApiError(400, "bad-input", at + "column '" + name + "' appears twice");
    }
    columns.push_back(name);
  }
  std::vector<char> text_column(columns.size());
  for (std::size_t i = 0; i < columns.size(); ++i) {
    SpecimenFields probe;
    text_column[i] = textField(probe, columns[i]) != nullptr;
  }

  Problems problems;
  std::vector<SpecimenFields> rows;
  Record r;
  sim::ParamValues given;
  sim::ParamLists lists;
  while (reader.next(r)) {
    if (blank(r)) continue;
    std::string where = file + ":" + std::to_string(r.line) + ": ";
    if (r.cells.size() != columns.size()) {
      problems.add(where + std::to_string(r.cells.size()) + " cells, the header has " +
                   std::to_string(columns.size()));
      continue;
    }
    SpecimenFields s;
    s.line = r.line;
    given.clear();
    lists.clear();
    bool ok = true;
    for (std::size_t i = 0; i < columns.size(); ++i) {
      std::string& cell = r.cells[i];
      if (text_column[i]) {
        std::string_view v = trim(cell);
        if (!v.empty()) *textField(s, columns[i]) = std::string(v);
        continue;
      }
      if (trim(cell).empty()) continue;
      double v;
      if (parseNumber(cell, v)) {
        given[columns[i]] = v;
        continue;
      }
      // A list parameter: numbers separated by commas (in a quoted cell), semicolons or spaces.
      std::vector<double> list;
      if (parseNumberList(cell, list)) {
        lists[columns[i]] = std::move(list);
        continue;
      }
      problems.add(where + "column '" + columns[i] + "': '" + cell + "' is not a number");
      ok = false;
    }
    if (!ok) continue;
    try {
      checkModel(s, given, lists);
    } catch (const ApiError& e) {
      problems.add(where + e.what());
      continue;
    }
    rows.push_back(std::move(s));
  }
  checkLabels(rows, problems, [&](int line) { return file + ":" + std::to_string(line); });
  if (!problems.empty()) problems.raise();
  if (rows.empty()) throw ApiError(400, "bad-input", file + ": no specimen rows below the header");
  return rows;
}

std::vector<SpecimenFields> checkSpecimenRows(const nlohmann::json& body) {
  if (!body.is_object() || !body.contains("specimens") || !body["specimens"].is_array())
    throw ApiError(400, "bad-request", "expected {\"specimens\": [{...}, ...]}");
  for (const auto& [key, value] : body.items()) {
    if (key != "specimens")
      throw ApiError(400, "unknown-key", "unknown key '" + key + "' (known: specimens)");
  }
  Problems problems;
  std::vector<SpecimenFields> rows;
  const auto& list = body["specimens"];
  for (std::size_t i = 0; i < list.size(); ++i) {
    try {
      rows.push_back(checkSpecimen(list[i]));
      rows.back().line = static_cast<int>(i);
    } catch (const ApiError& e) {
      problems.add("specimens[" + std::to_string(i) + "]: " + e.what());
    }
  }
  checkLabels(rows, problems, [](int i) { return "specimens[" + std::to_string(i) + "]"; });
  if (!problems.empty()) problems.raise();
  if (rows.empty()) throw ApiError(400, "bad-input", "'specimens' is empty");
  return rows;
}

}  // namespace metabench::daemon
