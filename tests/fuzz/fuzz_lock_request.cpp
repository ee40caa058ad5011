// protocol::decode_lock_request (body of POST /api/subjects/{name}/calibration/lock).
#include "fuzz.hpp"

#include "pigstream/protocol/control_api.hpp"

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto force = protocol::decode_lock_request(fuzz::text(data, size));
  if (!force.ok()) fuzz::check(!force.status().message().empty(), "a refusal says why");
  return 0;
}
