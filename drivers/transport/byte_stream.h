// The byte-stream transport seam: a bidirectional serial link with timeouts, and line framing on top of it.
// Drivers of line-oriented instruments (Mark-10, Imada, Zaber, GRBL) only ever see this interface.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "drivers/result.h"

namespace metabench::drivers::transport {

// A connected byte stream. Threads: one reader and one writer may run concurrently (stop() writes from
// another thread while the sampler reads); two concurrent writers must serialise themselves.
// Errors: kTimeout (nothing arrived / could not be written in time), kIo (the port failed or the peer hung
// up: an unplugged USB adapter, a closed pty master or TCP bridge).
class ByteStream {
 public:
  virtual ~ByteStream() = default;
  // Writes all bytes within timeout_ms.
  virtual Status write(const std::uint8_t* data, std::size_t size, int timeout_ms) = 0;
  // Waits up to timeout_ms for at least one byte, then returns what is available (1..max bytes).
  // A hung-up port returns kIo, never a silent 0 (libserialport reports a hang-up as a timeout).
  virtual Result<std::size_t> readSome(std::uint8_t* data, std::size_t max, int timeout_ms) = 0;
  // Discards unread input (stale replies before a command). Never throws.
  virtual void discardInput() noexcept = 0;
  // A human-readable description, e.g. "/dev/ttyUSB0 (libserialport, 115200 8N1)".
  virtual std::string describe() const = 0;

  Status writeText(std::string_view text, int timeout_ms) {
    return write(reinterpret_cast<const std::uint8_t*>(text.data()), text.size(), timeout_ms);
  }
};

enum class Parity { kNone, kEven, kOdd };

// Options of a serial port. Pseudo-terminals (device servers, socat bridges) ignore baud and framing.
struct SerialOptions {
  std::string path;  // /dev/ttyUSB0, /dev/serial/by-id/..., /dev/pts/3
  int baud = 115200;
  int data_bits = 8;
  Parity parity = Parity::kNone;
  int stop_bits = 1;
  bool rts_cts = false;   // hardware flow control
  bool exclusive = true;  // TIOCEXCL so a second process cannot open the same port
  // kAuto: libserialport for real ttys, termios for ptys. The others force one path (tests, odd adapters).
  enum class Backend { kAuto, kLibserialport, kTermios } backend = Backend::kAuto;
};

// Opens a serial port: libserialport for real ttys, a termios path for ptys (libserialport 0.1.1 refuses
// them). Throws DeviceSetupError naming the port and the reason. Defined only with METABENCH_WITH_SERIAL
// (the termios path is always available).
std::unique_ptr<ByteStream> openSerial(const SerialOptions& options);

// True when `path` resolves to a pseudo-terminal slave (/dev/pts/N).
bool isPseudoTerminal(const std::string& path);

// Line framing over a ByteStream. Keeps the bytes after a line for the next call, so a reply split over
// several reads or two replies in one read both frame correctly. Not thread-safe (one reader).
class LineReader {
 public:
  // `terminators`: bytes that end a line (e.g. "\n" or "\r"); other control bytes listed in `ignore`
  // (e.g. "\r" when lines end in CR LF) are dropped. Lines longer than max_line are an error (kProtocol)
  // and the rest of that line is discarded, so the next call resynchronises.
  LineReader(ByteStream& stream, std::string terminators, std::string ignore, std::size_t max_line = 256);

  // Next complete line without its terminator. Empty lines are skipped. Errors: kTimeout when no full
  // line arrives within timeout_ms (a partial line is kept, not lost), kProtocol for an overlong line,
  // kIo from the stream.
  Result<std::string> readLine(int timeout_ms);
  // Drops buffered bytes and unread input.
  void clear() noexcept;
  // Bytes currently buffered after the last returned line (tests, diagnostics).
  std::size_t buffered() const { return buffer_.size(); }

 private:
  ByteStream& stream_;
  std::string terminators_;
  std::string ignore_;
  std::size_t max_line_;
  std::string buffer_;
  bool discarding_ = false;  // inside an overlong line: drop until the next terminator
};

}  // namespace metabench::drivers::transport
