// Line framing over a byte stream: partial lines kept across reads, overlong lines rejected and skipped.
#include <chrono>

#include "drivers/transport/byte_stream.h"

namespace metabench::drivers::transport {

LineReader::LineReader(ByteStream& stream, std::string terminators, std::string ignore, std::size_t max_line)
    : stream_(stream),
      terminators_(std::move(terminators)),
      ignore_(std::move(ignore)),
      max_line_(max_line) {}

void LineReader::clear() noexcept {
  buffer_.clear();
  discarding_ = false;
  stream_.discardInput();
}

Result<std::string> LineReader::readLine(int timeout_ms) {
  using Clock = std::chrono::steady_clock;
  auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  std::size_t scanned = 0;
  bool polled = false;
  for (;;) {
    // Frame what is buffered.
    while (scanned < buffer_.size()) {
      char c = buffer_[scanned];
      if (terminators_.find(c) == std::string::npos) {
        ++scanned;
        continue;
      }
      std::string line = buffer_.substr(0, scanned);
      buffer_.erase(0, scanned + 1);
      scanned = 0;
      if (discarding_) {  // the tail of an overlong line
        discarding_ = false;
        continue;
      }
      std::string clean;
      clean.reserve(line.size());
      for (char ch : line) {
        if (ignore_.find(ch) == std::string::npos) clean.push_back(ch);
      }
      if (!clean.empty()) return clean;
    }
    if (buffer_.size() > max_line_ && discarding_) {  // still inside the overlong line
      buffer_.clear();
      scanned = 0;
    } else if (buffer_.size() > max_line_) {
      std::size_t dropped = buffer_.size();
      buffer_.clear();
      scanned = 0;
      discarding_ = true;
      return DeviceError{Errc::kProtocol, "line longer than " + std::to_string(max_line_) + " bytes (" +
                                              std::to_string(dropped) + " bytes without terminator dropped)"};
    }
    auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (left <= 0) {
      // timeout 0 still takes what has already arrived: one read that does not wait.
      if (timeout_ms == 0 && !polled) {
        polled = true;
        left = 0;
      } else {
        return DeviceError{Errc::kTimeout, "no complete line within " + std::to_string(timeout_ms) + " ms" +
                                               (buffer_.empty() ? "" : " (partial: '" + buffer_ + "')")};
      }
    }
    std::uint8_t chunk[512];
    auto n = stream_.readSome(chunk, sizeof chunk, static_cast<int>(left));
    if (!n) {
      if (n.error().code == Errc::kTimeout) {
        return DeviceError{Errc::kTimeout, "no complete line within " + std::to_string(timeout_ms) + " ms" +
                                               (buffer_.empty() ? "" : " (partial: '" + buffer_ + "')")};
      }
      return n.error();
    }
    buffer_.append(reinterpret_cast<const char*>(chunk), n.value());
  }
}

}  // namespace metabench::drivers::transport
