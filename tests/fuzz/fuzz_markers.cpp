// protocol::decode_markers (UDP datagrams and TCP lines of marker frames). Property: a frame
// it accepts, encoded again (as pigstream-replay sends it), decodes to the same frame.
#include "fuzz.hpp"

#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/labels.hpp"
#include "pigstream/protocol/messages.hpp"

#include <string>

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes = fuzz::text(data, size);
  static protocol::MarkerMessage msg;  // storage reused from input to input, as the server does
  const core::Status st = protocol::decode_markers(bytes, msg);
  if (!st.ok()) {
    (void)protocol::name(protocol::error_kind(st));
  } else {
    std::string line;
    protocol::encode_markers(msg.subject, msg.frame, line);
    protocol::MarkerMessage back;
    fuzz::check(protocol::decode_markers(line, back).ok(),
                "an accepted frame encoded again decodes");
    fuzz::check(back.subject == msg.subject, "subject round trip");
    fuzz::check(back.frame.frame == msg.frame.frame, "frame number round trip");
    fuzz::check(back.frame.time == msg.frame.time, "time round trip");
    fuzz::check(back.frame.present == msg.frame.present, "occlusion round trip");
    for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
      if (msg.frame.present.test(i)) {
        fuzz::check(msg.frame.p_lab[i].allFinite(), "present markers are finite");
        fuzz::check(back.frame.p_lab[i] == msg.frame.p_lab[i], "marker position round trip");
      }
    }
  }
  // With a label map (replays of other labellings), as pigstream-replay --map decodes lines.
  static const protocol::LabelMap map{{{"Head1", "LFHD"}, {"Bob:C7x", "C7"}}, "Bob"};
  protocol::MarkerMessage mapped;
  (void)protocol::decode_markers(bytes, mapped, &map);
  return 0;
}
