// protocol::parse_vsk (Vicon subject files given to pigstream-replay/-process --vsk).
#include "fuzz.hpp"

#include "pigstream/protocol/vsk.hpp"

#include <cmath>

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto vsk = protocol::parse_vsk(fuzz::text(data, size));
  if (!vsk.ok()) return 0;
  for (const auto& m : vsk->measurements.mm) {
    fuzz::check(!m || std::isfinite(*m), "measurements are finite or absent");
  }
  return 0;
}
