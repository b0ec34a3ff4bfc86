// Building the bench from its config.
#include "daemon/bench.h"

#include <cmath>
#include <sstream>

#include <spdlog/spdlog.h>

#include "sim/cells/cell_type.h"

namespace metabench::daemon {

namespace {

WorldSettings readWorld(config::Section& w) {
  WorldSettings s;
  s.seed = static_cast<std::uint64_t>(w.integer("seed", static_cast<std::int64_t>(s.seed), 0, INT64_MAX));
  s.frame_compliance_mm_per_n = w.number("frame_compliance_mm_per_n", s.frame_compliance_mm_per_n, 0, 1);
  s.contact_mm = w.number("contact_mm", s.contact_mm, -1000, 1000);
  for (const sim::CellType* type : sim::cellTypes()) {
    for (const auto& spec : type->worldParams()) {
      s.cells[spec.name] =
          spec.integer ? static_cast<double>(w.integer(spec.name, static_cast<std::int64_t>(spec.fallback),
                                                       static_cast<std::int64_t>(spec.min),
                                                       static_cast<std::int64_t>(spec.max)))
                       : w.number(spec.name, spec.fallback, spec.min, spec.max);
    }
  }
  return s;
}

// An error about [table] key: at the key's line when the config sets it, else about its default.
config::ConfigError keyError(const config::BenchConfig& cfg, const char* table, const char* key,
                             const std::string& message) {
  auto section = cfg.root ? cfg.root->section(table) : nullptr;
  if (section && section->has(key)) return section->error(key, message);
  return config::ConfigError(cfg.file, 0, std::string(table) + "." + key, message + " (the default value)");
}

std::string num(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

}  // namespace

void checkBenchAgainstDevices(const config::BenchConfig& config, const drivers::ForceGauge& gauge,
                              const std::string& gauge_role, const drivers::LinearStage& stage,
                              const std::string& stage_role) {
  const auto travel = stage.travel();
  const double span_mm = travel.max_mm - travel.min_mm;
  const double margin_mm = config.safety.travel_margin_mm;
  if (2 * margin_mm >= span_mm) {
    throw keyError(config, "safety", "travel_margin_mm",
                   num(margin_mm) + " mm at both ends leaves no travel of stage '" + stage_role + "' (" +
                       num(travel.min_mm) + ".." + num(travel.max_mm) + " mm); it must be below " +
                       num(span_mm / 2) + " mm");
  }
  if (config.sample_rate_hz > gauge.maxRateHz()) {
    throw keyError(config, "bench", "sample_rate_hz",
                   num(config.sample_rate_hz) + " Hz is faster than gauge '" + gauge_role + "' (" +
                       gauge.driver() + ") can deliver (" + num(gauge.maxRateHz()) +
                       " Hz); the supervisor would judge stale forces. Set at most " +
                       num(gauge.maxRateHz()));
  }
  if (config.safety.max_force_n > gauge.capacityN()) {
    throw keyError(config, "safety", "max_force_n",
                   num(config.safety.max_force_n) + " N exceeds the capacity of gauge '" + gauge_role +
                       "' (" + num(gauge.capacityN()) +
                       " N); the gauge would be overloaded before the limit trips");
  }
}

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
  {
    std::string gauge_role, stage_role;
    for (const auto& [role, device] : devices_) {
      if (device.get() == gauge_) gauge_role = role;
      if (device.get() == stage_) stage_role = role;
    }
    checkBenchAgainstDevices(config_, *gauge_, gauge_role, *stage_, stage_role);
  }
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

double Bench::frameComplianceMmPerN() const {
  std::lock_guard lock(frame_mutex_);
  return frame_calibration_id_ > 0 ? frame_compliance_mm_per_n_ : config_.frame_compliance_mm_per_n;
}

double Bench::seriesStiffnessNPerMm(double k_specimen_n_per_mm) const {
  const double compliance = frameComplianceMmPerN();
  if (!(compliance > 0) || !(k_specimen_n_per_mm > 0)) return k_specimen_n_per_mm;
  return 1.0 / (1.0 / k_specimen_n_per_mm + compliance);
}

std::int64_t Bench::frameCalibrationId() const {
  std::lock_guard lock(frame_mutex_);
  return frame_calibration_id_;
}

void Bench::setFrameCalibration(std::int64_t id, double compliance_mm_per_n) {
  std::lock_guard lock(frame_mutex_);
  frame_calibration_id_ = id;
  frame_compliance_mm_per_n_ = compliance_mm_per_n;
}

}  // namespace metabench::daemon
