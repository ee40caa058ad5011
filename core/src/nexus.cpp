#include "pigstream/core/nexus.hpp"

namespace pigstream::core::nexus {

Mat3 R_lab_thorax_bone(const Mat3& R_lab_thorax) {
  Mat3 r = R_lab_thorax;
  r.col(1) = -R_lab_thorax.col(1);
  r.col(2) = -R_lab_thorax.col(2);
  return r;
}

Mat3 R_lab_bone(Segment s, const Mat3& R_lab_segment) {
  return s == Segment::Thorax ? R_lab_thorax_bone(R_lab_segment) : R_lab_segment;
}

Mat3 R_lab_segment_from_bone(Segment s, const Mat3& R_lab_bone) {
  return s == Segment::Thorax ? R_lab_thorax_bone(R_lab_bone) : R_lab_bone;
}

Vec3 hand_bone_origin(const Vec3& p_lab_HO, const Vec3& p_lab_WJC) {
  return 2.0 * p_lab_HO - p_lab_WJC;
}

Vec3 hand_origin_from_bone(const Vec3& p_lab_HNO, const Vec3& p_lab_WJC) {
  return (p_lab_HNO + p_lab_WJC) / 2.0;
}

Vec3 head_origin(const Vec3& p_lab_LFHD, const Vec3& p_lab_RFHD) {
  return (p_lab_LFHD + p_lab_RFHD) / 2.0;
}

Vec3 head_bone_origin(const SegmentPose& head, double head_length_mm) {
  return head.origin -
         head_length_mm * (0.84 * head.R_lab_segment.col(0) + 0.3 * head.R_lab_segment.col(2));
}

std::string_view bone_code(Segment s) {
  static constexpr std::string_view kCodes[kSegmentCount] = {
      "HED", "TRX", "LCL", "RCL", "LHU", "RHU", "LRA", "RRA", "LHN", "RHN", "PEL"};
  return kCodes[static_cast<std::size_t>(s)];
}

const Vec3& BonePoints::point(std::size_t i) const {
  switch (i) {
    case 0:
      return p_lab_O;
    case 1:
      return p_lab_A;
    case 2:
      return p_lab_L;
    default:
      return p_lab_P;
  }
}

BonePoints bone_points(const Vec3& p_lab_origin, const Mat3& R_lab_bone, double length_mm) {
  return {p_lab_origin, p_lab_origin + length_mm * R_lab_bone.col(0),
          p_lab_origin + length_mm * R_lab_bone.col(1),
          p_lab_origin + length_mm * R_lab_bone.col(2)};
}

void bones_from_kinematics(const Kinematics& k, Bones& out) {
  out.valid.reset();
  const auto set = [&](Segment s, const Vec3& origin, double length) {
    out.bones[static_cast<std::size_t>(s)] =
        bone_points(origin, R_lab_bone(s, k.at(s).R_lab_segment), length);
    out.valid.set(static_cast<std::size_t>(s));
  };
  const auto origin = [&](Segment s) -> const Vec3& { return k.at(s).origin; };
  if (k.has(Segment::Head)) {
    set(Segment::Head, head_bone_origin(k.at(Segment::Head), kFixedBoneLengthMm),
        kFixedBoneLengthMm);
  }
  if (k.has(Segment::Thorax)) set(Segment::Thorax, origin(Segment::Thorax), kFixedBoneLengthMm);
  struct Arm {
    Segment clavicle, humerus, radius, hand;
  };
  for (const Arm& a :
       {Arm{Segment::LClavicle, Segment::LHumerus, Segment::LRadius, Segment::LHand},
        Arm{Segment::RClavicle, Segment::RHumerus, Segment::RRadius, Segment::RHand}}) {
    // Clavicle origin SJC, humerus origin EJC, radius origin WJC (docs/model.md).
    if (k.has(a.clavicle) && k.has(Segment::Thorax)) {
      set(a.clavicle, origin(a.clavicle), (origin(Segment::Thorax) - origin(a.clavicle)).norm());
    }
    if (k.has(a.humerus) && k.has(a.clavicle)) {
      set(a.humerus, origin(a.humerus), (origin(a.clavicle) - origin(a.humerus)).norm());
    }
    if (k.has(a.radius) && k.has(a.humerus)) {
      set(a.radius, origin(a.radius),
          kRadiusBoneLengthRatio * (origin(a.humerus) - origin(a.radius)).norm());
    }
    if (k.has(a.hand) && k.has(a.radius)) {
      const Vec3 hno = hand_bone_origin(origin(a.hand), origin(a.radius));
      set(a.hand, hno, (hno - origin(a.radius)).norm());
    }
  }
}

}  // namespace pigstream::core::nexus
