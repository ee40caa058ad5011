#include "pigstream/core/status.hpp"

#include <cstdio>
#include <cstdlib>

namespace pigstream::core {

std::string_view name(StatusCode c) {
  switch (c) {
    case StatusCode::Ok:
      return "ok";
    case StatusCode::Unknown:
      return "unknown";
    case StatusCode::InvalidArgument:
      return "invalid_argument";
    case StatusCode::NotFound:
      return "not_found";
    case StatusCode::FailedPrecondition:
      return "failed_precondition";
    case StatusCode::ResourceExhausted:
      return "resource_exhausted";
    case StatusCode::IOError:
      return "io_error";
    case StatusCode::Corruption:
      return "corruption";
    case StatusCode::Internal:
      return "internal";
  }
  return "unknown";
}

void status_misuse(const char* what) {
  std::fprintf(stderr, "pigstream: fatal: %s\n", what);
  std::abort();
}

}  // namespace pigstream::core
