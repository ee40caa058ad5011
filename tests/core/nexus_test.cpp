// The Nexus bone relations of core/nexus.hpp: each one pinned on constructed frames, and
// property tests over random rotations (the golden tests check them on Nexus's files).
#include "pigstream/core/nexus.hpp"
#include "pigstream/core/rotation.hpp"

#include <gtest/gtest.h>

#include <random>

namespace pigstream::core::nexus {
namespace {

Mat3 random_rotation(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> a(-kPi, kPi);
  return rotation_cardan_xyz(Vec3(a(rng), a(rng) / 2, a(rng)));
}

TEST(NexusBones, ThoraxBoneIsTheThoraxTurned180DegAboutItsOwnX) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 1000; ++i) {
    const Mat3 R = random_rotation(rng);
    const Mat3 bone = R_lab_thorax_bone(R);
    ASSERT_TRUE(bone.isApprox(R * rotation_x(kPi), 1e-12));
    ASSERT_NEAR(bone.determinant(), 1.0, 1e-12);  // still a rotation
    ASSERT_TRUE(bone.col(0).isApprox(R.col(0)));
    ASSERT_TRUE(R_lab_thorax_bone(bone).isApprox(R, 1e-15));  // its own inverse
  }
}

TEST(NexusBones, OnlyTheThoraxBoneDiffersFromItsSegmentAndTheInverseUndoesIt) {
  std::mt19937_64 rng(8);
  const Mat3 R = random_rotation(rng);
  for (std::size_t i = 0; i < kSegmentCount; ++i) {
    const auto s = static_cast<Segment>(i);
    const Mat3 bone = R_lab_bone(s, R);
    EXPECT_EQ(bone.isApprox(R), s != Segment::Thorax) << name(s);
    EXPECT_TRUE(R_lab_segment_from_bone(s, bone).isApprox(R)) << name(s);
  }
}

TEST(NexusBones, HandBoneOriginIsTheHandOriginReflectedThroughTheWrist) {
  const Vec3 ho(10, 20, 30), wjc(4, 2, 27);
  const Vec3 hno = hand_bone_origin(ho, wjc);
  EXPECT_TRUE(hno.isApprox(Vec3(16, 38, 33)));
  EXPECT_NEAR((hno - wjc).norm(), 2 * (ho - wjc).norm(), 1e-12);
  EXPECT_TRUE(hand_origin_from_bone(hno, wjc).isApprox(ho));
}

TEST(NexusBones, HeadOriginIsTheMidpointOfTheFrontMarkers) {
  EXPECT_TRUE(head_origin(Vec3(0, 80, 1700), Vec3(10, -80, 1710)).isApprox(Vec3(5, 0, 1705)));
}

TEST(NexusBones, HeadBoneOriginSitsBehindAndBelowTheHeadOriginInTheHeadFrame) {
  std::mt19937_64 rng(9);
  for (int i = 0; i < 100; ++i) {
    SegmentPose head;
    head.origin = Vec3(100, -20, 1650);
    head.R_lab_segment = random_rotation(rng);
    const Vec3 local =
        head.R_lab_segment.transpose() * (head_bone_origin(head, 155.0) - head.origin);
    ASSERT_NEAR(local.x(), -0.84 * 155.0, 1e-9);
    ASSERT_NEAR(local.y(), 0.0, 1e-9);
    ASSERT_NEAR(local.z(), -0.3 * 155.0, 1e-9);
  }
}

TEST(NexusBones, BonePointsAreTheOriginPlusTheLengthAlongEachAxis) {
  const Mat3 R = rotation_z(0.3) * rotation_x(-0.2);
  const BonePoints b = bone_points(Vec3(1, 2, 3), R, 50.0);
  EXPECT_TRUE(b.point(0).isApprox(Vec3(1, 2, 3)));
  for (std::size_t i = 1; i < 4; ++i) {
    EXPECT_NEAR((b.point(i) - b.p_lab_O).norm(), 50.0, 1e-12);
    EXPECT_TRUE(((b.point(i) - b.p_lab_O) / 50.0).isApprox(R.col(static_cast<int>(i - 1))));
  }
}

TEST(NexusBones, BoneCodesAreNexusLabels) {
  EXPECT_EQ(bone_code(Segment::Head), "HED");
  EXPECT_EQ(bone_code(Segment::Thorax), "TRX");
  EXPECT_EQ(bone_code(Segment::LClavicle), "LCL");
  EXPECT_EQ(bone_code(Segment::RHumerus), "RHU");
  EXPECT_EQ(bone_code(Segment::LRadius), "LRA");
  EXPECT_EQ(bone_code(Segment::RHand), "RHN");
  EXPECT_EQ(bone_code(Segment::Pelvis), "PEL");
}

// A left arm chain: thorax origin, SJC, EJC, WJC, HO along a line, axes arbitrary.
Kinematics left_arm() {
  Kinematics k;
  const auto put = [&](Segment s, const Vec3& o) {
    k.segments[static_cast<std::size_t>(s)].origin = o;
    k.segments[static_cast<std::size_t>(s)].R_lab_segment = rotation_y(0.1);
    k.segment_valid.set(static_cast<std::size_t>(s));
  };
  put(Segment::Thorax, Vec3(0, 0, 1400));
  put(Segment::LClavicle, Vec3(0, 180, 1400));  // SJC
  put(Segment::LHumerus, Vec3(0, 180, 1120));   // EJC
  put(Segment::LRadius, Vec3(0, 180, 870));     // WJC
  put(Segment::LHand, Vec3(0, 180, 830));       // HO
  return k;
}

TEST(NexusBones, ArmBoneLengthsComeFromTheJointCentresOfTheFrame) {
  Bones b;
  bones_from_kinematics(left_arm(), b);
  const auto len = [&](Segment s) { return (b.at(s).p_lab_A - b.at(s).p_lab_O).norm(); };
  ASSERT_TRUE(b.has(Segment::LClavicle) && b.has(Segment::LHumerus) && b.has(Segment::LRadius) &&
              b.has(Segment::LHand) && b.has(Segment::Thorax));
  EXPECT_NEAR(len(Segment::LClavicle), 180.0, 1e-9);
  EXPECT_NEAR(len(Segment::LHumerus), 280.0, 1e-9);
  EXPECT_NEAR(len(Segment::LRadius), 0.93 * 250.0, 1e-9);
  EXPECT_NEAR(len(Segment::LHand), 80.0, 1e-9);  // |HNO - WJC| = 2 |HO - WJC|
  EXPECT_TRUE(b.at(Segment::LHand).p_lab_O.isApprox(Vec3(0, 180, 790)));
  EXPECT_NEAR(len(Segment::Thorax), kFixedBoneLengthMm, 1e-9);
  EXPECT_FALSE(b.has(Segment::Head) || b.has(Segment::RClavicle));
}

TEST(NexusBones, ThePelvisHasNoBoneItsNexusOriginIsTheLowerBodyModels) {
  Kinematics k = left_arm();
  k.segment_valid.set(static_cast<std::size_t>(Segment::Pelvis));
  Bones b;
  bones_from_kinematics(k, b);
  EXPECT_FALSE(b.has(Segment::Pelvis));
}

TEST(NexusBones, ABoneWhoseLengthNeedsAnInvalidSegmentIsInvalid) {
  Kinematics k = left_arm();
  k.segment_valid.reset(static_cast<std::size_t>(Segment::LRadius));
  Bones b;
  bones_from_kinematics(k, b);
  EXPECT_TRUE(b.has(Segment::LHumerus));
  EXPECT_FALSE(b.has(Segment::LRadius));
  EXPECT_FALSE(b.has(Segment::LHand));  // its origin and length need the WJC
}

}  // namespace
}  // namespace pigstream::core::nexus
