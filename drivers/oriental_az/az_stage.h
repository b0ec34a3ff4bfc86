// Oriental Motor AZ closed-loop stepper (AZD driver) over Modbus RTU (RS-485) or TCP (a gateway), driven by
// direct data operation.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "drivers/linear_stage.h"
#include "drivers/oriental_az/az_protocol.h"
#include "drivers/registry.h"
#include "drivers/transport/register_client.h"

namespace metabench::drivers {

struct AzConfig {
  transport::ModbusOptions modbus;  // RTU default 115200 8E1
  double steps_per_mm = 0;          // required: motor steps per mm of stage travel
  double min_mm = 0;
  double max_mm = 100;
  double max_speed_mm_s = 20;
  double accel_mm_s2 = 200;
  int current_percent = 100;
  int feedback_position_register = az::kDefaultFeedbackPosition;
};

// Threads: one caller for everything but stop(), which any thread may call; it waits for at most one
// Modbus transaction (the register client serialises them) and then writes the STOP bit.
class AzStage final : public LinearStage {
 public:
  using Opener = std::function<std::unique_ptr<transport::RegisterClient>()>;
  AzStage(std::string role, AzConfig config, sim::Clock& clock, Opener opener);

  Status home() override;
  Status moveTo(double position_mm, double speed_mm_s) override;
  void stop() noexcept override;
  Result<StageStatus> status() override;
  TravelLimits travel() const override;

  // Alarm reset (0x0180: 1 then 0), verified: kFault if the alarm is still present after 0.5 s.
  Status resetAlarm();
  // IN-POS of the last status(): the drive reports positioning complete.
  bool lastInPosition() const { return last_in_position_.load(); }
  double stepsPerMm() const { return config_.steps_per_mm; }

 protected:
  void doOpen() override;
  void doClose() noexcept override;

 private:
  Status releaseInputs();

  AzConfig config_;
  sim::Clock& clock_;
  Opener opener_;
  std::mutex lifetime_mutex_;  // client_ is replaced only in open/close; stop() may run on another thread
  std::unique_ptr<transport::RegisterClient> client_;
  std::atomic<bool> stop_latched_{false};
  std::atomic<bool> last_in_position_{false};
};

std::unique_ptr<Device> createOrientalAz(const std::string& role, config::Section& options,
                                         const DriverContext& ctx);

}  // namespace metabench::drivers
