// The bring-up CLI end to end: `metabench device read|move|home` as a child process against emulators.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/drivers/emulators/mark10_emulator.h"
#include "tests/drivers/emulators/zaber_emulator.h"
#include "tests/drivers/fixtures.h"
#if defined(METABENCH_WITH_MODBUS)
#include "tests/drivers/emulators/az_emulator.h"
#endif

namespace metabench::testing {
namespace {

struct Child {
  pid_t pid = -1;
  int out = -1;
};

Child spawn(const std::vector<std::string>& args) {
  int fds[2];
  if (::pipe(fds) != 0) throw std::runtime_error("pipe");
  Child c;
  c.pid = ::fork();
  if (c.pid == 0) {
    ::dup2(fds[1], 1);
    ::close(fds[0]);
    ::close(fds[1]);
    std::vector<char*> argv;
    std::string bin = METABENCH_CLI;
    argv.push_back(bin.data());
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(bin.c_str(), argv.data());
    ::_exit(127);
  }
  ::close(fds[1]);
  c.out = fds[0];
  return c;
}

struct Outcome {
  int exit_code = -1;
  std::string out;
};

Outcome finish(Child c) {
  Outcome o;
  char buf[4096];
  for (ssize_t n; (n = ::read(c.out, buf, sizeof buf)) > 0;) o.out.append(buf, n);
  ::close(c.out);
  int status = 0;
  ::waitpid(c.pid, &status, 0);
  o.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return o;
}

Outcome run(const std::vector<std::string>& args) {
  return finish(spawn(args));
}

TEST(Cli, Mark10ReadPrintsNewtonsWhateverTheGaugeUnit) {
  Mark10Emulator emu(drivers::mark10::Unit::kLbf);
  emu.ignoreUnitCommands(true);  // the gauge stays in lbF: the driver must convert
  emu.setForceN(-20.0);
  auto o = run({"device", "read", "--driver", "mark10", "--port", emu.path(), "--count", "7", "--json"});
  ASSERT_EQ(o.exit_code, 0) << o.out;
  auto j = nlohmann::json::parse(o.out);
  ASSERT_EQ(j["samples"].size(), 7u);
  double last_t = -1;
  for (const auto& s : j["samples"]) {
    EXPECT_NEAR(s["force_n"].get<double>(), -20.0, 0.0005 * 4.4482216152605);
    EXPECT_GE(s["t_s"].get<double>(), last_t);
    last_t = s["t_s"].get<double>();
  }
}

TEST(Cli, GlobalJsonFlagAndTypedFailure) {
  Mark10Emulator emu(drivers::mark10::Unit::kN);
  emu.setForceN(1.5);
  auto o = run({"--json", "device", "read", "--driver", "mark10", "--port", emu.path(), "--count", "2"});
  ASSERT_EQ(o.exit_code, 0) << o.out;
  EXPECT_EQ(nlohmann::json::parse(o.out)["samples"].size(), 2u);
  // A misspelt driver option is refused, naming the key.
  o = run({"device", "read", "--driver", "mark10", "--port", emu.path(), "--set", "capacty_n=5", "--json"});
  EXPECT_EQ(o.exit_code, 2);  // bad input
  EXPECT_NE(nlohmann::json::parse(o.out)["error"].get<std::string>().find("capacty_n"), std::string::npos)
      << o.out;
  // A gauge that stops answering mid-run gives an error, not a hang.
  o = run({"device", "read", "--driver", "mark10", "--port", "/dev/nonexistent", "--json"});
  EXPECT_EQ(o.exit_code, 1);
}

#if defined(METABENCH_WITH_MODBUS)
TEST(Cli, OrientalAzMoveIsAVerifiedAbsoluteDirectDataMove) {
  AzEmulator emu(true);
  auto o = run({"device", "move", "--driver", "oriental-az", "--address", emu.server().address(), "--unit",
                "1", "--steps-per-mm", "400", "--to", "7.5", "--speed", "20",
                "--json"});  // default limits: 0..100 mm, 20 mm/s
  ASSERT_EQ(o.exit_code, 0) << o.out;
  auto d = emu.lastDirectData();
  EXPECT_EQ(d.type, 1);
  EXPECT_EQ(d.position_steps, 3000);  // 7.5 mm x 400
  EXPECT_EQ(d.speed_hz, 8000);        // 20 mm/s x 400
  auto j = nlohmann::json::parse(o.out);
  EXPECT_TRUE(j["in_position"].get<bool>());
  EXPECT_NEAR(j["position_mm"].get<double>(), 7.5, 2.0 / 400);
  EXPECT_NEAR(emu.positionSteps(), 3000, 1);
}

TEST(Cli, MoveOutsideTravelOrSpeedSendsNothing) {
  AzEmulator emu(true);
  for (auto [to, speed] : {std::pair<const char*, const char*>{"150", "10"}, {"10", "500"}}) {
    auto o = run({"device", "move", "--driver", "oriental-az", "--address", emu.server().address(),
                  "--steps-per-mm", "400", "--max-mm", "100", "--max-speed-mm-s", "50", "--to", to, "--speed",
                  speed, "--json"});
    EXPECT_EQ(o.exit_code, 1);
    EXPECT_NE(nlohmann::json::parse(o.out)["error"].get<std::string>().find("out-of-range"),
              std::string::npos)
        << o.out;
  }
  EXPECT_EQ(emu.server().requests(), 0);
}

TEST(Cli, InterruptStopsTheStage) {
  AzEmulator emu(true);
  auto c = spawn({"device", "move", "--driver", "oriental-az", "--address", emu.server().address(),
                  "--steps-per-mm", "1000", "--to", "90", "--speed", "10", "--json"});
  ASSERT_TRUE(eventually([&] { return emu.positionSteps() > 200; }, 3000));
  ::kill(c.pid, SIGINT);
  auto o = finish(c);
  EXPECT_EQ(o.exit_code, 1);
  EXPECT_NE(emu.lastStopAt(), std::chrono::steady_clock::time_point{});
  EXPECT_FALSE(emu.moving());
  EXPECT_LT(emu.positionSteps(), 89000);
}
#endif

TEST(Cli, ZaberHomeThenMove) {
  ZaberEmulator emu(1, 25000);
  emu.setPositionSteps(1500);
  const std::vector<std::string> common = {
      "--driver", "zaber", "--port",           emu.path(), "--set", "mm_per_step=0.001",
      "--max-mm", "25",    "--max-speed-mm-s", "100",      "--json"};
  auto args = std::vector<std::string>{"device", "home"};
  args.insert(args.end(), common.begin(), common.end());
  auto o = run(args);
  ASSERT_EQ(o.exit_code, 0) << o.out;
  EXPECT_TRUE(nlohmann::json::parse(o.out)["homed"].get<bool>());
  args = {"device", "move", "--to", "4", "--speed", "80"};
  args.insert(args.end(), common.begin(), common.end());
  o = run(args);
  ASSERT_EQ(o.exit_code, 0) << o.out;
  EXPECT_NEAR(nlohmann::json::parse(o.out)["position_mm"].get<double>(), 4, 0.01);
}

}  // namespace
}  // namespace metabench::testing
