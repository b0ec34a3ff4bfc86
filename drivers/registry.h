// The one explicit table of drivers: name, role and factory. Sim drivers are always built; hardware
// backends can be left out at build time (METABENCH_WITH_SERIAL / _MODBUS / _HID).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "config/bench_config.h"
#include "drivers/camera.h"
#include "drivers/force_gauge.h"
#include "drivers/linear_stage.h"
#include "sim/clock.h"
#include "sim/world.h"

namespace metabench::drivers {

enum class DeviceKind { kForceGauge, kLinearStage, kCamera };
const char* deviceKindName(DeviceKind kind);

// What a factory may use besides its options. `world` is set on a simulated bench and null otherwise;
// sim drivers refuse to start without it.
struct DriverContext {
  sim::Clock& clock;
  sim::World* world = nullptr;
};

struct DriverEntry {
  const char* name;  // the `driver = "..."` value
  DeviceKind kind;
  const char* summary;  // one line for `metabench devices` and the docs
  // Reads `options` into the driver's typed config (ConfigError on bad values) and builds the device closed.
  std::unique_ptr<Device> (*create)(const std::string& role, config::Section& options,
                                    const DriverContext& ctx);
};

const std::vector<DriverEntry>& driverTable();
const DriverEntry* findDriver(const std::string& name);

// Builds the device of one config entry. Throws ConfigError (unknown driver, bad option) naming file, line,
// key.
std::unique_ptr<Device> createDevice(const config::DeviceSpec& spec, const DriverContext& ctx);

}  // namespace metabench::drivers
