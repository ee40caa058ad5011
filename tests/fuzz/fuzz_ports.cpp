// protocol::decode_ports (the --ports-file the clients read).
#include "fuzz.hpp"

#include "pigstream/protocol/ports.hpp"

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto ports = protocol::decode_ports(fuzz::text(data, size), "ports.json");
  if (ports.ok()) {
    auto again = protocol::decode_ports(protocol::encode_ports(*ports), "ports.json");
    fuzz::check(
        again.ok() && again->http == ports->http && again->ingest_udp == ports->ingest_udp &&
            again->ingest_tcp == ports->ingest_tcp && again->subscribe_tcp == ports->subscribe_tcp,
        "ports round trip");
  }
  return 0;
}
