// Imada gauge glue.
#include "drivers/imada/imada_gauge.h"

#include <chrono>
#include <cmath>

#include "drivers/transport/options.h"

namespace metabench::drivers {

ImadaGauge::ImadaGauge(std::string role, ImadaConfig config, sim::Clock& clock, Opener opener)
    : ForceGauge(std::move(role), "imada"),
      config_(std::move(config)),
      clock_(clock),
      opener_(std::move(opener)) {}

Result<imada::Reply> ImadaGauge::transact(std::string_view command) {
  lines_->clear();
  if (auto s = stream_->writeText(command, config_.timeout_ms); !s) return s.error();
  // Unparseable lines (the power-up banner, noise) are skipped until a reply or the deadline.
  using Steady = std::chrono::steady_clock;
  auto deadline = Steady::now() + std::chrono::milliseconds(config_.timeout_ms);
  std::string problem;
  for (;;) {
    auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Steady::now()).count();
    if (left <= 0) break;
    auto line = lines_->readLine(static_cast<int>(left));
    if (!line) {
      if (line.error().code == Errc::kProtocol) {
        problem = line.error().detail;
        continue;
      }
      if (line.error().code == Errc::kTimeout) break;
      return line.error();
    }
    imada::Reply reply = imada::parseReply(line.value());
    if (reply.kind != imada::Reply::Kind::kInvalid) return reply;
    problem = "unparseable reply '" + line.value() + "': " + reply.problem;
  }
  if (!problem.empty()) return DeviceError{Errc::kProtocol, problem};
  return DeviceError{Errc::kTimeout, "no reply to " + std::string(command.substr(0, command.size() - 1)) +
                                         " within " + std::to_string(config_.timeout_ms) + " ms"};
}

void ImadaGauge::doOpen() {
  stream_ = opener_();
  // Replies end in CR only; LF (from a terminal server) is ignored.
  lines_ = std::make_unique<transport::LineReader>(*stream_, "\r", "\n", 48);
  clock_.sleepFor(0.05);  // the "Gauge Started." banner, if any, is discarded by the first transaction
  for (std::string_view cmd : {imada::kRealTimeMode, imada::kUnitNewton}) {
    auto r = transact(cmd);
    if (!r || r.value().kind != imada::Reply::Kind::kAck) {
      throw DeviceSetupError(stream_->describe() + ": command " + std::string(cmd.substr(0, cmd.size() - 1)) +
                             " not acknowledged (" + (r ? "refused" : r.error().describe()) +
                             "); check port, baud (19200 RS-232, 256000 USB) and cable");
    }
  }
  auto r = transact(imada::kReadDisplay);
  if (!r || r.value().kind != imada::Reply::Kind::kReading) {
    throw DeviceSetupError(stream_->describe() + ": no display data in reply to D (" +
                           (r ? "unexpected reply" : r.error().describe()) + ")");
  }
}

void ImadaGauge::doClose() noexcept {
  lines_.reset();
  stream_.reset();
}

Result<ForceSample> ImadaGauge::read() {
  if (auto s = requireReady(); !s) return s.error();
  auto r = transact(imada::kReadDisplay);
  if (!r) return r.error();
  if (r.value().kind != imada::Reply::Kind::kReading) {
    return DeviceError{Errc::kProtocol, "gauge refused D or acknowledged instead of sending data"};
  }
  const imada::Reading& reading = r.value().reading;
  if (reading.mode != imada::Mode::kRealTime) {
    return DeviceError{Errc::kProtocol, "gauge is in peak mode (its display holds the peak, not the force)"};
  }
  ForceSample sample;
  sample.force_n = reading.value * imada::newtonsPer(reading.unit, config_.o_is_ozf) *
                   (config_.compression_positive ? 1.0 : -1.0);
  sample.overload =
      reading.judgement == imada::Judgement::kOverload || std::abs(sample.force_n) > config_.capacity_n;
  sample.t = {clock_.now_s(), clock_.wall_ms()};
  return sample;
}

Status ImadaGauge::tare() {
  if (auto s = requireReady(); !s) return s;
  auto r = transact(imada::kZero);
  if (!r) return r.error();
  if (r.value().kind != imada::Reply::Kind::kAck) return DeviceError{Errc::kFault, "gauge refused Z (zero)"};
  return okStatus();
}

std::unique_ptr<Device> createImada(const std::string& role, config::Section& o, const DriverContext& ctx) {
  ImadaConfig c;
  c.serial = transport::readSerialOptions(o, 19200);
  c.capacity_n = o.number("capacity_n", c.capacity_n, 1e-3, 1e6);
  c.timeout_ms = static_cast<int>(o.integer("timeout_ms", c.timeout_ms, 10, 10000));
  c.o_is_ozf = o.boolean("o_is_ozf", false);
  c.compression_positive = o.boolean("compression_positive", true);
  c.max_rate_hz = o.number("max_rate_hz", c.max_rate_hz, 0.1, 1000);
  auto serial = c.serial;
  return std::make_unique<ImadaGauge>(role, c, ctx.clock, [serial] { return transport::openSerial(serial); });
}

}  // namespace metabench::drivers
