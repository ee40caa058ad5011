// JSON Lines recordings (docs/formats.md): the files pigstream-record and pigstream-process
// write, one message of docs/messages.md per line. Pure functions over text; the results
// own their data. Thread-safe (no shared state).
#pragma once

#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"
#include "pigstream/protocol/messages.hpp"

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::protocol {

// A decoded kinematics message (the inverse of encode_kinematics). Outputs absent from the
// message (filtered out by a subscription) are invalid, as are null ones.
struct KinematicsMessage {
  std::string subject;
  core::Kinematics kinematics;
  std::optional<std::int64_t> latency_us;
};
core::Status decode_kinematics(std::string_view bytes, KinematicsMessage& out);

struct JsonlRecording {
  std::vector<MarkerMessage> markers;         // "markers" lines, in file order
  std::vector<KinematicsMessage> kinematics;  // "kinematics" lines, in file order
  std::vector<std::string> calibrations;      // "calibration" lines, verbatim
  std::size_t other_lines = 0;                // other message types (skipped, as subscribers do)
  std::size_t blank_lines = 0;
};

// Reads every line; a line that is not a JSON object, or a markers/kinematics line that does
// not decode, rejects the file with "line N: <reason>". With `truncated_tail` given, a final
// line that is not JSON (a recording interrupted mid-write) is dropped and *truncated_tail
// set to 1 instead.
struct JsonlOptions {
  bool markers = true;
  bool kinematics = true;
};
core::Result<JsonlRecording> read_jsonl(std::string_view text, const JsonlOptions& options = {},
                                        std::size_t* truncated_tail = nullptr);

}  // namespace pigstream::protocol
