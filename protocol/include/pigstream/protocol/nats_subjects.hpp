// NATS subject names for pigstream's streams (docs/protocol.md, "NATS"): a subject name
// becomes one NATS token, reversibly, and the token sits in
// pigstream.<token>.{markers,kinematics,calibration,targets}. Pure functions; thread-safe.
//
// Token escaping: every byte outside [A-Za-z0-9-] is written as '_' followed by two
// upper-case hex digits ("S.01" -> "S_2E01", "a_b" -> "a_5Fb"); everything else as is.
// The result is a valid NATS token (no '.', '*', '>', white space) and decoding it gives
// the original name back.
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace pigstream::protocol {

enum class NatsStream { Markers, Kinematics, Calibration, Targets };
std::string_view name(NatsStream s);  // "markers" "kinematics" "calibration" "targets"

std::string nats_token(std::string_view subject_name);
// nullopt: not a token nats_token could have written (bad escape, empty).
std::optional<std::string> subject_from_token(std::string_view token);

// The NATS header a server sets on the marker frames it republishes (frames it received
// over UDP/TCP, put on pigstream.<token>.markers for the site's recording); its value is
// the server's --nats-id. Servers never ingest marker messages carrying it.
inline constexpr const char* kNatsOriginHeader = "Pigstream-Origin";

// "pigstream.<token>.<stream>".
std::string nats_subject(std::string_view subject_name, NatsStream stream);
struct NatsRoute {
  std::string subject_name;
  NatsStream stream = NatsStream::Markers;
};
// The inverse of nats_subject; nullopt for any other NATS subject.
std::optional<NatsRoute> parse_nats_subject(std::string_view nats_subject);

// The head of a server message ({"v":1,"type":"<type>","subject":"<name>",...}, as
// encode_kinematics, encode_calibration and encode_targets write it): its type and subject, or
// nullopt when the bytes do not start that way (e.g. {"type":"dropped"} notices).
struct MessageHead {
  std::string_view type;
  std::string_view subject;
};
std::optional<MessageHead> message_head(std::string_view bytes);

}  // namespace pigstream::protocol
