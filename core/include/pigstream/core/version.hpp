// The project version, printed by every program's --version. Kept equal to the top-level
// CMakeLists.txt's project(VERSION) (core/CMakeLists.txt checks it at configure time).
#pragma once

#include <string_view>

namespace pigstream::core {
inline constexpr std::string_view kVersion = "0.1.0";
}  // namespace pigstream::core
