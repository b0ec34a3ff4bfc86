// Driver micro-benchmarks: protocol parse cost per line, and the Modbus TCP poll loop through the driver
// against raw libmodbus calls on the same loopback server.
#include <benchmark/benchmark.h>

#include "drivers/grbl/grbl_protocol.h"
#include "drivers/mark10/mark10_protocol.h"
#include "drivers/zaber/zaber_protocol.h"
#include "sim/clock.h"
#include "tests/drivers/fixtures.h"
#if defined(METABENCH_WITH_MODBUS)
#include <modbus/modbus.h>

#include "drivers/modbus_indicator/indicator_gauge.h"
#include "drivers/oriental_az/az_stage.h"
#include "tests/drivers/emulators/az_emulator.h"
#include "tests/drivers/emulators/indicator_emulator.h"
#endif

namespace {

using namespace metabench;

void BM_Mark10ParseReading(benchmark::State& state) {
  const char* lines[] = {"-18.78 lbF", "4.285 N", "123.456 N", "0.002 kN"};
  std::size_t i = 0;
  for (auto _ : state) {
    auto r = drivers::mark10::parseReply(lines[i++ & 3]);
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Mark10ParseReading);

void BM_ZaberParseReply(benchmark::State& state) {
  for (auto _ : state) {
    auto r = drivers::zaber::parseMessage("@01 1 42 OK BUSY -- 123456", true, false);
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ZaberParseReply);

void BM_GrblParseStatus(benchmark::State& state) {
  for (auto _ : state) {
    auto r = drivers::grbl::parseLine("<Jog|MPos:12.345,0.000,0.000|FS:600,0>");
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_GrblParseStatus);

#if defined(METABENCH_WITH_MODBUS)
// One poll = one FC03 read of the 32-bit weight, decoded and scaled (IndicatorGauge::read()).
void BM_ModbusTcpPollDriver(benchmark::State& state) {
  sim::RealClock clock;
  metabench::testing::IndicatorEmulator emu(true, 100);
  emu.setForceN(5);
  auto g = metabench::testing::makeDevice<drivers::IndicatorGauge>(
      "modbus-indicator",
      "address = " + metabench::testing::quoted(emu.server().address()) + "\nmap = \"laumas-w100\"\n", clock);
  g->open();
  for (auto _ : state) {
    auto r = g->read();
    if (!r) state.SkipWithError(r.error().describe().c_str());
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ModbusTcpPollDriver)->UseRealTime();

// The same poll with plain modbus_read_registers on the same server (the baseline).
void BM_ModbusTcpPollRawLibmodbus(benchmark::State& state) {
  metabench::testing::IndicatorEmulator emu(true, 100);
  emu.setForceN(5);
  modbus_t* ctx = modbus_new_tcp("127.0.0.1", emu.server().port());
  modbus_set_slave(ctx, 1);
  if (modbus_connect(ctx) != 0) {
    state.SkipWithError("connect failed");
    return;
  }
  std::uint16_t regs[2];
  for (auto _ : state) {
    int rc = modbus_read_registers(ctx, 7, 2, regs);
    if (rc != 2) state.SkipWithError("read failed");
    benchmark::DoNotOptimize(regs);
  }
  modbus_close(ctx);
  modbus_free(ctx);
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ModbusTcpPollRawLibmodbus)->UseRealTime();

// A stage status poll on the AZ: output status + alarm (one FC03 of 4) and feedback position (FC03 of 2).
void BM_ModbusTcpAzStatus(benchmark::State& state) {
  sim::RealClock clock;
  metabench::testing::AzEmulator emu(true);
  auto s = metabench::testing::makeDevice<drivers::AzStage>(
      "oriental-az",
      "address = " + metabench::testing::quoted(emu.server().address()) + "\nsteps_per_mm = 1000\n", clock);
  s->open();
  for (auto _ : state) {
    auto r = s->status();
    if (!r) state.SkipWithError(r.error().describe().c_str());
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_ModbusTcpAzStatus)->UseRealTime();
#endif

}  // namespace

BENCHMARK_MAIN();
