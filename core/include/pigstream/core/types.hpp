// Value types shared by the whole model: markers in, kinematics out, subject
// measurements, policies and the locked calibration. All are plain values with fixed
// size (no heap) unless noted (CalibrationQuality); none is thread-safe to mutate concurrently.
#pragma once

#include <Eigen/Core>

#include <array>
#include <bitset>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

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

// Pelvis is an extension of the documented outputs (present only with pelvis markers).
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
// in lab coordinates), as the segment is defined in docs/model.md.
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

// Subject measurements in mm. A measurement is absent only when no source gave it; a
// zero is a value (a WristWidth of 0 is real). MarkerDiameter, when absent, is 14 mm.
struct Measurements {
  std::array<std::optional<double>, kMeasureCount> mm{};

  bool has(Measure m) const { return mm[static_cast<std::size_t>(m)].has_value(); }
  std::optional<double> get(Measure m) const { return mm[static_cast<std::size_t>(m)]; }
  // A non-finite value clears the measurement (absent).
  void set(Measure m, double v) {
    auto& slot = mm[static_cast<std::size_t>(m)];
    if (std::isfinite(v)) {
      slot = v;
    } else {
      slot.reset();
    }
  }
  void clear(Measure m) { mm[static_cast<std::size_t>(m)].reset(); }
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

// See docs/model.md: auto (facing at lock, then axis of travel once C7 moved 800 mm),
// facing (fixed at lock), travel (none until travelled 800 mm), or a fixed axis.
enum class ProgressionPolicy : std::uint8_t { Auto, Facing, Travel, PosX, NegX, PosY, NegY };
std::string_view name(ProgressionPolicy p);  // "auto" "facing" "travel" "+X" ...
std::optional<ProgressionPolicy> progression_policy_from_name(std::string_view s);

// Operator's strictness for a lock (all off unless set). A lock that breaks a limit set
// here is refused with the reason unless forced. Motion: the largest RMS distance of a
// group's markers from their mean positions over the static (docs/model.md).
struct CalibrationLimits {
  std::optional<std::int64_t> min_frames;
  std::optional<double> max_head_motion_mm;    // LFHD RFHD LBHD RBHD
  std::optional<double> max_thorax_motion_mm;  // C7 T10 CLAV STRN
  std::optional<double> max_arm_motion_mm;     // LSHO..RFIN
  bool any() const {
    return min_frames || max_head_motion_mm || max_thorax_motion_mm || max_arm_motion_mm;
  }
  friend bool operator==(const CalibrationLimits&, const CalibrationLimits&) = default;
};

struct SubjectConfig {
  Measurements measurements;
  HeadOffsetPolicy head_offset;
  ProgressionPolicy progression = ProgressionPolicy::Auto;
  CalibrationLimits limits;
};

// Stable codes of the calibration's quality warnings (docs/model.md gives thresholds).
enum class CalibrationWarningCode : std::uint8_t {
  FewFrames,         // few_frames
  HeadMotion,        // head_motion
  ThoraxMotion,      // thorax_motion
  ArmMotion,         // arm_motion
  MarkerMissing,     // marker_missing (one warning per marker)
  HeadOffsetSpread,  // head_offset_spread
  NoHead,            // no_head: no frame with the four head markers (offset not computed)
};
std::string_view name(CalibrationWarningCode c);  // "few_frames" ...
std::optional<CalibrationWarningCode> calibration_warning_from_name(std::string_view s);

struct CalibrationWarning {
  CalibrationWarningCode code = CalibrationWarningCode::FewFrames;
  std::string message;  // one human sentence
  friend bool operator==(const CalibrationWarning&, const CalibrationWarning&) = default;
};

// One marker over the static frames.
struct MarkerQuality {
  std::int64_t frames_missing = 0;      // static frames where it was absent or not finite
  std::optional<double> rms_motion_mm;  // RMS distance from its mean position; nullopt: never seen
  friend bool operator==(const MarkerQuality&, const MarkerQuality&) = default;
};

// How good a static was (docs/model.md). Holds heap storage (the warnings).
struct CalibrationQuality {
  std::int64_t frames_used = 0;
  std::array<MarkerQuality, kMarkerCount> markers{};
  // RMS of the per-frame head offset angle about its mean (rad); nullopt: no head frame.
  std::optional<double> head_offset_spread_rad;
  std::vector<CalibrationWarning> warnings;
  friend bool operator==(const CalibrationQuality&, const CalibrationQuality&) = default;
};

// The rigid clusters' reference shapes the short-gap filler places a missing marker with
// (core/gaps.hpp): per cluster (head: LFHD RFHD LBHD RBHD; thorax: C7 T10 CLAV STRN, in
// that order), each marker's mean lab position (mm, Z up) over the static frames with the
// whole cluster present; nullopt: no such frame.
inline constexpr std::size_t kRigidClusters = 2;
inline constexpr std::size_t kRigidClusterSize = 4;
using ClusterShape = std::array<Vec3, kRigidClusterSize>;
using ClusterShapes = std::array<std::optional<ClusterShape>, kRigidClusters>;

// A locked calibration, exported and imported as a value (the server persists it).
struct Calibration {
  SubjectConfig config;  // measurements and policies in force at lock
  // Computed (off/auto) or given; nullopt when it could not be computed (policy off and no
  // static frame with the four head markers: the no_head warning).
  std::optional<double> head_offset_rad;
  bool head_offset_applied = false;  // whether dynamic frames rotate the head by it
  std::optional<Axis> facing;        // progression from the calibration's facing direction
  std::int64_t frames_used = 0;      // static frames that entered the calibration
  CalibrationQuality quality;        // of the static (empty for an imported old state file)
  ClusterShapes cluster_shapes;      // of the static (none for a state file older than them)
};

}  // namespace pigstream::core
