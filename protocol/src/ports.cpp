#include "pigstream/protocol/ports.hpp"

#include <nlohmann/json.hpp>

#include <utility>

namespace pigstream::protocol {

std::string encode_ports(const Ports& p) {
  return "{\"ingest_udp\":" + std::to_string(p.ingest_udp) +
         ",\"ingest_tcp\":" + std::to_string(p.ingest_tcp) +
         ",\"subscribe_tcp\":" + std::to_string(p.subscribe_tcp) +
         ",\"http\":" + std::to_string(p.http) + "}\n";
}

core::Result<Ports> decode_ports(std::string_view text, std::string_view where) {
  const auto j = nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  const std::string file = "ports file '" + std::string(where) + "'";
  if (!j.is_object()) return core::Status::InvalidArgument(file + " is not a JSON object");
  Ports p;
  for (auto [key, field] :
       {std::pair{"ingest_udp", &p.ingest_udp}, std::pair{"ingest_tcp", &p.ingest_tcp},
        std::pair{"subscribe_tcp", &p.subscribe_tcp}, std::pair{"http", &p.http}}) {
    const auto it = j.find(key);
    if (it == j.end()) continue;
    if (!it->is_number_unsigned() || it->get<unsigned>() > 65535) {
      return core::Status::InvalidArgument(file + ": bad \"" + key + "\"");
    }
    *field = static_cast<std::uint16_t>(it->get<unsigned>());
  }
  return p;
}

}  // namespace pigstream::protocol
