// protocol::decode_subject_update (body of PUT /api/subjects/{name}/measurements). Property:
// an accepted update, encoded as the clients send it, decodes to the same update.
#include "fuzz.hpp"

#include "pigstream/protocol/messages.hpp"

#include <string>

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto update = protocol::decode_subject_update(fuzz::text(data, size));
  if (!update.ok()) return 0;
  core::SubjectConfig cfg;
  core::InputConvention conv;
  update->apply(cfg);
  update->apply(conv);
  std::string once;
  protocol::encode_subject_update(*update, once);
  auto again = protocol::decode_subject_update(once);
  fuzz::check(again.ok(), "an accepted update encoded again is accepted");
  std::string twice;
  protocol::encode_subject_update(*again, twice);
  fuzz::check(once == twice, "an accepted update round-trips through its encoding");
  return 0;
}
