#include "pigstream/clients/version.hpp"

#include "pigstream/core/version.hpp"

namespace pigstream::clients {
std::string_view version() { return core::kVersion; }
}  // namespace pigstream::clients
