// Builds drivers the way the bench does (TOML options through the registry factories) on top of emulators.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <string>
#include <thread>

#include "config/section.h"
#include "drivers/registry.h"
#include "sim/clock.h"

namespace metabench::testing {

// Parses `toml` as the options table of one device, builds it with the registry entry `driver`, and
// checks that every option was read (a misspelt key would throw here).
template <class T>
std::unique_ptr<T> makeDevice(const std::string& driver, const std::string& toml, sim::Clock& clock) {
  auto options = config::Section::parse(toml, "test.toml");
  const drivers::DriverEntry* entry = drivers::findDriver(driver);
  if (!entry) throw std::runtime_error("driver not registered: " + driver);
  drivers::DriverContext ctx{clock, nullptr};
  auto device = entry->create("dut", *options, ctx);
  options->finish();
  auto* typed = dynamic_cast<T*>(device.get());
  if (!typed) throw std::runtime_error(driver + " is not of the expected kind");
  device.release();
  return std::unique_ptr<T>(typed);
}

// Polls `pred` until it holds or `timeout_ms` passes (for effects of commands a device does not acknowledge).
template <class Pred>
bool eventually(Pred pred, int timeout_ms = 500) {
  auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (std::chrono::steady_clock::now() < deadline) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return pred();
}

inline std::string quoted(const std::string& s) {
  return "\"" + s + "\"";
}

}  // namespace metabench::testing
