// Parsing TOML into checked Sections, and the typed reads with range checks.
#include "config/section.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include <toml++/toml.h>

namespace metabench::config {

namespace {

std::string formatError(const std::string& file, int line, const std::string& key,
                        const std::string& message) {
  std::ostringstream out;
  out << (file.empty() ? "<config>" : file);
  if (line > 0) out << ":" << line;
  out << ": ";
  if (!key.empty()) out << "key '" << key << "': ";
  out << message;
  return out.str();
}

int lineOf(const toml::node& node) {
  return static_cast<int>(node.source().begin.line);
}

Value convert(const toml::node& node, const std::string& file, const std::string& path);

std::shared_ptr<Section> convertTable(const toml::table& table, const std::string& file,
                                      const std::string& path) {
  auto section = std::make_shared<Section>(file, path, lineOf(table));
  for (const auto& [key, node] : table) {
    std::string name(key.str());
    section->set(name, convert(node, file, path.empty() ? name : path + "." + name));
  }
  return section;
}

Value convert(const toml::node& node, const std::string& file, const std::string& path) {
  Value value;
  value.line = lineOf(node);
  if (auto* b = node.as_boolean()) {
    value.data = b->get();
  } else if (auto* i = node.as_integer()) {
    value.data = static_cast<std::int64_t>(i->get());
  } else if (auto* d = node.as_floating_point()) {
    value.data = d->get();
  } else if (auto* s = node.as_string()) {
    value.data = s->get();
  } else if (auto* a = node.as_array()) {
    Value::Array items;
    std::size_t index = 0;
    for (const auto& item : *a) {
      items.push_back(convert(item, file, path + "[" + std::to_string(index++) + "]"));
    }
    value.data = std::move(items);
  } else if (auto* t = node.as_table()) {
    value.data = convertTable(*t, file, path);
  } else {
    throw ConfigError(file, value.line, path, "unsupported value type (dates and times are not used here)");
  }
  return value;
}

const char* typeName(const Value& value) {
  switch (value.data.index()) {
    case 0: return "a boolean";
    case 1: return "an integer";
    case 2: return "a number";
    case 3: return "a string";
    case 4: return "an array";
    default: return "a table";
  }
}

}  // namespace

ConfigError::ConfigError(std::string file, int line, std::string key, std::string message)
    : std::runtime_error(formatError(file, line, key, message)),
      file_(std::move(file)),
      line_(line),
      key_(std::move(key)),
      message_(std::move(message)) {}

Section::Section(std::string file, std::string path, int line)
    : file_(std::move(file)), path_(std::move(path)), line_(line) {}

std::shared_ptr<Section> Section::parse(std::string_view text, const std::string& file) {
  try {
    toml::table table = toml::parse(text, file);
    return convertTable(table, file, "");
  } catch (const toml::parse_error& e) {
    throw ConfigError(file, static_cast<int>(e.source().begin.line), "", std::string(e.description()));
  }
}

std::shared_ptr<Section> Section::load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path, 0, "", "cannot open file");
  std::ostringstream text;
  text << in.rdbuf();
  return parse(text.str(), path);
}

bool Section::has(std::string_view key) const {
  return values_.find(key) != values_.end();
}

std::vector<std::string> Section::keys() const {
  std::vector<std::string> out;
  for (const auto& [k, v] : values_) out.push_back(k);
  return out;
}

void Section::set(std::string key, Value value) {
  used_[key] = false;
  values_[std::move(key)] = std::move(value);
}

const Value* Section::find(std::string_view key) const {
  auto it = values_.find(key);
  if (it == values_.end()) return nullptr;
  used_.find(key)->second = true;
  return &it->second;
}

std::string Section::qualified(std::string_view key) const {
  return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
}

ConfigError Section::error(std::string_view key, const std::string& message) const {
  auto it = values_.find(key);
  int line = it != values_.end() ? it->second.line : line_;
  return ConfigError(file_, line, qualified(key), message);
}

const Value& Section::require(std::string_view key) {
  const Value* value = find(key);
  if (!value) throw error(key, "required key is missing");
  return *value;
}

void Section::markUsed(std::string_view key) {
  find(key);
}

double Section::number(std::string_view key, double fallback, double min, double max) {
  if (!has(key)) return fallback;
  return requireNumber(key, min, max);
}

double Section::requireNumber(std::string_view key, double min, double max) {
  const Value& value = require(key);
  double number;
  if (auto* d = std::get_if<double>(&value.data)) {
    number = *d;
  } else if (auto* i = std::get_if<std::int64_t>(&value.data)) {
    number = static_cast<double>(*i);
  } else {
    throw error(key, std::string("expected a number, got ") + typeName(value));
  }
  if (!std::isfinite(number) || number < min || number > max) {
    std::ostringstream msg;
    msg << "value " << number << " is out of range [" << min << ", " << max << "]";
    throw error(key, msg.str());
  }
  return number;
}

std::int64_t Section::integer(std::string_view key, std::int64_t fallback, std::int64_t min,
                              std::int64_t max) {
  if (!has(key)) return fallback;
  const Value& value = require(key);
  auto* i = std::get_if<std::int64_t>(&value.data);
  if (!i) throw error(key, std::string("expected an integer, got ") + typeName(value));
  if (*i < min || *i > max) {
    throw error(key, "value " + std::to_string(*i) + " is out of range [" + std::to_string(min) + ", " +
                         std::to_string(max) + "]");
  }
  return *i;
}

bool Section::boolean(std::string_view key, bool fallback) {
  if (!has(key)) return fallback;
  const Value& value = require(key);
  auto* b = std::get_if<bool>(&value.data);
  if (!b) throw error(key, std::string("expected true or false, got ") + typeName(value));
  return *b;
}

std::string Section::string(std::string_view key, std::string fallback) {
  if (!has(key)) return fallback;
  return requireString(key);
}

std::string Section::requireString(std::string_view key) {
  const Value& value = require(key);
  auto* s = std::get_if<std::string>(&value.data);
  if (!s) throw error(key, std::string("expected a string, got ") + typeName(value));
  return *s;
}

std::string Section::choice(std::string_view key, std::string fallback,
                            const std::vector<std::string>& allowed) {
  std::string value = string(key, std::move(fallback));
  for (const auto& a : allowed) {
    if (a == value) return value;
  }
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
  throw error(key, "'" + value + "' is not one of: " + list);
}

std::vector<double> Section::numbers(std::string_view key, std::vector<double> fallback) {
  if (!has(key)) return fallback;
  const Value& value = require(key);
  auto* a = std::get_if<Value::Array>(&value.data);
  if (!a) throw error(key, std::string("expected an array of numbers, got ") + typeName(value));
  std::vector<double> out;
  for (const auto& item : *a) {
    if (auto* d = std::get_if<double>(&item.data)) {
      if (!std::isfinite(*d)) {
        std::ostringstream msg;
        msg << "item " << out.size() + 1 << " is " << *d << ", expected a finite number";
        throw error(key, msg.str());
      }
      out.push_back(*d);
    } else if (auto* i = std::get_if<std::int64_t>(&item.data)) {
      out.push_back(static_cast<double>(*i));
    } else {
      throw error(key, std::string("expected an array of numbers, found ") + typeName(item));
    }
  }
  return out;
}

std::shared_ptr<Section> Section::section(std::string_view key) {
  if (!has(key)) return nullptr;
  return requireSection(key);
}

std::shared_ptr<Section> Section::requireSection(std::string_view key) {
  const Value& value = require(key);
  auto* s = std::get_if<std::shared_ptr<Section>>(&value.data);
  if (!s) throw error(key, std::string("expected a table, got ") + typeName(value));
  return *s;
}

void Section::finish() const {
  for (const auto& [key, value] : values_) {
    if (!used_.at(key)) throw error(key, "unknown key");
    if (auto* s = std::get_if<std::shared_ptr<Section>>(&value.data)) (*s)->finish();
  }
}

}  // namespace metabench::config
