// Emulated Zaber ASCII device on a pty: one axis with constant-speed motion, homing, warning flags (WR
// before the first home, NI after stop, FS on an injected stall), message ids and optional checksums.
#pragma once

#include <optional>
#include <set>
#include <string>

#include "tests/drivers/emulators/pty_emulator.h"

namespace metabench::testing {

class ZaberEmulator final : public PtyEmulator {
 public:
  ZaberEmulator(int device = 1, double max_steps = 1e6);
  ~ZaberEmulator() override;

  void setChecksums(bool on);  // comm.checksum = 1
  // Precede every reply with an alert (!) and an info (#) message, as devices with comm.alert = 1 do.
  void setChatty(bool on);
  void setHomed(bool homed);
  void stallAt(std::optional<double> steps);  // motion stops there with FS
  void answerAsDevice(int device);            // replies carry a wrong address
  double positionSteps();
  bool busy();
  std::set<std::string> flags();
  void setPositionSteps(double steps);
  // The device setting system.serial; empty (the default) rejects the command, as older firmware does.
  void setSerialNumber(const std::string& serial);

 private:
  void onLine(const std::string& line) override;
  void onTick() override;
  void send(int axis, const std::string& id, bool ok, const std::string& data);
  std::string topFlag() const;

  int device_;
  int answer_as_;
  double max_steps_;
  bool checksums_ = false;
  bool chatty_ = false;
  double pos_ = 0;
  double target_ = 0;
  double speed_ = 0;          // steps/s of the current move
  double maxspeed_ = 153600;  // data units (1.6384 per step/s)
  bool moving_ = false;
  bool homing_ = false;
  std::set<std::string> flags_{"WR"};
  std::string serial_;
  std::optional<double> stall_at_;
  std::chrono::steady_clock::time_point last_tick_;
};

}  // namespace metabench::testing
