// The example hardware bench configs (tests/hil/, config/bench.example.toml) parse and build through the
// registry (not opened).
#include <gtest/gtest.h>

#include <filesystem>

#include "config/bench_config.h"
#include "drivers/registry.h"
#include "sim/clock.h"

namespace metabench::testing {
namespace {

std::vector<std::filesystem::path> realBenchExamples() {
  std::vector<std::filesystem::path> out = {"config/bench.example.toml"};
  for (const auto& entry : std::filesystem::directory_iterator("tests/hil"))
    if (entry.path().extension() == ".toml") out.push_back(entry.path());
  return out;
}

TEST(HardwareConfigs, ExamplesBuildEveryDevice) {
  int files = 0;
  for (const auto& path : realBenchExamples()) {
    ++files;
    SCOPED_TRACE(path.string());
    auto bench = config::loadBenchConfig(path.string());
    sim::RealClock clock;
    for (const auto& [role, spec] : bench.devices) {
      if (!drivers::findDriver(spec.driver)) {  // a backend left out of this build
        spec.options->markUsed("driver");
        for (const auto& key : spec.options->keys()) spec.options->markUsed(key);
        continue;
      }
      auto device = drivers::createDevice(spec, {clock, nullptr});
      EXPECT_EQ(device->state(), drivers::DeviceState::kClosed);
      EXPECT_EQ(device->driver(), spec.driver);
    }
    EXPECT_NO_THROW(bench.root->finish()) << "every option is known to its driver";
  }
  EXPECT_GE(files, 5);
}

TEST(HardwareConfigs, RealBenchesRequireACertificateTheSimulatedOneDoesNot) {
  for (const auto& path : realBenchExamples()) {
    SCOPED_TRACE(path.string());
    EXPECT_TRUE(config::loadBenchConfig(path.string()).safety.require_certificate);
  }
  EXPECT_FALSE(config::loadBenchConfig("config/bench.sim.toml").safety.require_certificate);
}

TEST(HardwareConfigs, ConfiguredSerialNumberIsTheDevicesUntilItReportsOne) {
  auto bench = config::loadBenchConfig("config/bench.example.toml");
  sim::RealClock clock;
  auto stage = drivers::createDevice(bench.devices.at("stage"), {clock, nullptr});
  EXPECT_EQ(stage->serialNumber(), "LSM025A-E03-12345");
  auto gauge = drivers::createDevice(bench.devices.at("gauge"), {clock, nullptr});
  EXPECT_EQ(gauge->serialNumber(), "");  // the Mark-10 reports its own when it is opened
}

TEST(HardwareConfigs, MisspeltOptionIsAnErrorNamingIt) {
  auto root = config::Section::parse(
      "[devices.stage]\ndriver = \"zaber\"\nport = \"/dev/ttyUSB0\"\nmm_per_step = 0.001\nmax_spede = 3\n",
      "bench.toml");
  auto bench = config::parseBenchConfig(root);
  sim::RealClock clock;
  auto device = drivers::createDevice(bench.devices.at("stage"), {clock, nullptr});
  try {
    bench.root->finish();
    FAIL() << "unknown key accepted";
  } catch (const config::ConfigError& e) {
    EXPECT_EQ(e.key(), "devices.stage.max_spede");
    EXPECT_EQ(e.line(), 5);
  }
}

TEST(HardwareConfigs, BadValuesAreRefusedAtConstruction) {
  sim::RealClock clock;
  const char* bad[] = {
      "[devices.s]\ndriver = \"oriental-az\"\naddress = \"127.0.0.1:1502\"\n",             // no steps_per_mm
      "[devices.s]\ndriver = \"oriental-az\"\naddress = \"nohost:\"\nsteps_per_mm = 1\n",  // bad
                                                                                           // address
      "[devices.s]\ndriver = \"oriental-az\"\naddress = \"h:1\"\nport = \"/dev/x\"\nsteps_per_mm = "
      "1\n",  // both
      "[devices.s]\ndriver = \"zaber\"\nport = \"/dev/x\"\nmin_mm = 5\nmax_mm = 1\n",
      "[devices.g]\ndriver = \"mark10\"\nport = \"/dev/x\"\nunit = \"kip\"\n",
      "[devices.g]\ndriver = \"mark10\"\n",  // no port
      "[devices.g]\ndriver = \"modbus-indicator\"\naddress = \"h:1\"\nformat = \"int64\"\n",
      "[devices.g]\ndriver = \"grbl\"\nport = \"/dev/x\"\naxis = \"A\"\n",
  };
  for (const char* text : bad) {
    auto bench = config::parseBenchConfig(config::Section::parse(text, "bench.toml"));
    for (const auto& [role, spec] : bench.devices) {
      EXPECT_THROW(drivers::createDevice(spec, {clock, nullptr}), config::ConfigError) << text;
    }
  }
}

}  // namespace
}  // namespace metabench::testing
