// The driver table. Adding a driver: a folder, one line here, one CMake line, its tests.
#include "drivers/registry.h"

#include "drivers/camera/sim_camera.h"
#include "drivers/camera/video_camera.h"
#include "drivers/sim/sim_gauge.h"
#include "drivers/sim/sim_stage.h"
// Serial drivers are always built: without libserialport (METABENCH_WITH_SERIAL off) their ports are
// opened through termios, which serves ttys and ptys alike.
#include "drivers/grbl/grbl_stage.h"
#include "drivers/imada/imada_gauge.h"
#include "drivers/mark10/mark10_gauge.h"
#include "drivers/zaber/zaber_stage.h"
#if defined(METABENCH_WITH_MODBUS)
#include "drivers/modbus_indicator/indicator_gauge.h"
#include "drivers/oriental_az/az_stage.h"
#endif
#if defined(METABENCH_WITH_HID)
#include "drivers/phidget_bridge/phidget_gauge.h"
#endif

namespace metabench::drivers {

const char* deviceKindName(DeviceKind kind) {
  switch (kind) {
    case DeviceKind::kForceGauge: return "force-gauge";
    case DeviceKind::kLinearStage: return "linear-stage";
    case DeviceKind::kCamera: return "camera";
  }
  return "unknown";
}

const std::vector<DriverEntry>& driverTable() {
  static const std::vector<DriverEntry> table = {
    {"sim-gauge", DeviceKind::kForceGauge, "simulated force gauge reading the virtual specimen",
     &createSimGauge},
    {"sim-stage", DeviceKind::kLinearStage, "simulated linear stage with acceleration limits and latency",
     &createSimStage},
    {"video", DeviceKind::kCamera, "OpenCV VideoCapture: V4L2 device, file, image sequence, stream URL",
     &createVideoCamera},
    {"sim-camera", DeviceKind::kCamera, "simulated camera rendering ArUco markers riding on the sim stage",
     &createSimCamera},
    {"mark10", DeviceKind::kForceGauge, "Mark-10 Series 5/7 force gauge (serial, polled or AOUT streaming)",
     &createMark10},
    {"imada", DeviceKind::kForceGauge, "Imada DST/DSV force gauge (serial)", &createImada},
    {"zaber", DeviceKind::kLinearStage, "Zaber stage, ASCII protocol (serial)", &createZaber},
    {"grbl", DeviceKind::kLinearStage, "GRBL 1.1 lead-screw rig (serial)", &createGrbl},
#if defined(METABENCH_WITH_MODBUS)
    {"modbus-indicator", DeviceKind::kForceGauge,
     "Modbus RTU/TCP weighing indicator or load-cell transmitter", &createModbusIndicator},
    {"oriental-az", DeviceKind::kLinearStage, "Oriental Motor AZ stepper, direct data over Modbus RTU/TCP",
     &createOrientalAz},
#endif
#if defined(METABENCH_WITH_HID)
    {"phidget-bridge", DeviceKind::kForceGauge, "PhidgetBridge 1046 load-cell interface (USB HID)",
     &createPhidgetBridge},
#endif
  };
  return table;
}

const DriverEntry* findDriver(const std::string& name) {
  for (const auto& entry : driverTable()) {
    if (name == entry.name) return &entry;
  }
  return nullptr;
}

std::unique_ptr<Device> createDevice(const config::DeviceSpec& spec, const DriverContext& ctx) {
  const DriverEntry* entry = findDriver(spec.driver);
  if (!entry) {
    std::string names;
    for (const auto& e : driverTable()) names += (names.empty() ? "" : ", ") + std::string(e.name);
    throw spec.options->error("driver", "unknown driver '" + spec.driver + "' (known: " + names + ")");
  }
  // `serial` is every device's: the instrument's serial number where its protocol does not report one.
  std::string serial = spec.options->string("serial", "");
  auto device = entry->create(spec.role, *spec.options, ctx);
  device->setConfiguredSerial(std::move(serial));
  return device;
}

}  // namespace metabench::drivers
