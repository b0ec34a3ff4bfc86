// A checked view of one table of a TOML config: typed, range-checked reads, and unknown keys as errors.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "config/error.h"

namespace metabench::config {

class Section;

// One value of a config file with the line it came from.
struct Value {
  using Array = std::vector<Value>;
  std::variant<bool, std::int64_t, double, std::string, Array, std::shared_ptr<Section>> data;
  int line = 0;
};

// A table of a config file. Every read records the key as used; finish() then rejects every key that no
// reader asked for, so a misspelt option is an error naming file, line and key (as Klipper does).
// Not thread-safe: parse on one thread, then hand typed structs around.
class Section {
 public:
  Section(std::string file, std::string path, int line);

  // Parses TOML text. Throws ConfigError with the parser's line on a syntax error.
  static std::shared_ptr<Section> parse(std::string_view text, const std::string& file);
  // Reads and parses a file. Throws ConfigError if it cannot be read or parsed.
  static std::shared_ptr<Section> load(const std::string& path);

  const std::string& file() const { return file_; }
  const std::string& path() const { return path_; }  // dotted, e.g. "devices.gauge"; "" for the root
  int line() const { return line_; }

  bool has(std::string_view key) const;
  std::vector<std::string> keys() const;

  // Typed reads. `min`/`max` are inclusive; a value outside them, or of the wrong type, throws ConfigError.
  double number(std::string_view key, double fallback, double min, double max);
  double requireNumber(std::string_view key, double min, double max);
  std::int64_t integer(std::string_view key, std::int64_t fallback, std::int64_t min, std::int64_t max);
  bool boolean(std::string_view key, bool fallback);
  std::string string(std::string_view key, std::string fallback);
  std::string requireString(std::string_view key);
  // A string that must be one of `allowed`.
  std::string choice(std::string_view key, std::string fallback, const std::vector<std::string>& allowed);
  // An array of finite numbers (integers count); nan and inf are errors.
  std::vector<double> numbers(std::string_view key, std::vector<double> fallback);
  // A nested table; nullptr when absent. Throws if the key holds a non-table.
  std::shared_ptr<Section> section(std::string_view key);
  std::shared_ptr<Section> requireSection(std::string_view key);
  // Marks a key as read without reading it (for keys a later stage consumes).
  void markUsed(std::string_view key);

  // Throws ConfigError for the first key no reader asked for, here or in any nested table read through
  // section().
  void finish() const;

  // Builds an error about `key` of this table, with the key's line when it exists.
  ConfigError error(std::string_view key, const std::string& message) const;

  // Used by the parser.
  void set(std::string key, Value value);
  const Value* find(std::string_view key) const;

 private:
  const Value& require(std::string_view key);
  std::string qualified(std::string_view key) const;

  std::string file_;
  std::string path_;
  int line_;
  std::map<std::string, Value, std::less<>> values_;
  mutable std::map<std::string, bool, std::less<>> used_;
};

}  // namespace metabench::config
