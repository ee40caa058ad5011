// Nexus conventions, named. Two parts: how the "bones" Nexus stores in its C3D files (points
// XXXO, XXXA, XXXL, XXXP per segment) relate to pigstream's segment frames
// (docs/nexus-bones.md), and every sign, turn and axis choice of the model that makes its
// numbers Nexus's (inline: the model's hot path calls them; docs/model.md, "Nexus
// conventions"). Pure functions over values: no allocation, no state, thread-safe.
// tests/core/nexus_test.cpp pins each one; tests/core/golden_test.cpp checks the bone
// relations against Nexus's own files.
#pragma once

#include "pigstream/core/rotation.hpp"
#include "pigstream/core/types.hpp"

#include <array>
#include <bitset>
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace pigstream::core::nexus {

// ---------------------------------------------------------------- bone relations

// Nexus's thorax bone is pigstream's thorax frame turned 180 deg about its own X axis (the
// bone's y points right and z down). The turn is its own inverse.
Mat3 R_lab_thorax_bone(const Mat3& R_lab_thorax);

// The bone axes of segment `s`: the thorax turned as above; every other bone's axes are the
// segment's own. R_lab_segment_from_bone is the inverse.
Mat3 R_lab_bone(Segment s, const Mat3& R_lab_segment);
Mat3 R_lab_segment_from_bone(Segment s, const Mat3& R_lab_bone);

// Nexus's hand bone origin (LHNO, RHNO) is the hand origin HO reflected through the wrist
// joint centre: 2·HO − WJC. hand_origin_from_bone is the inverse, (HNO + WJC) / 2.
Vec3 hand_bone_origin(const Vec3& p_lab_HO, const Vec3& p_lab_WJC);
Vec3 hand_origin_from_bone(const Vec3& p_lab_HNO, const Vec3& p_lab_WJC);

// The head origin is the midpoint of the front head markers; Nexus's HEDO is not it.
Vec3 head_origin(const Vec3& p_lab_LFHD, const Vec3& p_lab_RFHD);

// Nexus's HEDO: the head origin moved back and down in the head's own frame,
// origin − L·(0.84·x + 0.3·z), with L the head bone's axis length.
Vec3 head_bone_origin(const SegmentPose& head, double head_length_mm);

// ---------------------------------------------------------------- bone points

// One bone per segment, in Segment order: "HED" "TRX" "LCL" "RCL" "LHU" "RHU" "LRA" "RRA"
// "LHN" "RHN" "PEL". Nexus's point labels are the code plus O, A, L or P ("HEDO"). The
// pelvis bone has Nexus's axes but its origin PELO is not the pelvis origin (it comes from
// the lower-body model), so pigstream never writes it.
std::string_view bone_code(Segment s);
inline constexpr std::string_view kBonePointSuffixes = "OALP";

// A bone as Nexus stores it: the origin, then the origin plus the bone's length along its
// x (A, anterior), y (L, lateral) and z (P, proximal) axes.
struct BonePoints {
  Vec3 p_lab_O = Vec3::Zero(), p_lab_A = Vec3::Zero(), p_lab_L = Vec3::Zero(),
       p_lab_P = Vec3::Zero();
  const Vec3& point(std::size_t i) const;  // 0 O, 1 A, 2 L, 3 P
};
BonePoints bone_points(const Vec3& p_lab_origin, const Mat3& R_lab_bone, double length_mm);

// Bone lengths Nexus derives from the frame itself: the clavicle |thorax origin − SJC|, the
// humerus |SJC − EJC|, the radius 0.93·|EJC − WJC|, the hand |HNO − WJC|. Nexus sizes the
// head, thorax and pelvis bones from subject lengths computed outside the frame; pigstream
// draws them kFixedBoneLengthMm long (only their directions and origins carry data).
inline constexpr double kRadiusBoneLengthRatio = 0.93;
inline constexpr double kFixedBoneLengthMm = 100.0;

struct Bones {
  std::array<BonePoints, kSegmentCount> bones{};
  std::bitset<kSegmentCount> valid;  // the segment, and any output its length uses, is valid

  bool has(Segment s) const { return valid.test(static_cast<std::size_t>(s)); }
  const BonePoints& at(Segment s) const { return bones[static_cast<std::size_t>(s)]; }
};

// Every bone of one frame of kinematics, as Nexus would store it (all but the pelvis).
void bones_from_kinematics(const Kinematics& k, Bones& out);

// ---------------------------------------------------------------- model conventions

enum class Side : std::uint8_t { Left, Right };

// +1 on the left, -1 on the right: Nexus mirrors every left-right construction by it.
constexpr double side_sign(Side s) { return s == Side::Left ? 1.0 : -1.0; }

// The signed choices of one arm's construction (all side_sign(s)):
//  - elbow_chord: side of the chord solution for the elbow joint centre (chord() offset);
//  - wrist_offset: WJC = WRI + wrist_offset * (WristWidth + md)/2 * unit((WRA-WRB) x (EJC-WRI));
//  - clavicle_wand: clavicle Y = clavicle_wand * the shoulder wand direction;
//  - hand_y: hand Y = hand_y * (WRI - WRA).
struct ArmSigns {
  double elbow_chord, wrist_offset, clavicle_wand, hand_y;
};
constexpr ArmSigns arm_signs(Side s) {
  const double k = side_sign(s);
  return {k, k, k, k};
}

// The humerus frame: Z from EJC to SJC, X (the secondary direction) from the WJC to the
// EJC. With the elbow bent 90 deg and the forearm pointing forward, humerus X therefore
// points backwards: the neutral arm is the thorax frame turned 180 deg about Z.
inline Vec3 humerus_secondary_x(const Vec3& p_lab_EJC, const Vec3& p_lab_WJC) {
  return p_lab_EJC - p_lab_WJC;
}

// The head offset is a turn of the head frame about its own Y axis by +offset.
// Same, from the offset's cosine and sine: only columns X and Z change (the model keeps
// them per offset instead of a sincos per frame).
inline Mat3 head_with_offset(const Mat3& R_lab_head, double cos_offset, double sin_offset) {
  Mat3 R = R_lab_head;
  R.col(0) = R_lab_head.col(0) * cos_offset - R_lab_head.col(2) * sin_offset;
  R.col(2) = R_lab_head.col(0) * sin_offset + R_lab_head.col(2) * cos_offset;
  return R;
}
inline Mat3 head_with_offset(const Mat3& R_lab_head, double head_offset_rad) {
  return head_with_offset(R_lab_head, std::cos(head_offset_rad), std::sin(head_offset_rad));
}
// The offset measured from a head frame (at calibration): minus its pitch about its own
// Y axis, so that head_with_offset(R, head_offset_of(R)) has a level X axis.
// R_head_lab = R_lab_head^T = Ry(a) Rx(b) Rz(c): a = atan2(R_lab_head(2,0), R_lab_head(2,2)).
inline double head_offset_of(const Mat3& R_lab_head) {
  return std::atan2(R_lab_head(2, 0), R_lab_head(2, 2));
}

// Nexus's angle outputs (x, y, z of LShoulderAngles...: radians here, before the wrap to
// degrees) from the Cardan angles `c` of the relative rotation named on each. A mirrored
// pose gives the same numbers on both sides.

// Shoulder, from cardan_xyz(R_thorax_humerus): the neutral arm is a half turn about Z, so
// the rotation is taken from 180 deg: L (-b, a, 180 - c), R (-b, -a, c + 180).
inline Vec3 shoulder_angles(Side s, const Vec3& c) {
  if (s == Side::Left) return {-c.y(), c.x(), kPi - c.z()};
  return {-c.y(), -c.x(), c.z() + kPi};
}

// Wrist, from cardan_yxz(R_radius_hand): L (a, -b, -c), R (a, b, c).
inline Vec3 wrist_angles(Side s, const Vec3& c) {
  if (s == Side::Left) return {c.x(), -c.y(), -c.z()};
  return c;
}

// Thorax, from cardan_yxz(R_progression_thorax): L (a, b, -c), R (a, -b, c).
inline Vec3 thorax_angles(Side s, const Vec3& c) {
  if (s == Side::Left) return {c.x(), c.y(), -c.z()};
  return {c.x(), -c.y(), c.z()};
}

// Head, from cardan_yxz(R_progression_head): as the thorax with the first angle negated
// (Nexus's sign for the head): L (-a, b, -c), R (-a, -b, c).
inline Vec3 head_angles(Side s, const Vec3& c) {
  if (s == Side::Left) return {-c.x(), c.y(), -c.z()};
  return {-c.x(), -c.y(), c.z()};
}

// Neck (thorax -> head) and spine (pelvis -> thorax), from cardan_zxy: the components come
// out in (c, b, a) order: L (c, -b, a), R (c, b, -a).
inline Vec3 neck_spine_angles(Side s, const Vec3& c) {
  if (s == Side::Left) return {c.z(), -c.y(), c.x()};
  return {c.z(), c.y(), -c.x()};
}

}  // namespace pigstream::core::nexus
