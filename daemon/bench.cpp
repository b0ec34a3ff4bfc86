// Building the bench from its config.
#include "daemon/bench.h"

#include <cmath>

#include <spdlog/spdlog.h>

namespace metabench::daemon {

namespace {

WorldSettings readWorld(config::Section& w) {
  WorldSettings s;
  s.seed = static_cast<std::uint64_t>(w.integer("seed", static_cast<std::int64_t>(s.seed), 0, INT64_MAX));
  s.frame_compliance_mm_per_n = w.number("frame_compliance_mm_per_n", s.frame_compliance_mm_per_n, 0, 1);
  s.contact_mm = w.number("contact_mm", s.contact_mm, -1000, 1000);
  s.youngs_modulus_factor = w.number("youngs_modulus_factor", s.youngs_modulus_factor, 0.2, 5);
  s.thickness_factor = w.number("thickness_factor", s.thickness_factor, 0.5, 2);
  s.hysteresis = w.number("hysteresis", s.hysteresis, 0, 0.9);
  s.damping_n_s_per_mm = w.number("damping_n_s_per_mm", s.damping_n_s_per_mm, 0, 10);
  return s;
}

}  // namespace

Bench::Bench(config::BenchConfig config, std::string config_text,
             std::optional<config::TimeBase> time_override)
    : config_(std::move(config)), config_text_(std::move(config_text)) {
  config::TimeBase time = time_override.value_or(config_.time);
  clock_ = sim::makeClock(time == config::TimeBase::kSimulated);
  if (config_.world) {
    world_settings_ = readWorld(*config_.world);
    world_ = std::make_unique<sim::World>(
        *clock_, sim::WorldConfig{world_settings_.frame_compliance_mm_per_n, world_settings_.seed});
  }
  drivers::DriverContext ctx{*clock_, world_.get()};
  for (const auto& [role, spec] : config_.devices) {
    auto device = drivers::createDevice(spec, ctx);
    if (auto* g = dynamic_cast<drivers::ForceGauge*>(device.get())) {
      if (gauge_) throw spec.options->error("driver", "a second force gauge; the bench uses exactly one");
      gauge_ = g;
    } else if (auto* s = dynamic_cast<drivers::LinearStage*>(device.get())) {
      if (stage_) throw spec.options->error("driver", "a second linear stage; the bench uses exactly one");
      stage_ = s;
    } else if (auto* c = dynamic_cast<drivers::Camera*>(device.get())) {
      camera_ = c;
    }
    devices_.emplace(role, std::move(device));
  }
  if (auto t = config_.root->section("tracking")) {
    tracking_.enabled = t->boolean("enabled", true);
    tracking_.dictionary = t->string("dictionary", tracking_.dictionary);
    tracking_.frame_rate_hz = t->number("frame_rate_hz", 0, 0, 1000);
    tracking_.calibration = t->string("calibration", "");
    tracking_.marker_size_mm = t->number("marker_size_mm", 0, 0, 1000);
    for (double id : t->numbers("ids", {})) {
      if (!(id >= 0 && id <= 1e9) || id != std::floor(id))  // checked before the conversion to int
        throw t->error("ids", "marker ids must be whole numbers >= 0");
      tracking_.ids.push_back(static_cast<int>(id));
    }
    if (tracking_.enabled && !camera_) throw t->error("enabled", "live tracking needs a camera in [devices]");
  }
  if (!gauge_) throw config::ConfigError(config_.file, 0, "devices", "the bench needs a force gauge");
  if (!stage_) throw config::ConfigError(config_.file, 0, "devices", "the bench needs a linear stage");
  // Every key has now been read by its consumer: anything left is unknown.
  config_.root->finish();
  for (auto& [role, device] : devices_) {
    device->open();
    spdlog::info("bench: opened {} ({})", role, device->driver());
  }
  safety_ = std::make_unique<SafetySupervisor>(*stage_, *gauge_, config_.safety);
}

Bench::~Bench() {
  if (stage_) stage_->stop();
  safety_.reset();
  for (auto& [role, device] : devices_) device->close();
}

}  // namespace metabench::daemon
