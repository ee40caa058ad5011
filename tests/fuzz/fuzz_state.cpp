// protocol::decode_calibration_state (the --state-dir files read at start-up). Properties:
// what it accepts, the pipeline imports (a restart restores it), and it round-trips through
// encode_calibration_state.
#include "fuzz.hpp"

#include "pigstream/core/pipeline.hpp"
#include "pigstream/protocol/messages.hpp"

#include <string>

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string subject;
  std::optional<core::InputConvention> input;
  auto cal = protocol::decode_calibration_state(fuzz::text(data, size), &subject, &input);
  if (!cal.ok()) return 0;
  core::Pipeline pipeline(cal->config);
  fuzz::check(pipeline.import_calibration(*cal).ok(), "an accepted state file imports");
  const std::string once =
      protocol::encode_calibration_state(subject, *cal, input ? &*input : nullptr);
  std::string subject2;
  std::optional<core::InputConvention> input2;
  auto again = protocol::decode_calibration_state(once, &subject2, &input2);
  fuzz::check(again.ok(), "an accepted state file encoded again is accepted");
  fuzz::check(subject2 == subject, "subject round trip");
  fuzz::check(input2.has_value() == input.has_value(), "input convention round trip");
  const std::string twice =
      protocol::encode_calibration_state(subject2, *again, input2 ? &*input2 : nullptr);
  fuzz::check(once == twice, "the state file round-trips through its encoding");
  return 0;
}
