// Force–displacement recordings made on other instruments (a force gauge's own export, another tester's CSV):
// a pure parser that checks a whole CSV text and returns its samples in N, mm and s.
//
// The accepted format (which line is the header, separators, decimal commas, quoting, column names and
// units, the units row, time from a sample rate) is described in analysis/recording/README.md.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace metabench::analysis {

// Most problems one RecordingError lists (its count() says how many there were).
inline constexpr std::size_t kMaxRecordingProblems = 20;

// Everything found wrong with a recording. Each problem reads "FILE:LINE: ..." (LINE 1-based, as in a text
// editor; "FILE: ..." for the whole file), naming the column by its header text where one is concerned.
// what() is the one problem, or "N problems in FILE:" followed by up to kMaxRecordingProblems of them, one a
// line.
class RecordingError : public std::runtime_error {
 public:
  RecordingError(const std::string& file, std::vector<std::string> problems, std::size_t count);
  const std::vector<std::string>& problems() const { return problems_; }
  std::size_t count() const { return count_; }

 private:
  std::vector<std::string> problems_;
  std::size_t count_;
};

// Which columns to read, by their header text exactly as written (spaces around it aside, case counts).
// An empty text: recognise the column by its name. The unit of a mapped column comes from its name (or the
// units row); a mapped column without a unit is read in the target's unit (N, mm, s).
struct RecordingColumns {
  std::string force_n;
  std::string position_mm;
  std::string t_s;
};

struct RecordingOptions {
  RecordingColumns map;
  // Samples per second, for a file without a time column: row i (from 0) is at i / rate_hz s. 0: the file
  // must have a time column. A file that has a time column is refused when rate_hz > 0 (one source of time).
  double rate_hz = 0;
  // Negate every force, for exports where compression is negative (metabench counts compression positive).
  bool invert_force = false;
};

struct Recording {
  // One entry per data row, in file order, converted to s, mm and N (force after invert_force).
  std::vector<double> t_s, position_mm, force_n;
  // The header texts of the columns read; time_column is empty when the times come from rate_hz.
  std::string force_column, position_column, time_column;
  // The units as written in the file ("kN", "in", "ms"); empty for a column without a unit (read in N, mm
  // or s) and for times from rate_hz.
  std::string force_unit, position_unit, time_unit;
  char separator = ',';     // ',', ';' or '\t'
  std::size_t rows = 0;     // data rows (= the length of each vector)
  int header_line = 0;      // 1-based, as in a text editor
  bool units_row = false;   // the line after the header held the units
  int first_data_line = 0;  // the line of the first data row
  int comment_lines = 0;    // lines starting with '#', anywhere in the file
  // The non-blank, non-comment lines before the header, as written (an instrument's "Operator: X",
  // "Date,2026-12-01"): for a caller that keeps them as notes.
  std::vector<std::string> metadata;
  bool decimal_comma = false;  // some number was written with a decimal comma
};

// Parses and checks the whole of `text` (a file's content; `file` names it in messages) before returning;
// on any problem throws RecordingError listing them and returns nothing. Also throws RecordingError for a
// rate_hz that is negative or not finite. Pure: no I/O, no state; any thread.
Recording parseRecordingCsv(std::string_view text, const std::string& file,
                            const RecordingOptions& options = {});

}  // namespace metabench::analysis
