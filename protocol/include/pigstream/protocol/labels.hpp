// The one rule from a marker label to a Plug-in Gait marker, the same for C3D points,
// JSON Lines files and live marker messages (docs/formats.md, "Marker labels"):
//  1. a "Subject:" prefix (everything up to the last ':') is removed;
//  2. with a label map (--map), an entry for the full label, else for the stripped label,
//     names the PiG marker;
//  3. otherwise the stripped label is the PiG name, compared ignoring ASCII case
//     ("lfhd" and "Bob:LFhd" are LFHD).
// Pure functions; thread-safe.
#pragma once

#include "pigstream/core/types.hpp"

#include <map>
#include <optional>
#include <string>
#include <string_view>

namespace pigstream::protocol {

// Label -> PiG marker mapping beyond the rule: `extra` (label -> PiG name) for other
// labelling. With `subject` set, only that subject's labels ("subject:LFHD") and
// unprefixed ones are used (files holding several subjects).
struct LabelMap {
  std::map<std::string, std::string> extra;
  std::string subject;
};

// Rule 1: "Bob:LFHD" -> "LFHD".
std::string_view strip_subject_prefix(std::string_view label);
// Rule 2 alone: the marker the map names for this label, nullopt without an entry.
std::optional<core::Marker> mapped_marker(std::string_view label, const LabelMap& map);
// Rules 1 and 3.
std::optional<core::Marker> marker_for_label(std::string_view label);
// Rules 1 to 3.
std::optional<core::Marker> marker_for_label(std::string_view label, const LabelMap& map);

}  // namespace pigstream::protocol
