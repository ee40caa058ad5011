#include "pigstream/protocol/messages.hpp"

#include "pigstream/core/targets.hpp"

namespace pigstream::protocol {

std::string_view name(ErrorKind k) {
  switch (k) {
    case ErrorKind::TooLarge:
      return "too_large";
    case ErrorKind::BadJson:
      return "bad_json";
    case ErrorKind::BadVersion:
      return "bad_version";
    case ErrorKind::BadType:
      return "bad_type";
    case ErrorKind::BadSubject:
      return "bad_subject";
    case ErrorKind::BadFrame:
      return "bad_frame";
  }
  return "unknown";
}

core::Status decode_error(ErrorKind kind, std::string message) {
  return core::Status::Coded(core::StatusCode::InvalidArgument, std::move(message),
                             static_cast<std::uint8_t>(kind));
}

ErrorKind error_kind(const core::Status& s) {
  return s.detail() <= static_cast<std::uint8_t>(ErrorKind::BadFrame)
             ? static_cast<ErrorKind>(s.detail())
             : ErrorKind::BadJson;
}

bool valid_subject_name(std::string_view s) { return core::valid_name(s); }

}  // namespace pigstream::protocol
