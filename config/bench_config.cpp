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
