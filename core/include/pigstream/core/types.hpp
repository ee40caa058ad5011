// Value types shared by the whole model: markers in, kinematics out, subject
// measurements, policies and the locked calibration. All are plain values with fixed
// size (no heap) unless noted; none is thread-safe to mutate concurrently.
#pragma once

#include <Eigen/Core>

#include <array>
#include <bitset>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

namespace pigstream::core {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

// ---------------------------------------------------------------- markers

// The Plug-in Gait markers the model reads (RBAK is read but unused by the kinematics;
// the pelvis markers are optional and only feed the Spine angles). The order is fixed.
enum class Marker : std::uint8_t {
  LFHD,
  RFHD,
  LBHD,
  RBHD,
  C7,
  T10,
  CLAV,
  STRN,
  RBAK,
  LSHO,
  RSHO,
  LELB,
  RELB,
  LWRA,
  LWRB,
  RWRA,
  RWRB,
  LFIN,
  RFIN,
  LASI,
  RASI,
  SACR,
  LPSI,
  RPSI,
};
inline constexpr std::size_t kMarkerCount = 24;

std::string_view name(Marker m);
// Exact PiG name ("LFHD"); nullopt for any other label.
std::optional<Marker> marker_from_name(std::string_view label);

// One camera frame of labelled markers, positions in the lab frame in mm, Z up.
// A marker not in `present` is occluded for this frame and its position is ignored.
struct MarkerFrame {
  std::int64_t frame = 0;
  std::optional<double> time;  // source time in seconds, when known
  std::array<Vec3, kMarkerCount> p_lab{};
  std::bitset<kMarkerCount> present;

  bool has(Marker m) const { return present.test(static_cast<std::size_t>(m)); }
  const Vec3& at(Marker m) const { return p_lab[static_cast<std::size_t>(m)]; }
  void set(Marker m, const Vec3& p) {
    p_lab[static_cast<std::size_t>(m)] = p;
    present.set(static_cast<std::size_t>(m));
  }
  void clear(Marker m) { present.reset(static_cast<std::size_t>(m)); }
};

// ---------------------------------------------------------------- outputs

enum class Joint : std::uint8_t { LSJC, RSJC, LEJC, REJC, LWJC, RWJC };
inline constexpr std::size_t kJointCount = 6;

// Pelvis is an extension of interfaces.md (present only with pelvis markers).
enum class Segment : std::uint8_t {
  Head,
  Thorax,
  LClavicle,
  RClavicle,
  LHumerus,
  RHumerus,
  LRadius,
  RRadius,
  LHand,
  RHand,
  Pelvis,
};
inline constexpr std::size_t kSegmentCount = 11;

enum class Angle : std::uint8_t {
  LHead,
  RHead,
  LThorax,
  RThorax,
  LNeck,
  RNeck,
  LSpine,
  RSpine,
  LShoulder,
  RShoulder,
  LElbow,
  RElbow,
  LWrist,
  RWrist,
};
inline constexpr std::size_t kAngleCount = 14;

std::string_view name(Joint j);    // "LSJC"
std::string_view name(Segment s);  // "LClavicle"
std::string_view name(Angle a);    // "LShoulderAngles"
std::optional<Joint> joint_from_name(std::string_view s);
std::optional<Segment> segment_from_name(std::string_view s);
std::optional<Angle> angle_from_name(std::string_view s);

// A segment frame: origin and R_lab_segment (columns are the segment's unit X, Y, Z axes
// in lab coordinates), as the segment is defined in pig-upper-body.md.
struct SegmentPose {
  Vec3 origin = Vec3::Zero();
  Mat3 R_lab_segment = Mat3::Identity();
};

enum class State : std::uint8_t { Uncalibrated, Calibrating, Tracking };
std::string_view name(State s);  // "uncalibrated" | "calibrating" | "tracking"

// A progression axis of the lab.
enum class Axis : std::uint8_t { PosX, NegX, PosY, NegY };
std::string_view name(Axis a);  // "+X" "-X" "+Y" "-Y"
std::optional<Axis> axis_from_name(std::string_view s);

// One frame of kinematics. An output whose bit is clear could not be computed this frame
// and is written as null; its value is then unspecified.
struct Kinematics {
  std::int64_t frame = 0;
  std::optional<double> time;
  State state = State::Uncalibrated;
  std::optional<Axis> progression;  // axis used by this frame's Head and Thorax angles

  std::array<Vec3, kJointCount> joints{};
  std::bitset<kJointCount> joint_valid;
  std::array<SegmentPose, kSegmentCount> segments{};
  std::bitset<kSegmentCount> segment_valid;
  std::array<Vec3, kAngleCount> angles_deg{};  // Nexus's x, y, z components, degrees
  std::bitset<kAngleCount> angle_valid;

  bool has(Joint j) const { return joint_valid.test(static_cast<std::size_t>(j)); }
  bool has(Segment s) const { return segment_valid.test(static_cast<std::size_t>(s)); }
  bool has(Angle a) const { return angle_valid.test(static_cast<std::size_t>(a)); }
  const Vec3& at(Joint j) const { return joints[static_cast<std::size_t>(j)]; }
  const SegmentPose& at(Segment s) const { return segments[static_cast<std::size_t>(s)]; }
  const Vec3& at(Angle a) const { return angles_deg[static_cast<std::size_t>(a)]; }
};

// ---------------------------------------------------------------- subject

enum class Measure : std::uint8_t {
  LShoulderOffset,
  RShoulderOffset,
  LElbowWidth,
  RElbowWidth,
  LWristWidth,
  RWristWidth,
  LHandThickness,
  RHandThickness,
  MarkerDiameter,
};
inline constexpr std::size_t kMeasureCount = 9;
inline constexpr double kDefaultMarkerDiameterMm = 14.0;

std::string_view name(Measure m);  // "LShoulderOffset"
// Accepts both spellings: "LShoulderOffset" and the VSK's "LeftShoulderOffset".
std::optional<Measure> measure_from_name(std::string_view s);

// Subject measurements in mm. A zero (or non-finite) value counts as absent;
// MarkerDiameter falls back to 14 mm.
struct Measurements {
  std::array<double, kMeasureCount> mm{};

  bool has(Measure m) const;
  double get(Measure m) const { return mm[static_cast<std::size_t>(m)]; }
  void set(Measure m, double v) { mm[static_cast<std::size_t>(m)] = v; }
  double marker_diameter() const;
  // The first required measurement (all but MarkerDiameter) that is absent.
  std::optional<Measure> first_missing() const;
};

// off: computed at calibration and reported, not applied (the default, as in Nexus);
// auto: computed and applied; given: `given_rad` applied as is.
struct HeadOffsetPolicy {
  enum class Mode : std::uint8_t { Off, Auto, Given };
  Mode mode = Mode::Off;
  double given_rad = 0.0;
};
// "off" | "auto" | a number in radians. Text form of a policy.
std::optional<HeadOffsetPolicy> head_offset_policy_from_text(std::string_view s);

// See interfaces.md: auto (facing at lock, then axis of travel once C7 moved 800 mm),
// facing (fixed at lock), travel (none until travelled 800 mm), or a fixed axis.
enum class ProgressionPolicy : std::uint8_t { Auto, Facing, Travel, PosX, NegX, PosY, NegY };
std::string_view name(ProgressionPolicy p);  // "auto" "facing" "travel" "+X" ...
std::optional<ProgressionPolicy> progression_policy_from_name(std::string_view s);

struct SubjectConfig {
  Measurements measurements;
  HeadOffsetPolicy head_offset;
  ProgressionPolicy progression = ProgressionPolicy::Auto;
};

// A locked calibration, exported and imported as a value (the server persists it).
struct Calibration {
  SubjectConfig config;              // measurements and policies in force at lock
  double head_offset_rad = 0.0;      // computed (off/auto) or given
  bool head_offset_applied = false;  // whether dynamic frames rotate the head by it
  std::optional<Axis> facing;        // progression from the calibration's facing direction
  std::int64_t frames_used = 0;      // static frames that entered the calibration
};

}  // namespace pigstream::core
