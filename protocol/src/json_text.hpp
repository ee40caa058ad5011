// Internal: small JSON text writers shared by the encoders (append to `out`, no other
// allocation). Not part of the public protocol API.
#pragma once

#include "pigstream/core/types.hpp"

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace pigstream::protocol::detail {

void append_int(std::int64_t v, std::string& out);
void append_uint(std::uint64_t v, std::string& out);
void append_string(std::string_view s, std::string& out);  // quoted, escaped
void append_vec3(const core::Vec3& v, std::string& out);   // [x,y,z]
// {"v":1,"type":"<type>","subject":"<subject>"   (object left open)
void append_head(std::string_view type, std::string_view subject, std::string& out);
void append_optional_axis(std::optional<core::Axis> a, std::string& out);  // "+X" or null
void append_head_offset_policy(const core::HeadOffsetPolicy& p, std::string& out);
// {"LShoulderOffset":50,...}: every measurement, null where absent.
void append_measurements(const core::Measurements& m, std::string& out);
// {"min_frames":10,"max_head_motion_mm":null,...}: null where a limit is off.
void append_limits(const core::CalibrationLimits& l, std::string& out);
// {"frames_used":..,"markers":{..},"head_offset_spread_rad":..,"warnings":[..]}
void append_quality(const core::CalibrationQuality& q, std::string& out);

}  // namespace pigstream::protocol::detail
