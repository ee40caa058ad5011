// The server's --ports-file (docs/server.md): the four ports it listens on, one JSON
// object, written by the server once every listener is open and read by the clients'
// --ports-file and the tests. Pure functions over text; thread-safe.
#pragma once

#include "pigstream/core/status.hpp"

#include <cstdint>
#include <string>
#include <string_view>

namespace pigstream::protocol {

struct Ports {
  std::uint16_t ingest_udp = 9870, ingest_tcp = 9871, subscribe_tcp = 9872, http = 9873;
};

// {"ingest_udp":N,"ingest_tcp":N,"subscribe_tcp":N,"http":N} and a newline.
std::string encode_ports(const Ports& p);
// A key absent from the object keeps its default. InvalidArgument ("not a JSON object",
// "bad \"http\"") otherwise; `where` (the file name) starts the message.
core::Result<Ports> decode_ports(std::string_view text, std::string_view where);

}  // namespace pigstream::protocol
