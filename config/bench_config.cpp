// Reading the bench-level part of a bench config.
#include "config/bench_config.h"

#include <stdexcept>
#include <tuple>

namespace metabench::config {

std::pair<std::string, int> parseListen(const std::string& text) {
  auto colon = text.rfind(':');
  if (colon == std::string::npos)
    throw std::invalid_argument("expected HOST:PORT (e.g. 127.0.0.1:18080), got '" + text + "'");
  std::string host = text.substr(0, colon), port = text.substr(colon + 1);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  } else if (host.find(':') != std::string::npos) {
    throw std::invalid_argument("an IPv6 address needs brackets, e.g. [::1]:18080; got '" + text + "'");
  }
  if (host.empty()) throw std::invalid_argument("no host before the port in '" + text + "'");
  if (port.empty() || port.size() > 5 || port.find_first_not_of("0123456789") != std::string::npos ||
      std::stoi(port) > 65535)
    throw std::invalid_argument("port must be a number 0..65535, got '" + port + "' in '" + text + "'");
  return {host, std::stoi(port)};
}

void checkLabUrl(const std::string& url) {
  std::string rest;
  for (const std::string scheme : {"postgresql://", "postgres://"})
    if (url.rfind(scheme, 0) == 0) rest = url.substr(scheme.size());
  if (rest.empty())
    throw std::invalid_argument("expected a URL postgresql://USER@HOST:PORT/DATABASE, got '" + url + "'");
  const auto end = rest.find_first_of("/?");
  const std::string authority = rest.substr(0, end);
  const auto at = authority.rfind('@');
  if (at != std::string::npos && authority.substr(0, at).find(':') != std::string::npos)
    throw std::invalid_argument(
        "the lab URL holds a password; put it in ~/.pgpass, PGPASSFILE or [lab] password_file instead");
  const auto query = rest.find('?');
  if (query != std::string::npos) {
    const std::string q = "&" + rest.substr(query + 1);
    if (q.find("&password=") != std::string::npos)
      throw std::invalid_argument(
          "the lab URL holds a password; put it in ~/.pgpass, PGPASSFILE or [lab] password_file instead");
  }
  if (end == std::string::npos || rest[end] != '/' || end + 1 >= rest.size() || rest[end + 1] == '?')
    throw std::invalid_argument("the lab URL names no database (postgresql://USER@HOST:PORT/DATABASE): '" +
                                url + "'");
}

void checkBenchId(const std::string& id) {
  if (id.empty() || id.size() > 63)
    throw std::invalid_argument("a bench id has 1 to 63 characters, got " + std::to_string(id.size()));
  for (char c : id) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' || c == '_' || c == '.'))
      throw std::invalid_argument("a bench id may hold only a-z, 0-9, '.', '_' and '-'; '" + id + "' has '" +
                                  std::string(1, c) + "'");
  }
  if (id[0] == '-' || id[0] == '.' || id[0] == '_')
    throw std::invalid_argument("a bench id starts with a letter or digit, got '" + id + "'");
  // The lab database's name for specimens registered lab-wide, without a bench.
  if (id == "lab")
    throw std::invalid_argument("'lab' is reserved for what is registered lab-wide, not a bench id");
}

BenchConfig parseBenchConfig(const std::shared_ptr<Section>& root) {
  BenchConfig cfg;
  cfg.file = root->file();
  cfg.root = root;
  if (auto bench = root->section("bench")) {
    cfg.name = bench->string("name", cfg.name);
    cfg.time = bench->choice("time", "real", {"real", "simulated"}) == "real" ? TimeBase::kReal
                                                                              : TimeBase::kSimulated;
    cfg.sample_rate_hz = bench->number("sample_rate_hz", cfg.sample_rate_hz, 1, 100000);
    cfg.frame_compliance_mm_per_n =
        bench->number("frame_compliance_mm_per_n", cfg.frame_compliance_mm_per_n, 0, 10);
    cfg.resume_interrupted = bench->boolean("resume_interrupted", cfg.resume_interrupted);
    if (bench->has("id")) {
      cfg.id = bench->string("id", "");
      try {
        checkBenchId(cfg.id);
      } catch (const std::invalid_argument& e) {
        throw bench->error("id", e.what());
      }
    }
  }
  if (auto safety = root->section("safety")) {
    cfg.safety.watchdog_ms = safety->number("watchdog_ms", cfg.safety.watchdog_ms, 1, 60000);
    cfg.safety.max_force_n = safety->number("max_force_n", cfg.safety.max_force_n, 0, 1e6);
    cfg.safety.contact_force_n = safety->number("contact_force_n", cfg.safety.contact_force_n, 1e-6, 1e3);
    cfg.safety.travel_margin_mm = safety->number("travel_margin_mm", cfg.safety.travel_margin_mm, 0, 1000);
    cfg.safety.overshoot_margin_pct =
        safety->number("overshoot_margin_pct", cfg.safety.overshoot_margin_pct, 0.1, 100);
    cfg.safety.stop_decel_mm_s2 = safety->number("stop_decel_mm_s2", cfg.safety.stop_decel_mm_s2, 1e-3, 1e6);
    cfg.safety.stop_latency_ms = safety->number("stop_latency_ms", cfg.safety.stop_latency_ms, 0, 10000);
    cfg.safety.max_reading_age_ms =
        safety->number("max_reading_age_ms", cfg.safety.max_reading_age_ms, 1, 60000);
    cfg.safety.jog_speed_mm_s = safety->number("jog_speed_mm_s", cfg.safety.jog_speed_mm_s, 1e-3, 1000);
    cfg.safety.jog_force_n = safety->number("jog_force_n", cfg.safety.jog_force_n, 1e-6, 1e6);
    cfg.safety.require_certificate = safety->boolean("require_certificate", cfg.safety.require_certificate);
  }
  if (auto api = root->section("api")) {
    cfg.api.listen = api->string("listen", cfg.api.listen);
    try {
      std::tie(cfg.api.host, cfg.api.port) = parseListen(cfg.api.listen);
    } catch (const std::invalid_argument& e) {
      throw api->error("listen", e.what());
    }
    cfg.api.token_file = api->string("token_file", cfg.api.token_file);
  }
  if (auto lab = root->section("lab")) {
    LabConfig l;
    l.url = lab->requireString("url");
    try {
      checkLabUrl(l.url);
    } catch (const std::invalid_argument& e) {
      throw lab->error("url", e.what());
    }
    l.password_file = lab->string("password_file", "");
    l.samples = lab->choice("samples", "summary", {"summary", "all"}) == "all" ? LabConfig::Samples::kAll
                                                                               : LabConfig::Samples::kSummary;
    l.push_interval_s = lab->number("push_interval_s", l.push_interval_s, 0.01, 3600);
    l.connect_timeout_s = lab->number("connect_timeout_s", l.connect_timeout_s, 1, 600);
    l.statement_timeout_s = lab->number("statement_timeout_s", l.statement_timeout_s, 0.1, 3600);
    if (cfg.id.empty())
      throw lab->error("url", "[lab] needs [bench] id, the bench's name in the lab (e.g. id = \"bench-a\")");
    cfg.lab = std::move(l);
  }
  auto devices = root->requireSection("devices");
  for (const auto& role : devices->keys()) {
    DeviceSpec spec;
    spec.role = role;
    spec.options = devices->requireSection(role);
    spec.driver = spec.options->requireString("driver");
    cfg.devices.emplace(role, std::move(spec));
  }
  cfg.world = root->section("world");
  return cfg;
}

BenchConfig loadBenchConfig(const std::string& path) {
  return parseBenchConfig(Section::load(path));
}

}  // namespace metabench::config
