// A Modbus server written from the protocol spec (not libmodbus, so it can misbehave on purpose): TCP on a
// free loopback port or RTU on a pty, FC 03/04/06/16 over a register bank, with fault injection.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace metabench::testing {

struct ModbusFaults {
  std::atomic<int> exception{0};  // answer every request with this exception code (2 = illegal address)
  std::atomic<bool> no_reply{false};
  std::atomic<int> delay_ms{0};
  std::atomic<bool> bad_crc{false};     // RTU: corrupt the CRC of replies
  std::atomic<bool> wrong_unit{false};  // answer with another unit id
  std::atomic<bool> drop_next{false};   // TCP: close the connection instead of answering the next request
};

// CRC-16/MODBUS (poly 0xA001 reflected, init 0xFFFF), sent low byte first.
std::uint16_t modbusCrc(const std::uint8_t* data, std::size_t size);

class ModbusEmulator {
 public:
  // TCP server on 127.0.0.1, port chosen by the kernel.
  static std::unique_ptr<ModbusEmulator> tcp(int unit);
  // RTU slave behind a pty: give path() to the client as its serial port.
  static std::unique_ptr<ModbusEmulator> rtu(int unit);
  ~ModbusEmulator();

  int port() const { return port_; }
  const std::string& path() const { return pty_path_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  ModbusFaults& faults() { return faults_; }

  // Registers outside every allowed range answer exception 2 (illegal data address).
  void allow(int start, int count);
  void set(int address, std::uint16_t value);
  std::uint16_t get(int address);
  void set32(int address, std::int32_t value);  // upper word at the lower address
  std::int32_t get32(int address);

  // Device logic, called on the server thread with the bank locked: after each write, and every 1 ms.
  // They may use the *Locked accessors only.
  std::function<void(int address, int count)> on_write;
  std::function<void(double dt_s)> on_tick;
  std::uint16_t getLocked(int address) const;
  void setLocked(int address, std::uint16_t value);
  std::int32_t get32Locked(int address) const;
  void set32Locked(int address, std::int32_t value);

  // TCP: close the current connection (the next request of the client fails); RTU: close the pty master.
  void disconnect();
  long requests() const { return requests_.load(); }

 private:
  ModbusEmulator() = default;
  void run();
  // Handles one PDU (function code first); returns the reply PDU.
  std::vector<std::uint8_t> handle(const std::vector<std::uint8_t>& pdu);
  bool valid(int address, int count) const;
  void serveTcp(std::vector<std::uint8_t>& in, int fd);
  void serveRtu(std::vector<std::uint8_t>& in);
  void writeAll(int fd, const std::vector<std::uint8_t>& out);

  int unit_ = 1;
  bool tcp_ = true;
  int listen_fd_ = -1;
  int client_fd_ = -1;
  int master_ = -1;
  int keep_slave_ = -1;
  int port_ = 0;
  std::string pty_path_;
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::atomic<bool> disconnect_requested_{false};
  ModbusFaults faults_;
  mutable std::mutex bank_mutex_;
  std::map<int, std::uint16_t> bank_;
  std::vector<std::pair<int, int>> allowed_;
  std::atomic<long> requests_{0};
  std::mutex fd_mutex_;
};

}  // namespace metabench::testing
