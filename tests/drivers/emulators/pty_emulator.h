// Base of the serial-device emulators: a pseudo-terminal whose slave the driver opens, a thread that frames
// what the driver writes, and fault injection on what the emulator answers.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace metabench::testing {

// Faults applied to the emulator's replies (set from the test thread at any time).
struct ReplyFaults {
  std::atomic<bool> no_reply{false};      // swallow replies (a dead or wrong-baud device)
  std::atomic<int> delay_ms{0};           // answer late
  std::atomic<bool> garbage{false};       // send a line of noise before each reply
  std::atomic<bool> garbage_only{false};  // send a line of noise instead of each reply
  std::atomic<bool> partial{false};       // send only the first half of each reply, no terminator
  std::atomic<bool> overlong{false};      // send 1000 bytes without a terminator before each reply
};

class PtyEmulator {
 public:
  // `terminators`: bytes that end a command line. Real-time bytes go to onByte() first; return true to
  // consume them.
  explicit PtyEmulator(std::string terminators);
  virtual ~PtyEmulator();
  PtyEmulator(const PtyEmulator&) = delete;
  PtyEmulator& operator=(const PtyEmulator&) = delete;

  const std::string& path() const { return slave_path_; }  // give this to the driver as `port`
  ReplyFaults& faults() { return faults_; }

  // Closes the master: the driver sees a hang-up (an unplugged USB adapter).
  void disconnect();
  bool disconnected() const { return master_ < 0; }

  // Every command line received, in order (for asserting what the driver sent).
  std::vector<std::string> received();
  void clearReceived();
  // Steady-clock time at which a line (or real-time byte) containing `needle` was first received after
  // `since`; time_point{} if none.
  std::chrono::steady_clock::time_point receivedAt(const std::string& needle,
                                                   std::chrono::steady_clock::time_point since);

 protected:
  // Starts the thread; call at the end of the derived constructor. Stop it in the derived destructor.
  void start(int tick_ms);
  void stopThread();
  virtual void onLine(const std::string& line) = 0;
  virtual bool onByte(std::uint8_t byte) { return false; }
  // Called every tick_ms on the emulator thread (motion, streaming).
  virtual void onTick() {}
  // Sends a reply with the configured faults applied.
  void reply(const std::string& text);
  // Sends bytes as they are (streaming output); returns false when the driver side does not drain.
  bool sendRaw(const std::string& text);
  // Guards the derived device state (emulator thread vs test thread).
  std::mutex state_mutex_;

 private:
  void run(int tick_ms);
  void record(const std::string& text);

  std::string terminators_;
  int master_ = -1;
  int keep_slave_ = -1;  // held open so the master survives the driver closing and reopening
  std::string slave_path_;
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::atomic<bool> disconnect_requested_{false};
  ReplyFaults faults_;
  std::string pending_;
  std::mutex log_mutex_;
  std::vector<std::pair<std::chrono::steady_clock::time_point, std::string>> log_;
  std::mutex write_mutex_;
};

}  // namespace metabench::testing
