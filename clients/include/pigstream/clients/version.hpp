#pragma once
#include <string_view>
namespace pigstream::clients {
// The project version, printed by every program's --version.
std::string_view version();
}  // namespace pigstream::clients
