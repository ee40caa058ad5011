// protocol::read_jsonl (JSON Lines recordings replayed or processed) and
// protocol::decode_kinematics (one kinematics line, as pigstream-record reads it).
#include "fuzz.hpp"

#include "pigstream/protocol/jsonl.hpp"

#include <string>

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text = fuzz::text(data, size);
  std::size_t truncated = 0;
  auto tolerant = protocol::read_jsonl(text, {}, &truncated);
  auto strict = protocol::read_jsonl(text);
  fuzz::check(!strict.ok() || tolerant.ok(),
              "what the strict reader takes, the tolerant one takes");
  (void)protocol::read_jsonl(text, protocol::JsonlOptions{.markers = false, .kinematics = true});
  protocol::KinematicsMessage k;
  if (protocol::decode_kinematics(text, k).ok()) {
    std::string out;
    protocol::encode_kinematics(k.subject, k.kinematics, k.latency_us, {}, out);
    fuzz::check(!out.empty(), "a decoded kinematics message encodes");
  }
  return 0;
}
