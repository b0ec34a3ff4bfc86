// Emulated Mark-10 Series 5 gauge on a pty: ?/?C readings in the current unit, unit commands, Z, AOUTn,
// FULL/NUM; faults: ignored unit commands, unknown units, plus the ReplyFaults of PtyEmulator.
#pragma once

#include <functional>
#include <string>

#include "drivers/mark10/mark10_protocol.h"
#include "tests/drivers/emulators/pty_emulator.h"

namespace metabench::testing {

class Mark10Emulator final : public PtyEmulator {
 public:
  // `start_unit`: the gauge may start in any unit.
  explicit Mark10Emulator(drivers::mark10::Unit start_unit = drivers::mark10::Unit::kLbf);
  ~Mark10Emulator() override;

  // The true force in newtons (compression positive) at emulator time t_s.
  void setForce(std::function<double(double t_s)> force_n);
  void setForceN(double force_n);
  drivers::mark10::Unit unit();
  // The gauge ignores unit commands and stays in its unit (the driver must convert).
  void ignoreUnitCommands(bool on);
  // Replies carry this unit text instead of the real one (e.g. "kip"): the driver must refuse them.
  void sendUnitText(const std::string& text);
  // Streaming test mode: while AOUT is on, lines carry a running sequence number as their value (in N)
  // at `lines_per_s`, so a reader can count lost lines. 0 returns to normal readings at the AOUT rate.
  void streamSequence(double lines_per_s);
  long streamedLines() const { return streamed_; }
  int aoutRate();
  // The reply to RS; empty (the default) answers *10, as a gauge without the command would.
  void setSerialNumber(const std::string& serial);
  double tareN();

 private:
  void onLine(const std::string& line) override;
  void onTick() override;
  std::string formatReading();
  double elapsed() const;

  drivers::mark10::Unit unit_;
  std::function<double(double)> force_;
  bool ignore_units_ = false;
  bool full_ = true;
  std::string unit_text_;
  std::string serial_;
  double tare_n_ = 0;
  int aout_ = 0;
  double next_stream_s_ = 0;
  double sequence_per_s_ = 0;
  double sequence_start_s_ = 0;
  std::atomic<long> streamed_{0};
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace metabench::testing
