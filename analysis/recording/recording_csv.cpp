// Reading force–displacement recordings exported by other instruments: text checks, records and cells,
// header and units, numbers, rows.
#include "analysis/recording/recording_csv.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <optional>

namespace metabench::analysis {

namespace {

// Exact by definition: 1 lb = 0.45359237 kg and standard gravity 9.80665 m/s² (so 1 lbf = 4.4482216152605 N,
// 1 kgf = 9.80665 N, 1 gf = 0.00980665 N), and 1 in = 25.4 mm (the international yard and pound, 1959).
constexpr double kLbfN = 4.4482216152605;
constexpr double kKgfN = 9.80665;
constexpr double kGfN = 0.00980665;
constexpr double kInchMm = 25.4;

struct Unit {
  std::string_view name;
  double factor;  // to N, mm or s
};

struct Quantity {
  std::string_view what;         // "force", in messages
  std::string_view key;          // the mapping key, also the standard column name: "force_n"
  std::string_view target_unit;  // "N"
  std::vector<Unit> units;
  std::vector<std::string_view> words;  // the names it is recognised by (lower case)
};

enum Which { kForce = 0, kPosition = 1, kTime = 2 };

const std::array<Quantity, 3>& quantities() {
  static const std::array<Quantity, 3> q = {{
      {"force",
       "force_n",
       "N",
       {{"N", 1}, {"kN", 1e3}, {"mN", 1e-3}, {"lbf", kLbfN}, {"gf", kGfN}, {"kgf", kKgfN}},
       {"force", "load"}},
      {"position",
       "position_mm",
       "mm",
       {{"mm", 1}, {"in", kInchMm}, {"cm", 10}, {"m", 1e3}},
       {"position", "displacement", "travel", "extension", "deflection"}},
      {"time", "t_s", "s", {{"s", 1}, {"ms", 1e-3}, {"min", 60}}, {"time", "t"}},
  }};
  return q;
}

const std::string& mapped(const RecordingColumns& map, int which) {
  return which == kForce ? map.force_n : which == kPosition ? map.position_mm : map.t_s;
}

std::string_view trim(std::string_view s) {
  auto b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return {};
  auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool equalNoCase(std::string_view a, std::string_view b) {
  return lower(a) == lower(b);
}

// The factor of `unit` (case-insensitive) to the quantity's target unit, or nullopt.
std::optional<double> unitFactor(const Quantity& q, std::string_view unit) {
  for (const auto& u : q.units) {
    if (equalNoCase(u.name, unit)) return u.factor;
  }
  return std::nullopt;
}

std::string knownUnits(const Quantity& q) {
  std::string out;
  for (const auto& u : q.units) out += (out.empty() ? "" : ", ") + std::string(u.name);
  return out;
}

// A cell as it appears in a message: at most 40 characters.
std::string shown(std::string_view cell) {
  cell = trim(cell);
  if (cell.size() <= 40) return std::string(cell);
  return std::string(cell.substr(0, 37)) + "...";
}

std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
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

// Collects problems, keeps the first kMaxRecordingProblems, and throws them as one RecordingError.
class Problems {
 public:
  explicit Problems(const std::string& file) : file_(file) {}
  void add(std::string message) {
    ++count_;
    if (messages_.size() < kMaxRecordingProblems) messages_.push_back(std::move(message));
  }
  bool empty() const { return count_ == 0; }
  [[noreturn]] void raise() const { throw RecordingError(file_, messages_, count_); }

 private:
  const std::string& file_;
  std::vector<std::string> messages_;
  std::size_t count_ = 0;
};

// One record: a line, or several when a quoted cell holds line breaks.
struct RawRecord {
  std::string_view text;  // without its line end
  int line = 0;           // where it starts
};

// Splits text into records. A '"' opens a quoted cell only at the start of a cell (after spaces): at the
// start of the record or after one of the separators in `seps`; elsewhere it is an ordinary character.
class RecordReader {
 public:
  explicit RecordReader(std::string_view text) : text_(text) {}

  // The next record; false at the end. `unclosed` is set when a quoted cell runs to the end of the text.
  bool next(std::string_view seps, RawRecord& r, bool& unclosed) {
    unclosed = false;
    if (pos_ >= text_.size()) return false;
    r.line = line_;
    std::size_t start = pos_;
    bool quoted = false, cell_start = true;
    while (pos_ < text_.size()) {
      char c = text_[pos_];
      if (quoted) {
        if (c == '"') {
          if (pos_ + 1 < text_.size() && text_[pos_ + 1] == '"') {
            ++pos_;
          } else {
            quoted = false;
          }
        } else if (c == '\n') {
          ++line_;
        }
      } else if (c == '\n') {
        break;
      } else if (cell_start && c == '"') {
        quoted = true;
        cell_start = false;
      } else if (seps.find(c) != std::string_view::npos) {
        cell_start = true;
      } else if (c != ' ') {
        cell_start = false;
      }
      ++pos_;
    }
    unclosed = quoted;
    std::string_view text = text_.substr(start, pos_ - start);
    if (!text.empty() && text.back() == '\r') text.remove_suffix(1);
    r.text = text;
    if (pos_ < text_.size()) {
      ++pos_;  // the '\n'
      ++line_;
    }
    return true;
  }

  struct Mark {
    std::size_t pos;
    int line;
  };
  Mark mark() const { return {pos_, line_}; }
  void reset(Mark m) { pos_ = m.pos, line_ = m.line; }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  int line_ = 1;
};

// The cells of a record (RFC 4180: "" inside a quoted cell is a quote; text after a closing quote is kept).
// Reuses `cells`' storage.
void splitCells(std::string_view text, char sep, std::vector<std::string>& cells) {
  std::size_t n = 0;
  auto cell = [&]() -> std::string& {
    if (n == cells.size()) cells.emplace_back();
    return cells[n];
  };
  cell().clear();
  bool quoted = false, cell_start = true;
  for (std::size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (quoted) {
      if (c == '"') {
        if (i + 1 < text.size() && text[i + 1] == '"') {
          cell() += '"';
          ++i;
        } else {
          quoted = false;
        }
      } else if (c != '\r') {
        cell() += c;
      }
    } else if (c == sep) {
      ++n;
      cell().clear();
      cell_start = true;
    } else if (cell_start && c == '"') {
      cell().clear();  // spaces before the quote
      quoted = true;
      cell_start = false;
    } else {
      if (c != ' ') cell_start = false;
      cell() += c;
    }
  }
  cells.resize(n + 1);
}

// How many times `sep` separates cells in `text` (outside quoted cells).
std::size_t separatorCount(std::string_view text, char sep) {
  std::size_t count = 0;
  bool quoted = false, cell_start = true;
  for (std::size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (quoted) {
      if (c == '"') {
        if (i + 1 < text.size() && text[i + 1] == '"')
          ++i;
        else
          quoted = false;
      }
    } else if (c == sep) {
      ++count;
      cell_start = true;
    } else if (cell_start && c == '"') {
      quoted = true;
      cell_start = false;
    } else if (c != ' ') {
      cell_start = false;
    }
  }
  return count;
}

// Tab if the line has one, else ';' if it has one, else ',': the rarer separator wins, so that a
// semicolon file's decimal commas and a name such as "Force, N" do not split it.
char detectSeparator(std::string_view text) {
  if (separatorCount(text, '\t') > 0) return '\t';
  if (separatorCount(text, ';') > 0) return ';';
  return ',';
}

bool blankCells(const std::vector<std::string>& cells) {
  return std::all_of(cells.begin(), cells.end(), [](const std::string& c) { return trim(c).empty(); });
}

bool isComment(std::string_view text) {
  auto b = text.find_first_not_of(" \t");
  return b != std::string_view::npos && text[b] == '#';
}

// Parses a number; with ';' or tab separators a single decimal comma stands for the point. Infinite and NaN
// values are not numbers.
bool parseNumber(std::string_view s, char sep, double& out, bool& decimal_comma) {
  s = trim(s);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  char buf[64];
  if (sep != ',' && s.find(',') != std::string_view::npos) {
    if (s.size() >= sizeof buf || s.find('.') != std::string_view::npos ||
        std::count(s.begin(), s.end(), ',') != 1)
      return false;
    std::copy(s.begin(), s.end(), buf);
    *std::find(buf, buf + s.size(), ',') = '.';
    s = std::string_view(buf, s.size());
    decimal_comma = true;
  }
  auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && end == s.data() + s.size() && std::isfinite(out);
}

// A header cell taken apart: "Load (N)" -> base "load", unit "N"; "force_kn" -> base "force", suffix "kn".
struct ColumnName {
  std::string base;         // lower case, '_' read as a space
  std::string unit;         // from "(...)" or "[...]" at the end, as written
  bool bracketed = false;   // `unit` was given in brackets
  std::string suffix;       // the part after the last '_' (a unit only if it is one of the quantity's)
  std::string suffix_base;  // base without the suffix
};

std::string normalisedBase(std::string_view s) {
  std::string out;
  for (char c : lower(trim(s))) {
    if (c == '_') c = ' ';
    if (c == ' ' && (out.empty() || out.back() == ' ')) continue;
    out += c;
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

ColumnName splitName(std::string_view name) {
  name = trim(name);
  ColumnName out;
  if (!name.empty() && (name.back() == ')' || name.back() == ']')) {
    auto open = name.rfind(name.back() == ')' ? '(' : '[');
    if (open != std::string_view::npos) {
      out.unit = std::string(trim(name.substr(open + 1, name.size() - open - 2)));
      out.bracketed = true;
      name = trim(name.substr(0, open));
    }
  }
  out.base = normalisedBase(name);
  if (!out.bracketed) {
    auto at = name.rfind('_');
    if (at != std::string_view::npos && at + 1 < name.size() && at > 0) {
      out.suffix = std::string(name.substr(at + 1));
      out.suffix_base = normalisedBase(name.substr(0, at));
    }
  }
  return out;
}

// The last word of a normalised base.
std::string_view lastWord(std::string_view base) {
  auto at = base.rfind(' ');
  return at == std::string_view::npos ? base : base.substr(at + 1);
}

// One header column: its text, and the unit from the units row below it ("" without).
struct HeaderColumn {
  std::string text;
  std::string unit_row;
};

// The column chosen for one quantity, or why there is none.
struct Choice {
  int index = -1;
  std::string unit;  // as written; "" = the target unit
  double factor = 1;
  std::string problem;  // set when the column (or the choice) is wrong; index may still be set
};

// The unit a column gives `q`: from brackets, a unit suffix, or the units row. `has` is false without one.
struct GivenUnit {
  bool has = false;
  std::string unit;
  std::string base;  // the name without the unit
};

GivenUnit givenUnit(const Quantity& q, const HeaderColumn& col) {
  ColumnName n = splitName(col.text);
  if (n.bracketed) return {true, n.unit, n.base};
  if (!n.suffix.empty() && unitFactor(q, n.suffix)) return {true, n.suffix, n.suffix_base};
  if (!col.unit_row.empty()) return {true, col.unit_row, n.base};
  return {false, "", n.base};
}

void setUnit(const Quantity& q, const HeaderColumn& col, const GivenUnit& u, Choice& c) {
  c.unit = u.unit;
  if (!u.has) return;
  if (auto f = unitFactor(q, u.unit)) {
    c.factor = *f;
  } else {
    c.problem = "column '" + col.text + "': unknown " + std::string(q.what) + " unit '" + u.unit +
                "' (known: " + knownUnits(q) + ")";
  }
}

std::string columnList(const std::vector<HeaderColumn>& cols) {
  std::string out;
  std::size_t listed = 0;
  for (const auto& c : cols) {
    if (c.text.empty()) continue;
    if (listed++ == 20) {
      out += ", ...";
      break;
    }
    out += (out.empty() ? "'" : ", '") + c.text + "'";
  }
  return out.empty() ? "none" : out;
}

std::string mapHint(const Quantity& q) {
  return "map one with --map " + std::string(q.key) +
         "=\"...\" (a mapped column without a unit in its name is read in " + std::string(q.target_unit) +
         ")";
}

// Chooses the column of quantity `which`: the mapped header text, or the recognised name. Of several
// recognised columns the standard name (force_n) wins, then a name that is only the word ("Time (s)" over
// "Cycle time (s)"); several left is a problem. `taken` marks mapped columns (not recognised).
Choice choose(int which, const std::vector<HeaderColumn>& cols, const std::string& map,
              const std::vector<char>& taken) {
  const Quantity& q = quantities()[which];
  Choice c;
  if (!map.empty()) {
    std::string want(trim(map));
    for (std::size_t i = 0; i < cols.size(); ++i) {
      if (cols[i].text != want) continue;
      if (c.index >= 0) {
        c.problem =
            "column '" + want + "' (mapped to " + std::string(q.key) + ") appears twice in the header";
        return c;
      }
      c.index = static_cast<int>(i);
    }
    if (c.index < 0) {
      c.problem = "no column '" + want + "' (mapped to " + std::string(q.key) + "): found columns " +
                  columnList(cols);
      return c;
    }
    setUnit(q, cols[c.index], givenUnit(q, cols[c.index]), c);
    return c;
  }
  int best_tier = 3;
  std::vector<int> best;
  for (std::size_t i = 0; i < cols.size(); ++i) {
    if (taken[i] || cols[i].text.empty()) continue;
    GivenUnit u = givenUnit(q, cols[i]);
    if (!u.has) continue;
    std::string_view word = lastWord(u.base);
    if (std::find(q.words.begin(), q.words.end(), word) == q.words.end()) continue;
    int tier = lower(trim(cols[i].text)) == q.key ? 0 : u.base == word ? 1 : 2;
    if (tier < best_tier) best_tier = tier, best.clear();
    if (tier == best_tier) best.push_back(static_cast<int>(i));
  }
  if (best.empty()) {
    c.problem = "no " + std::string(q.what) + " column: found columns " + columnList(cols);
    return c;
  }
  c.index = best[0];
  if (best.size() > 1) {
    c.problem = "several " + std::string(q.what) + " columns:";
    for (int i : best) c.problem += (i == best[0] ? " '" : ", '") + cols[i].text + "'";
    c.problem += "; map one with --map " + std::string(q.key) + "=\"...\"";
    return c;
  }
  setUnit(q, cols[c.index], givenUnit(q, cols[c.index]), c);
  return c;
}

struct Header {
  std::vector<HeaderColumn> cols;
  std::array<Choice, 3> choice;
  bool time_mapped = false;
  // Force and position found, and time where it is mapped: this line is the header.
  bool qualifies() const {
    return choice[kForce].index >= 0 && choice[kPosition].index >= 0 &&
           (!time_mapped || choice[kTime].index >= 0);
  }
  int found() const {
    return (choice[kForce].index >= 0) + (choice[kPosition].index >= 0) + (choice[kTime].index >= 0);
  }
  // A chosen column takes its unit from the units row.
  bool usesUnitsRow() const {
    return std::any_of(choice.begin(), choice.end(),
                       [&](const Choice& c) { return c.index >= 0 && !cols[c.index].unit_row.empty(); });
  }
};

Header evaluate(std::vector<HeaderColumn> cols, const RecordingOptions& options) {
  Header h;
  h.cols = std::move(cols);
  h.time_mapped = !options.map.t_s.empty();
  // A column mapped to one quantity is not recognised as another.
  std::vector<char> taken(h.cols.size(), 0);
  for (int w = 0; w < 3; ++w) {
    std::string_view m = trim(mapped(options.map, w));
    for (std::size_t i = 0; i < h.cols.size(); ++i) {
      if (!m.empty() && h.cols[i].text == m) taken[i] = 1;
    }
  }
  for (int w = 0; w < 3; ++w) h.choice[w] = choose(w, h.cols, mapped(options.map, w), taken);
  return h;
}

// A units-row cell: a unit in brackets ("(mm)", "[daN]": short, one word) or a known unit on its own ("N").
bool unitCell(std::string_view cell, std::string& unit) {
  cell = trim(cell);
  bool bracketed = cell.size() >= 2 && ((cell.front() == '(' && cell.back() == ')') ||
                                        (cell.front() == '[' && cell.back() == ']'));
  if (bracketed) {
    cell = trim(cell.substr(1, cell.size() - 2));
    if (cell.empty() || cell.size() > 8 || cell.find_first_of(" \t,;\"()[]") != std::string_view::npos)
      return false;
  } else if (std::none_of(quantities().begin(), quantities().end(),
                          [&](const Quantity& q) { return unitFactor(q, cell).has_value(); })) {
    return false;
  }
  unit = std::string(cell);
  return true;
}

// The units of a units row, one per cell ("" for an empty cell), or nullopt when `cells` is not one.
std::optional<std::vector<std::string>> unitsRow(const std::vector<std::string>& cells) {
  std::vector<std::string> units(cells.size());
  bool any = false;
  for (std::size_t i = 0; i < cells.size(); ++i) {
    if (trim(cells[i]).empty()) continue;
    if (!unitCell(cells[i], units[i])) return std::nullopt;
    any = true;
  }
  if (!any) return std::nullopt;
  return units;
}

std::string at(const std::string& file, int line) {
  return file + ":" + std::to_string(line) + ": ";
}

std::string joined(const std::string& file, const std::vector<std::string>& problems, std::size_t count) {
  if (count == 1 && !problems.empty()) return problems[0];
  std::string text = std::to_string(count) + " problems in " + file + ":";
  for (const auto& p : problems) text += "\n" + p;
  if (count > problems.size()) text += "\n... and " + std::to_string(count - problems.size()) + " more";
  return text;
}

}  // namespace

RecordingError::RecordingError(const std::string& file, std::vector<std::string> problems, std::size_t count)
    : std::runtime_error(joined(file, problems, count)), problems_(std::move(problems)), count_(count) {}

Recording parseRecordingCsv(std::string_view text, const std::string& file, const RecordingOptions& options) {
  if (!(options.rate_hz >= 0) || !std::isfinite(options.rate_hz)) {
    throw RecordingError(file, {"sample rate " + number(options.rate_hz) + " Hz: must be > 0 (0: none)"}, 1);
  }
  Problems problems(file);
  auto fail = [&](std::string message) {
    problems.add(std::move(message));
    problems.raise();
  };

  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);  // a byte-order mark (Excel writes one)
  if (text.substr(0, 2) == "\xFF\xFE" || text.substr(0, 2) == "\xFE\xFF")
    fail(file + ": the text is UTF-16; save the file as UTF-8");
  if (auto bad = invalidUtf8(text); bad != std::string_view::npos) {
    std::string_view before = text.substr(0, bad);
    auto line = 1 + std::count(before.begin(), before.end(), '\n');
    auto line_start = before.rfind('\n');
    auto column = bad - (line_start == std::string_view::npos ? 0 : line_start + 1) + 1;
    char byte[8];
    std::snprintf(byte, sizeof byte, "0x%02X", static_cast<unsigned char>(text[bad]));
    fail(at(file, static_cast<int>(line)) + "not UTF-8 (byte " + byte + " at character " +
         std::to_string(column) + "); save the file as UTF-8");
  }
  if (text.find_first_not_of(" \t\r\n") == std::string_view::npos) fail(file + ": empty file");

  Recording rec;
  RecordReader reader(text);
  RawRecord raw;
  bool unclosed = false;
  auto unclosedProblem = [&](int line) {
    fail(at(file, line) + "a quoted cell is not closed before the end of the file");
  };

  // The header: the first line (not blank, not a comment) in which a force and a position column are found
  // (and the time column, if it is mapped). Lines before it are metadata.
  std::vector<std::string> cells, next_cells;
  std::optional<Header> header;
  std::optional<Header> closest;  // for the message when there is no header
  int closest_line = 0;
  std::size_t closest_cells = 0;
  while (!header) {
    if (!reader.next(",;\t", raw, unclosed)) break;
    if (unclosed) unclosedProblem(raw.line);
    if (trim(raw.text).empty()) continue;
    if (isComment(raw.text)) {
      ++rec.comment_lines;
      continue;
    }
    char sep = detectSeparator(raw.text);
    splitCells(raw.text, sep, cells);
    std::vector<HeaderColumn> cols(cells.size());
    for (std::size_t i = 0; i < cells.size(); ++i) cols[i].text = std::string(trim(cells[i]));

    // A units row right below: its units fill in the names that have none.
    auto mark = reader.mark();
    RawRecord below;
    bool below_unclosed = false;
    std::optional<Header> with_units;
    if (reader.next(std::string_view(&sep, 1), below, below_unclosed) && !below_unclosed) {
      splitCells(below.text, sep, next_cells);
      if (auto units = unitsRow(next_cells)) {
        std::vector<HeaderColumn> combined = cols;
        for (std::size_t i = 0; i < combined.size() && i < units->size(); ++i) {
          if (!splitName(combined[i].text).bracketed) combined[i].unit_row = (*units)[i];
        }
        Header h = evaluate(std::move(combined), options);
        if (h.qualifies() && h.usesUnitsRow()) with_units = std::move(h);
      }
    }
    if (with_units) {
      header = std::move(with_units);
      rec.units_row = true;
    } else {
      reader.reset(mark);
      Header h = evaluate(std::move(cols), options);
      if (h.qualifies()) {
        header = std::move(h);
      } else {
        if (!closest || h.found() > closest->found() ||
            (h.found() == closest->found() && cells.size() > closest_cells)) {
          closest = h, closest_line = raw.line, closest_cells = cells.size();
        }
        rec.metadata.emplace_back(raw.text);
        continue;
      }
    }
    rec.header_line = raw.line;
    rec.separator = sep;
  }

  if (!header) {
    if (!closest) fail(file + ": no header line (only comments)");
    // The line that came closest names the columns there are.
    std::string where = at(file, closest_line);
    for (int w : {kForce, kPosition, kTime}) {
      const Choice& c = closest->choice[w];
      if (c.index >= 0 || (w == kTime && !closest->time_mapped)) continue;
      bool unmapped = mapped(options.map, w).empty();
      problems.add(where + c.problem + (unmapped ? "; " + mapHint(quantities()[w]) : ""));
    }
    problems.raise();
  }

  // Header problems: units, ambiguous or doubled columns, time.
  std::string where = at(file, rec.header_line);
  for (int w = 0; w < 3; ++w) {
    const Choice& c = header->choice[w];
    if (w == kTime && c.index < 0) {
      if (options.rate_hz <= 0)
        problems.add(where + c.problem + "; map one with --map t_s=\"...\" or give the sample rate");
      continue;
    }
    if (!c.problem.empty()) problems.add(where + c.problem);
  }
  const Choice& tc = header->choice[kTime];
  if (tc.index >= 0 && options.rate_hz > 0)
    problems.add(where + "the file has a time column '" + header->cols[tc.index].text +
                 "' and a sample rate was given: use one (drop the rate, or the file's time column)");
  if (!problems.empty()) problems.raise();

  const auto& cols = header->cols;
  std::size_t width = cols.size();
  while (width > 0 && cols[width - 1].text.empty()) --width;  // trailing empty columns
  const std::array<int, 3> index = {header->choice[kForce].index, header->choice[kPosition].index, tc.index};
  const std::array<double, 3> factor = {header->choice[kForce].factor, header->choice[kPosition].factor,
                                        tc.factor};
  rec.force_column = cols[index[kForce]].text;
  rec.position_column = cols[index[kPosition]].text;
  rec.force_unit = header->choice[kForce].unit;
  rec.position_unit = header->choice[kPosition].unit;
  if (tc.index >= 0) rec.time_column = cols[tc.index].text, rec.time_unit = tc.unit;

  // Data rows: every row checked, problems collected.
  const char sep = rec.separator;
  const std::string_view seps(&rec.separator, 1);
  double prev_t = 0;
  int prev_line = 0;
  while (reader.next(seps, raw, unclosed)) {
    if (unclosed) unclosedProblem(raw.line);
    if (isComment(raw.text)) {
      ++rec.comment_lines;
      continue;
    }
    splitCells(raw.text, sep, cells);
    if (blankCells(cells)) continue;
    if (rec.first_data_line == 0) rec.first_data_line = raw.line;
    auto row_at = [&] { return at(file, raw.line); };  // only for a message
    std::size_t used = cells.size();
    while (used > 0 && trim(cells[used - 1]).empty()) --used;
    if (used > width) {
      std::string hint = sep == ',' && width > 0 ? " (decimal commas need ';' or tab separators)" : "";
      problems.add(row_at() + std::to_string(used) + " cells, the header (line " +
                   std::to_string(rec.header_line) + ") has " + std::to_string(width) + " columns" + hint);
      continue;
    }
    if (cells.size() < width) {
      problems.add(row_at() + std::to_string(cells.size()) + " cells, the header (line " +
                   std::to_string(rec.header_line) + ") has " + std::to_string(width) + " columns");
      continue;
    }
    std::array<double, 3> v = {0, 0, 0};
    bool ok = true;
    for (int w = 0; w < 3; ++w) {
      if (index[w] < 0) continue;
      const std::string& cell = cells[index[w]];
      const std::string& name = cols[index[w]].text;
      if (trim(cell).empty()) {
        problems.add(row_at() + "column '" + name + "': empty cell");
        ok = false;
      } else if (!parseNumber(cell, sep, v[w], rec.decimal_comma)) {
        problems.add(row_at() + "column '" + name + "': '" + shown(cell) + "' is not a number");
        ok = false;
      }
    }
    if (!ok) continue;
    if (index[kTime] >= 0) {
      if (prev_line > 0 && !(v[kTime] > prev_t)) {
        problems.add(row_at() + "column '" + cols[index[kTime]].text + "': time " + number(v[kTime]) +
                     " is not after " + number(prev_t) + " (line " + std::to_string(prev_line) +
                     "); time must increase strictly");
      }
      prev_t = v[kTime], prev_line = raw.line;
      rec.t_s.push_back(v[kTime] * factor[kTime]);
    }
    rec.force_n.push_back((options.invert_force ? -v[kForce] : v[kForce]) * factor[kForce]);
    rec.position_mm.push_back(v[kPosition] * factor[kPosition]);
  }
  if (!problems.empty()) problems.raise();
  if (rec.force_n.empty()) fail(where + "no data rows below the header");

  rec.rows = rec.force_n.size();
  if (index[kTime] < 0) {
    rec.t_s.resize(rec.rows);
    for (std::size_t i = 0; i < rec.rows; ++i) rec.t_s[i] = static_cast<double>(i) / options.rate_hz;
  }
  return rec;
}

}  // namespace metabench::analysis
