// Vicon VSK (subject XML) reader: the <Parameter NAME= VALUE=> entries.
// Pure function over bytes; immutable result.
#pragma once

#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"

#include <map>
#include <optional>
#include <string>
#include <string_view>

namespace pigstream::protocol {

struct VskFile {
  std::map<std::string, double> parameters;  // every numeric parameter by its name
  core::Measurements measurements;           // LeftShoulderOffset... mapped (0 is a value)
  std::optional<double> head_offset_rad;     // HeadOffset
};

core::Result<VskFile> parse_vsk(std::string_view xml);

}  // namespace pigstream::protocol
