// Nexus conventions, named. This part: how the "bones" Nexus stores in its C3D files (points
// XXXO, XXXA, XXXL, XXXP per segment) relate to pigstream's segment frames
// (docs/nexus-bones.md). Pure functions over values: no allocation, no state, thread-safe.
// tests/core/nexus_test.cpp pins each relation; tests/core/golden_test.cpp checks them
// against Nexus's own files.
#pragma once

#include "pigstream/core/types.hpp"

#include <array>
#include <bitset>
#include <cstddef>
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

}  // namespace pigstream::core::nexus
