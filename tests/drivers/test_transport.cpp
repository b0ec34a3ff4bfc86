// Transports against ptys and a loopback Modbus server: framing, timeouts, hang-ups, Modbus errors.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <termios.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include "drivers/device.h"
#include "drivers/transport/byte_stream.h"
#include "drivers/transport/register_client.h"
#include "tests/drivers/emulators/modbus_emulator.h"

namespace metabench::drivers::transport {
namespace {

using testing::ModbusEmulator;

// A raw pty pair: the test writes to the master, the stream under test opens the slave.
struct Pty {
  Pty() {
    master = ::posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
    ::grantpt(master);
    ::unlockpt(master);
    path = ::ptsname(master);
  }
  ~Pty() {
    if (master >= 0) ::close(master);
  }
  void write(const std::string& s) {
    ASSERT_EQ(::write(master, s.data(), s.size()), static_cast<ssize_t>(s.size()));
  }
  std::string readAll() {
    std::string out;
    char buf[256];
    for (int i = 0; i < 50; ++i) {
      ssize_t n = ::read(master, buf, sizeof buf);
      if (n > 0) {
        out.append(buf, n);
        continue;
      }
      if (!out.empty()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return out;
  }
  int master = -1;
  std::string path;
};

SerialOptions ptyOptions(const std::string& path) {
  SerialOptions o;
  o.path = path;
  return o;
}

TEST(Serial, PtyIsRecognisedAndOpenedThroughTermios) {
  Pty pty;
  EXPECT_TRUE(isPseudoTerminal(pty.path));
  EXPECT_FALSE(isPseudoTerminal("/dev/ttyS0"));
  auto s = openSerial(ptyOptions(pty.path));
  EXPECT_NE(s->describe().find("pseudo-terminal"), std::string::npos);
  ASSERT_TRUE(s->writeText("?C\r", 100));
  EXPECT_EQ(pty.readAll(), "?C\r");
}

TEST(Serial, MissingPortIsASetupError) {
  EXPECT_THROW(openSerial(ptyOptions("/dev/does-not-exist")), DeviceSetupError);
  EXPECT_THROW(openSerial(ptyOptions("")), DeviceSetupError);
}

TEST(LineReader, FramesSplitAndJoinedLines) {
  Pty pty;
  auto s = openSerial(ptyOptions(pty.path));
  LineReader lines(*s, "\n", "\r");
  pty.write("12.5 N\r\n3.0 ");
  auto a = lines.readLine(100);
  ASSERT_TRUE(a) << a.error().describe();
  EXPECT_EQ(a.value(), "12.5 N");
  // The partial line is kept, not lost, across a timeout.
  auto t = lines.readLine(20);
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().code, Errc::kTimeout);
  EXPECT_NE(t.error().detail.find("partial"), std::string::npos);
  pty.write("lbF\r\n\r\n-1 N\r\n");
  auto b = lines.readLine(100);
  ASSERT_TRUE(b);
  EXPECT_EQ(b.value(), "3.0 lbF");
  auto c = lines.readLine(100);  // the empty line is skipped
  ASSERT_TRUE(c);
  EXPECT_EQ(c.value(), "-1 N");
}

TEST(LineReader, OverlongLineIsAnErrorAndTheReaderResynchronises) {
  Pty pty;
  auto s = openSerial(ptyOptions(pty.path));
  LineReader lines(*s, "\n", "\r", 32);
  pty.write(std::string(100, 'x'));
  auto a = lines.readLine(100);
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().code, Errc::kProtocol);
  pty.write(std::string(50, 'y') + "\r\nok\r\n");
  auto b = lines.readLine(100);
  ASSERT_TRUE(b) << b.error().describe();
  EXPECT_EQ(b.value(), "ok");
}

TEST(Serial, HangUpIsAnIoErrorNotATimeout) {
  Pty pty;
  auto s = openSerial(ptyOptions(pty.path));
  ::close(pty.master);
  pty.master = -1;
  std::uint8_t buf[8];
  auto t0 = std::chrono::steady_clock::now();
  auto r = s->readSome(buf, sizeof buf, 500);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kIo) << r.error().describe();
  EXPECT_LT(std::chrono::steady_clock::now() - t0,
            std::chrono::milliseconds(200));  // detected, not timed out
  auto w = s->writeText("?\r", 100);
  ASSERT_FALSE(w);
  EXPECT_EQ(w.error().code, Errc::kIo);
}

TEST(Serial, ReadTimesOutWithinItsBudget) {
  Pty pty;
  auto s = openSerial(ptyOptions(pty.path));
  std::uint8_t buf[8];
  auto t0 = std::chrono::steady_clock::now();
  auto r = s->readSome(buf, sizeof buf, 30);
  auto dt = std::chrono::steady_clock::now() - t0;
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, Errc::kTimeout);
  EXPECT_GE(dt, std::chrono::milliseconds(29));
  EXPECT_LT(dt, std::chrono::milliseconds(150));
}

TEST(HostPort, Parses) {
  std::string host;
  int port = 0;
  EXPECT_TRUE(parseHostPort("127.0.0.1:1502", host, port));
  EXPECT_EQ(host, "127.0.0.1");
  EXPECT_EQ(port, 1502);
  EXPECT_TRUE(parseHostPort("gateway.lab", host, port));
  EXPECT_EQ(port, 502);
  EXPECT_FALSE(parseHostPort(":80", host, port));
  EXPECT_FALSE(parseHostPort("h:0", host, port));
  EXPECT_FALSE(parseHostPort("h:99999", host, port));
  EXPECT_FALSE(parseHostPort("h:12a", host, port));
}

TEST(WordOrder, JoinsAndSplits) {
  std::uint16_t r[2];
  splitWords(0x12345678, WordOrder::kHighFirst, r);
  EXPECT_EQ(r[0], 0x1234);
  EXPECT_EQ(r[1], 0x5678);
  EXPECT_EQ(joinWords(r, WordOrder::kHighFirst), 0x12345678u);
  splitWords(0x12345678, WordOrder::kLowFirst, r);
  EXPECT_EQ(r[0], 0x5678);
  EXPECT_EQ(joinInt32(r, WordOrder::kLowFirst), 0x12345678);
}

#if defined(METABENCH_WITH_MODBUS)
ModbusOptions tcpOptions(const ModbusEmulator& e, int unit = 1) {
  ModbusOptions o;
  o.tcp = true;
  o.host = "127.0.0.1";
  o.port = e.port();
  o.unit = unit;
  o.response_timeout_ms = 250;
  o.byte_timeout_ms = 50;
  return o;
}

ModbusOptions rtuOptions(const ModbusEmulator& e, int unit = 1) {
  ModbusOptions o;
  o.tcp = false;
  o.serial.path = e.path();
  o.serial.baud = 115200;
  o.serial.parity = Parity::kEven;
  o.unit = unit;
  o.response_timeout_ms = 250;
  o.byte_timeout_ms = 50;
  return o;
}

class ModbusBoth : public ::testing::TestWithParam<bool> {
 protected:
  void SetUp() override {
    server = GetParam() ? ModbusEmulator::tcp(1) : ModbusEmulator::rtu(1);
    server->allow(0, 32);
  }
  ModbusOptions options(int unit = 1) {
    return GetParam() ? tcpOptions(*server, unit) : rtuOptions(*server, unit);
  }
  std::unique_ptr<ModbusEmulator> server;
};

TEST_P(ModbusBoth, ReadsAndWritesRegisters) {
  auto c = openModbus(options());
  server->set32(4, -123456);
  std::uint16_t r[2];
  ASSERT_TRUE(c->readHolding(4, 2, r));
  EXPECT_EQ(joinInt32(r, WordOrder::kHighFirst), -123456);
  ASSERT_TRUE(c->readInput(4, 2, r));
  ASSERT_TRUE(c->writeRegister(10, 0xBEEF));
  EXPECT_EQ(server->get(10), 0xBEEF);
  const std::uint16_t block[3] = {1, 2, 3};
  ASSERT_TRUE(c->writeRegisters(20, block, 3));
  EXPECT_EQ(server->get(22), 3);
}

TEST_P(ModbusBoth, ExceptionReplyIsAProtocolError) {
  auto c = openModbus(options());
  std::uint16_t r[2];
  auto s = c->readHolding(100, 2, r);  // outside the map
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, Errc::kProtocol);
  EXPECT_NE(s.error().detail.find("Illegal data address"), std::string::npos) << s.error().detail;
  server->faults().exception = 4;
  s = c->readHolding(0, 1, r);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, Errc::kProtocol);
  server->faults().exception = 0;
  EXPECT_TRUE(c->readHolding(0, 1, r));  // the link is still usable
}

TEST_P(ModbusBoth, NoReplyTimesOutWithinTheConfiguredTimeout) {
  auto c = openModbus(options());
  server->faults().no_reply = true;
  std::uint16_t r[1];
  auto t0 = std::chrono::steady_clock::now();
  auto s = c->readHolding(0, 1, r);
  auto dt = std::chrono::steady_clock::now() - t0;
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, Errc::kTimeout);
  EXPECT_LT(dt, std::chrono::milliseconds(700));
  server->faults().no_reply = false;
  EXPECT_TRUE(c->readHolding(0, 1, r)) << "recovers after the fault";
}

TEST_P(ModbusBoth, RequestsToAnotherUnitGetNoAnswer) {
  auto c = openModbus(options(7));
  std::uint16_t r[1];
  auto s = c->readHolding(0, 1, r);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, Errc::kTimeout);
}

TEST_P(ModbusBoth, ReplyFromAnotherUnitIsAProtocolError) {
  // libmodbus 3.1.6 alone would accept these replies: the client checks the unit id itself.
  auto c = openModbus(options());
  server->faults().wrong_unit = true;
  std::uint16_t r[1];
  auto s = c->readHolding(0, 1, r);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, Errc::kProtocol) << s.error().describe();
  server->faults().wrong_unit = false;
  EXPECT_TRUE(c->readHolding(0, 1, r));
}

INSTANTIATE_TEST_SUITE_P(TcpAndRtu, ModbusBoth, ::testing::Values(true, false),
                         [](const auto& info) { return info.param ? "Tcp" : "Rtu"; });

TEST(ModbusRtu, CrcErrorIsAProtocolError) {
  auto server = ModbusEmulator::rtu(1);
  auto c = openModbus(rtuOptions(*server));
  server->faults().bad_crc = true;
  std::uint16_t r[1];
  auto s = c->readHolding(0, 1, r);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, Errc::kProtocol) << s.error().describe();
  server->faults().bad_crc = false;
  EXPECT_TRUE(c->readHolding(0, 1, r));
}

TEST(ModbusTcp, DisconnectIsAnIoErrorAndReconnectWorks) {
  auto server = ModbusEmulator::tcp(1);
  auto c = openModbus(tcpOptions(*server));
  std::uint16_t r[1];
  ASSERT_TRUE(c->readHolding(0, 1, r));
  server->faults().drop_next = true;
  auto s = c->readHolding(0, 1, r);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, Errc::kIo) << s.error().describe();
  c = openModbus(tcpOptions(*server));  // reconnect = close + open
  EXPECT_TRUE(c->readHolding(0, 1, r));
}

TEST(ModbusTcp, RefusedConnectionIsASetupError) {
  int port;
  {
    auto server = ModbusEmulator::tcp(1);
    port = server->port();
  }
  ModbusOptions o;
  o.tcp = true;
  o.port = port;
  EXPECT_THROW(openModbus(o), DeviceSetupError);
}
#endif

}  // namespace
}  // namespace metabench::drivers::transport
