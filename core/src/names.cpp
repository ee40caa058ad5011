// Names of the model's enums, as they appear in messages and files.
#include "pigstream/core/types.hpp"

#include <charconv>
#include <cmath>
#include <string>

namespace pigstream::core {
namespace {

constexpr std::string_view kMarkerNames[kMarkerCount] = {
    "LFHD", "RFHD", "LBHD", "RBHD", "C7",   "T10",  "CLAV", "STRN", "RBAK", "LSHO", "RSHO", "LELB",
    "RELB", "LWRA", "LWRB", "RWRA", "RWRB", "LFIN", "RFIN", "LASI", "RASI", "SACR", "LPSI", "RPSI"};
constexpr std::string_view kJointNames[kJointCount] = {"LSJC", "RSJC", "LEJC",
                                                       "REJC", "LWJC", "RWJC"};
constexpr std::string_view kSegmentNames[kSegmentCount] = {
    "Head",    "Thorax",  "LClavicle", "RClavicle", "LHumerus", "RHumerus",
    "LRadius", "RRadius", "LHand",     "RHand",     "Pelvis"};
constexpr std::string_view kAngleNames[kAngleCount] = {
    "LHeadAngles",  "RHeadAngles",  "LThoraxAngles", "RThoraxAngles",   "LNeckAngles",
    "RNeckAngles",  "LSpineAngles", "RSpineAngles",  "LShoulderAngles", "RShoulderAngles",
    "LElbowAngles", "RElbowAngles", "LWristAngles",  "RWristAngles"};
constexpr std::string_view kMeasureNames[kMeasureCount] = {
    "LShoulderOffset", "RShoulderOffset", "LElbowWidth",    "RElbowWidth",   "LWristWidth",
    "RWristWidth",     "LHandThickness",  "RHandThickness", "MarkerDiameter"};
constexpr std::string_view kMeasureVskNames[kMeasureCount] = {
    "LeftShoulderOffset", "RightShoulderOffset", "LeftElbowWidth",
    "RightElbowWidth",    "LeftWristWidth",      "RightWristWidth",
    "LeftHandThickness",  "RightHandThickness",  "MarkerDiameter"};
constexpr std::string_view kWarningNames[] = {"few_frames", "head_motion",    "thorax_motion",
                                              "arm_motion", "marker_missing", "head_offset_spread",
                                              "no_head"};
constexpr std::string_view kStateNames[] = {"uncalibrated", "calibrating", "tracking"};
constexpr std::string_view kAxisNames[] = {"+X", "-X", "+Y", "-Y"};
constexpr std::string_view kProgressionNames[] = {"auto", "facing", "travel", "+X",
                                                  "-X",   "+Y",     "-Y"};

template <class E, std::size_t N>
std::optional<E> find(const std::string_view (&names)[N], std::string_view s) {
  for (std::size_t i = 0; i < N; ++i) {
    if (names[i] == s) return static_cast<E>(i);
  }
  return std::nullopt;
}

}  // namespace

std::string_view name(Marker m) { return kMarkerNames[static_cast<std::size_t>(m)]; }
std::string_view name(Joint j) { return kJointNames[static_cast<std::size_t>(j)]; }
std::string_view name(Segment s) { return kSegmentNames[static_cast<std::size_t>(s)]; }
std::string_view name(Angle a) { return kAngleNames[static_cast<std::size_t>(a)]; }
std::string_view name(Measure m) { return kMeasureNames[static_cast<std::size_t>(m)]; }
std::string_view name(State s) { return kStateNames[static_cast<std::size_t>(s)]; }
std::string_view name(Axis a) { return kAxisNames[static_cast<std::size_t>(a)]; }
std::string_view name(ProgressionPolicy p) {
  return kProgressionNames[static_cast<std::size_t>(p)];
}

std::string_view name(CalibrationWarningCode c) {
  return kWarningNames[static_cast<std::size_t>(c)];
}
std::optional<CalibrationWarningCode> calibration_warning_from_name(std::string_view s) {
  return find<CalibrationWarningCode>(kWarningNames, s);
}

std::optional<Marker> marker_from_name(std::string_view s) { return find<Marker>(kMarkerNames, s); }
std::optional<Joint> joint_from_name(std::string_view s) { return find<Joint>(kJointNames, s); }
std::optional<Segment> segment_from_name(std::string_view s) {
  return find<Segment>(kSegmentNames, s);
}
std::optional<Angle> angle_from_name(std::string_view s) { return find<Angle>(kAngleNames, s); }
std::optional<Axis> axis_from_name(std::string_view s) { return find<Axis>(kAxisNames, s); }
std::optional<ProgressionPolicy> progression_policy_from_name(std::string_view s) {
  return find<ProgressionPolicy>(kProgressionNames, s);
}
std::optional<Measure> measure_from_name(std::string_view s) {
  if (auto m = find<Measure>(kMeasureNames, s)) return m;
  return find<Measure>(kMeasureVskNames, s);
}

double Measurements::marker_diameter() const {
  return get(Measure::MarkerDiameter).value_or(kDefaultMarkerDiameterMm);
}

std::optional<Measure> Measurements::first_missing() const {
  for (std::size_t i = 0; i + 1 < kMeasureCount; ++i) {
    if (!has(static_cast<Measure>(i))) return static_cast<Measure>(i);
  }
  return std::nullopt;
}

std::optional<HeadOffsetPolicy> head_offset_policy_from_text(std::string_view s) {
  if (s == "off") return HeadOffsetPolicy{HeadOffsetPolicy::Mode::Off, 0.0};
  if (s == "auto") return HeadOffsetPolicy{HeadOffsetPolicy::Mode::Auto, 0.0};
  double v = 0;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || ptr != s.data() + s.size() || !std::isfinite(v)) return std::nullopt;
  return HeadOffsetPolicy{HeadOffsetPolicy::Mode::Given, v};
}

}  // namespace pigstream::core
