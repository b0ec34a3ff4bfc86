// Modbus weighing-indicator glue.
#include "drivers/modbus_indicator/indicator_gauge.h"

#include <cmath>

#include "drivers/transport/options.h"

namespace metabench::drivers {

IndicatorGauge::IndicatorGauge(std::string role, IndicatorConfig config, sim::Clock& clock, Opener opener)
    : ForceGauge(std::move(role), "modbus-indicator"),
      config_(std::move(config)),
      clock_(clock),
      opener_(std::move(opener)) {}

void IndicatorGauge::doOpen() {
  client_ = opener_();
  software_tare_n_ = 0;
  auto r = readNewtons();
  if (!r) {
    std::string why = r.error().describe();
    client_.reset();
    throw DeviceSetupError("indicator: cannot read the weight register (" + why + ")");
  }
}

void IndicatorGauge::doClose() noexcept {
  client_.reset();
}

Result<double> IndicatorGauge::readNewtons() {
  std::uint16_t regs[2] = {0, 0};
  int n = indicator::registerCount(config_.map.format);
  Status s = config_.map.table == indicator::Table::kHolding
                 ? client_->readHolding(config_.map.weight_address, n, regs)
                 : client_->readInput(config_.map.weight_address, n, regs);
  if (!s) return s.error();
  double raw = indicator::decode(regs, config_.map.format, config_.map.word_order);
  if (!std::isfinite(raw)) return DeviceError{Errc::kProtocol, "weight register holds a non-finite value"};
  return raw * config_.newtons_per_count * (config_.compression_positive ? 1.0 : -1.0);
}

Result<ForceSample> IndicatorGauge::read() {
  if (auto s = requireReady(); !s) return s.error();
  auto f = readNewtons();
  if (!f) return f.error();
  ForceSample sample;
  sample.force_n = f.value() - software_tare_n_;
  sample.overload = std::abs(sample.force_n) > config_.capacity_n;
  sample.t = {clock_.now_s(), clock_.wall_ms()};
  return sample;
}

Status IndicatorGauge::tare() {
  if (auto s = requireReady(); !s) return s;
  if (config_.map.command_address < 0) {
    auto f = readNewtons();
    if (!f) return f.error();
    software_tare_n_ = f.value();
    return okStatus();
  }
  return client_->writeRegister(config_.map.command_address, config_.map.tare_command);
}

std::unique_ptr<Device> createModbusIndicator(const std::string& role, config::Section& o,
                                              const DriverContext& ctx) {
  IndicatorConfig c;
  c.modbus = transport::readModbusOptions(o, 9600, transport::Parity::kNone);
  std::string preset = o.choice("map", "custom", {"custom", "laumas-w100", "hardy-hi6200"});
  c.map = *indicator::preset(preset);
  std::string table = o.choice("table", c.map.table == indicator::Table::kHolding ? "holding" : "input",
                               {"holding", "input"});
  c.map.table = table == "holding" ? indicator::Table::kHolding : indicator::Table::kInput;
  c.map.weight_address = static_cast<int>(o.integer("weight_register", c.map.weight_address, 0, 65534));
  std::string fmt = o.choice("format", "", {"", "int16", "uint16", "int32", "uint32", "float32"});
  if (!fmt.empty()) c.map.format = *indicator::parseFormat(fmt);
  std::string order = o.choice(
      "word_order", c.map.word_order == transport::WordOrder::kHighFirst ? "high-first" : "low-first",
      {"high-first", "low-first"});
  c.map.word_order =
      order == "high-first" ? transport::WordOrder::kHighFirst : transport::WordOrder::kLowFirst;
  c.map.command_address = static_cast<int>(o.integer("tare_register", c.map.command_address, -1, 65535));
  c.map.tare_command = static_cast<std::uint16_t>(o.integer("tare_value", c.map.tare_command, 0, 65535));
  c.newtons_per_count = o.number("newtons_per_count", 1.0, -1e6, 1e6);
  if (c.newtons_per_count == 0) throw o.error("newtons_per_count", "must not be zero");
  c.compression_positive = o.boolean("compression_positive", true);
  c.capacity_n = o.number("capacity_n", c.capacity_n, 1e-3, 1e7);
  c.max_rate_hz = o.number("max_rate_hz", c.max_rate_hz, 0.1, 10000);
  auto m = c.modbus;
  return std::make_unique<IndicatorGauge>(role, c, ctx.clock, [m] { return transport::openModbus(m); });
}

}  // namespace metabench::drivers
