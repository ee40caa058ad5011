// protocol::decode_subscribe (the first line of a TCP subscriber, the first /ws message).
// Property: an accepted request can be answered (encode_subscribed) with one JSON line.
#include "fuzz.hpp"

#include "pigstream/protocol/messages.hpp"

#include <string>

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  protocol::SubscribeRequest req;
  if (protocol::decode_subscribe(fuzz::text(data, size), req).ok()) {
    std::string out;
    protocol::encode_subscribed(req, out);
    fuzz::check(!out.empty() && out.front() == '{' && out.find('\n') == std::string::npos,
                "the subscribed answer is one JSON object on one line");
    fuzz::check(req.max_rate_hz >= 0, "max_rate_hz is not negative");
  }
  return 0;
}
