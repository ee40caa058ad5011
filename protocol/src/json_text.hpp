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
void append_string(std::string_view s, std::string& out);                       // quoted, escaped
void append_vec3(const core::Vec3& v, std::string& out);                        // [x,y,z]
void append_optional_double(const std::optional<double>& v, std::string& out);  // or null

// The fixed-decimal numbers of a kinematics frame (docs/messages.md, "Numbers"): millimetres
// and degrees with 6 decimals, unit axis components with 9.
inline constexpr int kFixedDecimals = 6;
inline constexpr int kFixedDecimalsAxis = 9;
// Writes v rounded half away from zero to at most `Decimals` decimals, trailing zeros of the
// fraction dropped ("12.5", "-0.000001", "3"), never "-0"; `null` when not finite; |v| at
// or above 10^(15 - Decimals) in the shortest round-trip form. Writes at most 32 chars at p
// and returns the end.
template <int Decimals>
char* write_fixed(double v, char* p);
inline constexpr std::size_t kVec3FixedMaxChars = 3 * 32 + 4;
template <int Decimals>
char* write_vec3_fixed(const core::Vec3& v, char* p);  // [x,y,z]; at most kVec3FixedMaxChars
template <int Decimals>
void append_vec3_fixed(const core::Vec3& v, std::string& out);  // [x,y,z] with write_fixed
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
