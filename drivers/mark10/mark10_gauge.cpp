// Mark-10 gauge glue: open/verify, polled and streamed readings, tare, config.
#include "drivers/mark10/mark10_gauge.h"

#include <chrono>
#include <cmath>

#include "drivers/transport/options.h"

namespace metabench::drivers {

Mark10Gauge::Mark10Gauge(std::string role, Mark10Config config, sim::Clock& clock, Opener opener)
    : ForceGauge(std::move(role), "mark10"),
      config_(std::move(config)),
      clock_(clock),
      opener_(std::move(opener)) {}

double Mark10Gauge::maxRateHz() const {
  return config_.stream_per_s > 0 ? config_.stream_per_s : config_.max_rate_hz;
}

Status Mark10Gauge::send(std::string_view command) {
  return stream_->writeText(command, config_.timeout_ms);
}

void Mark10Gauge::doOpen() {
  stream_ = opener_();
  lines_ = std::make_unique<transport::LineReader>(*stream_, "\n", "\r", 64);
  streaming_ = false;
  rejected_ = 0;
  // A gauge left streaming by a previous program would flood the replies: stop it, then settle.
  auto check = [&](const Status& s, const char* what) {
    if (!s) throw DeviceSetupError(stream_->describe() + ": " + what + ": " + s.error().describe());
  };
  check(send(mark10::autoOutputCommand(0)), "cannot send AOUT0");
  check(send(mark10::kWithUnits), "cannot send FULL");
  check(send(mark10::unitCommand(config_.unit)), "cannot set unit");
  clock_.sleepFor(0.05);
  lines_->clear();
  // Verify the link: a reading must come back (setting commands are not acknowledged).
  check(send(mark10::kCurrentReading), "cannot send ?C");
  auto r = nextReading(config_.timeout_ms);
  if (!r) {
    throw DeviceSetupError(stream_->describe() + ": no valid reading in reply to ?C (" +
                           r.error().describe() +
                           "); check port, baud rate and that the gauge is a Mark-10 Series 4/5/7");
  }
  // Its serial number, for the calibration certificates: a gauge that does not know RS answers *10, or
  // nothing within the timeout; then the config's `serial` stands.
  if (send(mark10::kSerialNumber)) {
    auto line = lines_->readLine(config_.timeout_ms);
    if (line) {
      if (auto serial = mark10::parseSerialNumber(line.value())) setReportedSerial(*serial);
    }
  }
  if (config_.stream_per_s > 0) {
    auto s = startStreaming(config_.stream_per_s);
    check(s, "cannot start streaming");
  }
}

void Mark10Gauge::doClose() noexcept {
  if (stream_ && streaming_) (void)send(mark10::autoOutputCommand(0));
  lines_.reset();
  stream_.reset();
  streaming_ = false;
}

Result<ForceSample> Mark10Gauge::nextReading(int timeout_ms) {
  // Lines that do not parse (noise, a truncated line, an unknown unit) are skipped and counted until a
  // reading arrives or the time is up: a valid reply right behind noise is taken, and a late tail of
  // noise cannot be mistaken for the answer to the next query.
  using Steady = std::chrono::steady_clock;
  auto deadline = Steady::now() + std::chrono::milliseconds(timeout_ms);
  std::string problem;
  for (;;) {
    auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Steady::now()).count();
    if (left <= 0) {
      if (!problem.empty()) return DeviceError{Errc::kProtocol, problem};
      return DeviceError{Errc::kTimeout, "no reading within " + std::to_string(timeout_ms) + " ms"};
    }
    auto line = lines_->readLine(static_cast<int>(left));
    if (!line) {
      if (line.error().code == Errc::kProtocol) {
        ++rejected_;
        problem = line.error().detail;
        continue;
      }
      if (line.error().code == Errc::kTimeout && !problem.empty()) {
        return DeviceError{Errc::kProtocol,
                           problem + " (and no valid reading within " + std::to_string(timeout_ms) + " ms)"};
      }
      return line.error();
    }
    double now = clock_.now_s();
    mark10::Reply reply = mark10::parseReply(line.value());
    if (reply.kind == mark10::Reply::Kind::kError) {
      return DeviceError{Errc::kProtocol, "gauge answered " + mark10::describeError(reply.error_code)};
    }
    if (reply.kind == mark10::Reply::Kind::kInvalid) {
      ++rejected_;
      problem = "unparseable reply '" + line.value() + "': " + reply.problem;
      continue;
    }
    if (!reply.unit) {
      ++rejected_;
      return DeviceError{Errc::kProtocol, "reading '" + line.value() + "' has no unit (gauge in NUM format)"};
    }
    ForceSample sample;
    sample.force_n = reply.value * mark10::newtonsPer(*reply.unit);
    sample.overload = std::abs(sample.force_n) > config_.capacity_n;
    sample.t = {now, clock_.wall_ms()};
    return sample;
  }
}

Result<ForceSample> Mark10Gauge::read() {
  if (auto s = requireReady(); !s) return s.error();
  if (streaming_) {
    // The gauge streams at its own rate; a caller reading slower finds older lines queued. The current force
    // is the newest complete line: wait for one, then take every line that has already arrived.
    auto newest = nextReading(config_.timeout_ms);
    if (!newest) return newest;
    for (;;) {
      auto line = lines_->readLine(0);
      if (!line) break;  // nothing more has arrived (or a partial line: kept for the next read)
      mark10::Reply reply = mark10::parseReply(line.value());
      if (reply.kind != mark10::Reply::Kind::kReading || !reply.unit) {
        ++rejected_;
        continue;
      }
      ForceSample sample;
      sample.force_n = reply.value * mark10::newtonsPer(*reply.unit);
      sample.overload = std::abs(sample.force_n) > config_.capacity_n;
      sample.t = {clock_.now_s(), clock_.wall_ms()};
      newest = sample;
      ++skipped_;
    }
    return newest;
  }
  lines_->clear();  // a late reply to an earlier, timed-out query must not be taken for this one
  if (auto s = send(mark10::kCurrentReading); !s) return s.error();
  return nextReading(config_.timeout_ms);
}

Status Mark10Gauge::tare() {
  if (auto s = requireReady(); !s) return s;
  return send(mark10::kZero);
}

Status Mark10Gauge::startStreaming(int per_s) {
  if (!stream_) return DeviceError{Errc::kNotReady, "gauge is not open"};
  if (per_s <= 0 || per_s > 1000)
    return DeviceError{Errc::kOutOfRange, "AOUT rate must be 1..1000 per second"};
  if (auto s = send(mark10::autoOutputCommand(per_s)); !s) return s;
  streaming_ = true;
  return okStatus();
}

Status Mark10Gauge::stopStreaming() {
  if (!stream_) return DeviceError{Errc::kNotReady, "gauge is not open"};
  auto s = send(mark10::autoOutputCommand(0));
  streaming_ = false;
  clock_.sleepFor(0.02);
  lines_->clear();
  return s;
}

std::unique_ptr<Device> createMark10(const std::string& role, config::Section& o, const DriverContext& ctx) {
  Mark10Config c;
  c.serial = transport::readSerialOptions(o, 115200);
  c.capacity_n = o.number("capacity_n", c.capacity_n, 1e-3, 1e6);
  std::string unit = o.choice("unit", "N", {"N", "mN", "kN", "lbF", "ozF", "kgF", "gF"});
  c.unit = *mark10::parseUnit(unit);
  c.timeout_ms = static_cast<int>(o.integer("timeout_ms", c.timeout_ms, 10, 10000));
  c.stream_per_s = static_cast<int>(o.integer("stream_per_s", 0, 0, 1000));
  c.max_rate_hz = o.number("max_rate_hz", c.max_rate_hz, 0.1, 1000);
  auto serial = c.serial;
  return std::make_unique<Mark10Gauge>(role, c, ctx.clock,
                                       [serial] { return transport::openSerial(serial); });
}

}  // namespace metabench::drivers
