// The Plug-in Gait upper-body model as pure functions (docs/model.md). Stateless and
// thread-safe; no allocation. The Pipeline is built on these; tests call them directly.
#pragma once

#include "pigstream/core/types.hpp"

#include <cmath>
#include <optional>

namespace pigstream::core {

// The chord function: the point J in the plane (R, P, M) with |J - M| = |d| and
// (J - M) perpendicular to (J - P). The sign of d picks the side of the line PM.
// nullopt when the geometry is degenerate (|d| > |P - M|, or R on the line PM).
std::optional<Vec3> chord(const Vec3& M, const Vec3& P, const Vec3& R, double d);

// Offsets derived from the measurements (mm).
struct FixedValues {
  double marker_diameter = kDefaultMarkerDiameterMm;
  double shoulder_offset[2] = {0, 0};  // [0] left, [1] right: ShoulderOffset + md/2
  double elbow_offset[2] = {0, 0};     // (ElbowWidth + md) / 2
  double wrist_offset[2] = {0, 0};     // (WristWidth + md) / 2
  double hand_offset[2] = {0, 0};      // (HandThickness + md) / 2
  bool side_ok[2] = {false, false};    // every measurement of that side present
  // Per offset: its measurement is present (an output needing an absent one is null).
  bool shoulder_ok[2] = {false, false};
  bool elbow_ok[2] = {false, false};
  bool wrist_ok[2] = {false, false};
  bool hand_ok[2] = {false, false};
};
FixedValues fixed_values(const Measurements& m);

// Per-frame model parameters that come from the calibration.
struct ModelParams {
  std::optional<double> head_offset_rad;  // applied about the head's own Y axis when set
  bool head_needs_offset = false;         // true: head outputs null when no offset is set
  std::optional<Axis> progression;        // for Head and Thorax angles
  State state = State::Uncalibrated;      // copied into the output
};

// Computes every output it can from one frame into `out` (joints, segments, angles,
// valid bits); frame/time/state/progression of `out` are set from `in` and `params`.
void compute_kinematics(const MarkerFrame& in, const FixedValues& fixed, const ModelParams& params,
                        Kinematics& out);

// Angle continuity, as Nexus writes angles (docs/model.md). `principal` is the frame's
// triple as compute_kinematics writes it (degrees), `previous` the triple written for the
// sequence's previous frame. The two Cardan solutions of the rotation are the principal
// one and (alpha + 180, 180 - beta, gamma + 180) in the output's components; each
// component of each is shifted by the multiple of 360 nearest the previous value, and the
// one whose largest component difference from `previous` is smaller is returned (ties:
// principal). The elbow (its flexion already unfolded by atan2) is only unwrapped.
// No allocation; the common case (every component within 90 deg of the previous one,
// where the principal is the answer) is a few inline comparisons.
Vec3 continuous_angle_deg_full(Angle a, const Vec3& principal, const Vec3& previous);
inline Vec3 continuous_angle_deg(Angle a, const Vec3& principal, const Vec3& previous) {
  // Within 90 deg everywhere the other solution is at least 90 deg away in alpha/gamma.
  if (std::abs(principal.x() - previous.x()) <= 90.0 &&
      std::abs(principal.y() - previous.y()) <= 90.0 &&
      std::abs(principal.z() - previous.z()) <= 90.0) {
    return principal;
  }
  return continuous_angle_deg_full(a, principal, previous);
}

// The value v + k * 360 nearest `ref`.
inline double unwrap_deg(double v, double ref) {
  const double d = v - ref;
  if (d >= -180.0 && d <= 180.0) return v;
  return v - 360.0 * std::nearbyint(d / 360.0);
}

// Y rotation (radians) of the head in the YXZ decomposition used for the head offset;
// nullopt when a head marker is missing.
std::optional<double> head_offset_angle(const MarkerFrame& in);

// Facing direction of the thorax, back to front: mid(CLAV, STRN) - T10 (not normalised);
// nullopt when one of them is missing or not finite.
std::optional<Vec3> thorax_facing(const MarkerFrame& in);

// The lab axis (+X -X +Y -Y) nearest to the horizontal part of `v`; nullopt when the
// horizontal part is zero or not finite. Ties go to X.
std::optional<Axis> snap_to_axis(const Vec3& v);

// Rotation from a progression axis to the lab (the lab frame turned about Z).
Mat3 R_lab_progression(Axis a);

}  // namespace pigstream::core

namespace pigstream::core {

// Input conventions of a marker stream, converted to the lab frame (mm, Z up).
enum class UpAxis : std::uint8_t { Z, Y };
enum class Units : std::uint8_t { Millimetres, Metres };
struct InputConvention {
  UpAxis up = UpAxis::Z;
  Units units = Units::Millimetres;
};
// Y up (X same, Z towards the viewer) becomes Z up by a +90 deg turn about X:
// (x, y, z) -> (x, -z, y); metres are scaled to millimetres.
void to_lab_mm(const InputConvention& c, MarkerFrame& frame);

}  // namespace pigstream::core
