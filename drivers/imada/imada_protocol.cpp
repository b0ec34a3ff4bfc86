// Imada reply parsing.
#include "drivers/imada/imada_protocol.h"

#include <cctype>
#include <charconv>
#include <cmath>

namespace metabench::drivers::imada {

double newtonsPer(Unit unit, bool o_is_ozf) {
  switch (unit) {
    case Unit::kNewton:
      return 1.0;
    case Unit::kKgf:
      return 9.80665;
    case Unit::kLbfOrOzf:
      return o_is_ozf ? 4.4482216152605 / 16.0 : 4.4482216152605;
  }
  return 1.0;
}

Reply parseReply(std::string_view line) {
  Reply r;
  while (!line.empty() && (line.back() == '\r' || line.back() == '\n' || line.back() == ' '))
    line.remove_suffix(1);
  if (line == "R") {
    r.kind = Reply::Kind::kAck;
    return r;
  }
  if (line == "E") {
    r.kind = Reply::Kind::kRefused;
    return r;
  }
  if (line.size() < 5 || line.size() > 24) {
    r.problem = "length " + std::to_string(line.size()) + " is not a display-data reply";
    return r;
  }
  if (line[0] != '+' && line[0] != '-') {
    r.problem = "reply does not start with a sign";
    return r;
  }
  std::size_t i = 1, digits = 0, dots = 0;
  for (; i < line.size() && (std::isdigit(static_cast<unsigned char>(line[i])) || line[i] == '.'); ++i) {
    line[i] == '.' ? ++dots : ++digits;
  }
  if (digits == 0 || dots > 1 || line.size() - i != 3) {
    r.problem = "malformed number or trailer";
    return r;
  }
  double magnitude = 0;
  auto [p, ec] = std::from_chars(line.data() + 1, line.data() + i, magnitude);
  if (ec != std::errc() || p != line.data() + i || !std::isfinite(magnitude)) {
    r.problem = "bad number";
    return r;
  }
  Reading reading;
  reading.value = line[0] == '-' ? -magnitude : magnitude;
  switch (line[i]) {
    case 'N':
      reading.unit = Unit::kNewton;
      break;
    case 'K':
      reading.unit = Unit::kKgf;
      break;
    case 'O':
      reading.unit = Unit::kLbfOrOzf;
      break;
    default:
      r.problem = std::string("unknown unit letter '") + line[i] + "'";
      return r;
  }
  switch (line[i + 1]) {
    case 'T':
      reading.mode = Mode::kRealTime;
      break;
    case 'P':
      reading.mode = Mode::kPeak;
      break;
    default:
      r.problem = std::string("unknown mode letter '") + line[i + 1] + "'";
      return r;
  }
  switch (line[i + 2]) {
    case 'L':
      reading.judgement = Judgement::kLow;
      break;
    case 'O':
      reading.judgement = Judgement::kOk;
      break;
    case 'H':
      reading.judgement = Judgement::kHigh;
      break;
    case 'E':
      reading.judgement = Judgement::kOverload;
      break;
    default:
      r.problem = std::string("unknown judgement letter '") + line[i + 2] + "'";
      return r;
  }
  r.kind = Reply::Kind::kReading;
  r.reading = reading;
  return r;
}

}  // namespace metabench::drivers::imada
