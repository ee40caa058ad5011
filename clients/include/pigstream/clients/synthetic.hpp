// The synthetic subject: a full Plug-in Gait upper-body marker set (19 upper markers and
// the pelvis LASI RASI SACR LPSI RPSI) generated from a known skeleton whose poses are
// functions of time. It stands still for the calibration (the static take), then moves
// (arm raises, elbow flexion, head turns, a turn to face -X and a walk along -X, so that
// the `auto` progression switches from +X to -X once C7 has travelled 800 mm).
//
// The markers are placed by inverting the PiG constructions of docs/model.md (chord
// function, wand, elbow construction point, wrist bar), so that the model recovers the
// skeleton's joint centres, thorax/head frames, elbow flexion and head offset exactly
// (to rounding). Each pose carries that ground truth.
//
// A SyntheticSubject is an immutable value: every method is const and thread-safe.
#pragma once

#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

namespace pigstream::clients {

// Body dimensions of the skeleton (mm) beyond the PiG measurements.
struct SyntheticBody {
  double clavicle_length = 175;         // thorax origin -> SJC
  double clavicle_elevation_deg = -12;  // SJC below the thorax origin's level at rest
  double humerus_length = 290;          // SJC -> EJC
  double radius_length = 250;           // EJC -> WJC
  double hand_length = 75;              // WJC -> hand origin
  double wrist_bar_half = 30;           // WRI -> WRA and WRI -> WRB
  double thorax_height = 1400;          // thorax origin above the floor, standing
};

struct SyntheticOptions {
  core::Measurements measurements = default_measurements();
  SyntheticBody body;
  double rate_hz = 100;
  double static_seconds = 3;
  double trial_seconds = 14;
  // The head's pitch about its own Y axis while standing (the lab's Y in the static);
  // the head offset the calibration finds is its negative.
  double static_head_pitch_rad = -0.2;
  // Motion during the static (0: still): a nod about the head's Y axis (amplitude, rad)
  // and a swing of both arms' flexion (amplitude, deg), sinusoids at static_motion_hz
  // (whole periods over the static, so the mean pose is the still one).
  double static_head_nod_rad = 0;
  double static_arm_swing_deg = 0;
  double static_motion_hz = 1;
  double start_x_mm = 2000;  // where the subject stands facing +X
  double walk_speed_mm_s = 800;
  bool pelvis = true;  // emit LASI RASI SACR LPSI RPSI

  // ShoulderOffset 45, ElbowWidth 75, WristWidth 55, HandThickness 25 (both sides), md 14.
  static core::Measurements default_measurements();
};

// The skeleton at one instant: the truth the model must recover. [0] left, [1] right.
struct SyntheticPose {
  std::int64_t frame = 0;                              // 1-based within its take
  double time = 0;                                     // frame / rate, seconds
  std::array<core::Vec3, core::kJointCount> joints{};  // indexed by core::Joint
  core::SegmentPose thorax, head, pelvis;
  std::array<core::SegmentPose, 2> humerus, radius;  // PiG frames (docs/model.md)
  std::array<core::Vec3, 2> hand_origin{};           // HO (chord of FIN, WJC, WRI)
  std::array<core::Vec3, 2> wrist_dorsal{};          // unit, WJC -> wrist bar side
  std::array<double, 2> elbow_flexion_deg{};         // = Nexus's L/RElbowAngles x
};

class SyntheticSubject {
 public:
  explicit SyntheticSubject(SyntheticOptions options = {});

  const SyntheticOptions& options() const { return options_; }
  std::size_t static_frame_count() const;
  std::size_t trial_frame_count() const;

  // index 0 .. count-1; frame numbers start at 1 in each take.
  SyntheticPose static_pose(std::size_t index) const;
  SyntheticPose trial_pose(std::size_t index) const;
  // The markers of a pose (frame number and time copied). Every marker is present.
  core::MarkerFrame markers(const SyntheticPose& pose) const;

  // The head offset (radians) the calibration of the static take must find.
  double head_offset_rad() const { return -options_.static_head_pitch_rad; }
  core::Axis static_facing() const { return core::Axis::PosX; }
  core::Axis travel_axis() const { return core::Axis::NegX; }
  // The `time` (frame / rate, s) of the first trial frame on which C7 has travelled more
  // than 800 mm from its first position.
  double travel_switch_time() const;

 private:
  // `static_motion`: the phase (rad) of the static's motion; nullopt in the trial.
  SyntheticPose pose_at(double t_trial, std::int64_t frame, double time,
                        std::optional<double> static_motion = std::nullopt) const;
  SyntheticOptions options_;
};

// Writes a take of `subject` as a C3D file (the 24 markers, its measurements in PROCESSING,
// rate options().rate_hz), streamed frame by frame: `frames` frames of the static take (the
// standing pose repeated past its length) or of the trial (the walk along -X continued for
// as long as asked). For offline tests and benchmarks of long trials.
enum class SyntheticTake : std::uint8_t { Static, Trial };
core::Status write_synthetic_c3d(const std::string& path, const SyntheticSubject& subject,
                                 SyntheticTake take, std::size_t frames);

}  // namespace pigstream::clients
