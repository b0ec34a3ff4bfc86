// Typed config readers for transport options, shared by every driver's factory (one set of key names).
#pragma once

#include "config/section.h"
#include "drivers/transport/byte_stream.h"
#include "drivers/transport/register_client.h"

namespace metabench::drivers::transport {

// Keys: port (required), baud, data_bits, parity ("none"|"even"|"odd"), stop_bits, rts_cts,
// serial_backend ("auto": libserialport for real ttys, termios for ptys; or force one).
SerialOptions readSerialOptions(config::Section& options, int default_baud,
                                Parity default_parity = Parity::kNone);

// Keys: address = "HOST:PORT" (TCP) or port = "/dev/..." (RTU, with the serial keys above), unit,
// response_timeout_ms, byte_timeout_ms, rs485. Exactly one of address/port.
ModbusOptions readModbusOptions(config::Section& options, int default_baud, Parity default_parity);

}  // namespace metabench::drivers::transport
