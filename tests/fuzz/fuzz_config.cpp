// libFuzzer target: the TOML config loader (Section::parse, the typed reads) and the bench config parser.
// Invariant: any input either parses or throws ConfigError; nothing else escapes, nothing crashes.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <memory>
#include <string_view>

#include "config/bench_config.h"
#include "config/error.h"
#include "config/section.h"

namespace {

using metabench::config::ConfigError;
using metabench::config::Section;

// Every typed read on every key, nested tables included (depth-limited by the TOML parser itself).
void readAll(const std::shared_ptr<Section>& s, int depth) {
  if (depth > 64) return;
  for (const auto& key : s->keys()) {
    try {
      double v = s->number(key, 0, -1e300, 1e300);
      if (!std::isfinite(v)) std::abort();  // a range-checked number is finite
    } catch (const ConfigError&) {
    }
    try {
      (void)s->integer(key, 0, std::numeric_limits<std::int64_t>::min(),
                       std::numeric_limits<std::int64_t>::max());
    } catch (const ConfigError&) {
    }
    try {
      (void)s->boolean(key, false);
    } catch (const ConfigError&) {
    }
    try {
      (void)s->choice(key, "a", {"a", "b"});
    } catch (const ConfigError&) {
    }
    try {
      for (double v : s->numbers(key, {}))
        if (std::isnan(v)) std::abort();
    } catch (const ConfigError&) {
    }
    try {
      if (auto child = s->section(key)) readAll(child, depth + 1);
    } catch (const ConfigError&) {
    }
  }
  try {
    s->finish();
  } catch (const ConfigError&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string_view text(reinterpret_cast<const char*>(data), size);
  std::shared_ptr<Section> root;
  try {
    root = Section::parse(text, "fuzz.toml");
  } catch (const ConfigError&) {
    return 0;
  }
  try {
    auto cfg = metabench::config::parseBenchConfig(root);
    if (!(cfg.sample_rate_hz > 0) || !std::isfinite(cfg.sample_rate_hz)) std::abort();
  } catch (const ConfigError&) {
  }
  // A fresh parse for the generic reads: parseBenchConfig marked keys as used.
  try {
    readAll(Section::parse(text, "fuzz.toml"), 0);
  } catch (const ConfigError&) {
  }
  return 0;
}
