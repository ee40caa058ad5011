// The Nexus conventions of core/nexus.hpp. The bone relations: each one pinned on
// constructed frames, and property tests over random rotations (the golden tests check
// them on Nexus's files). The model conventions: each sign, turn and axis pinned by a
// property a clinician can state (a mirrored pose reads the same on both sides, the
// neutral arm reads zero, the head offset levels the head).
#include "pigstream/core/nexus.hpp"
#include "pigstream/core/rotation.hpp"

#include <gtest/gtest.h>

#include <cmath>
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

// ---------------------------------------------------------------- model conventions

// The same angle modulo a full turn.
void expect_same_angles(const Vec3& a, const Vec3& b, const char* what) {
  for (int i = 0; i < 3; ++i) {
    const double d = std::remainder(a[i] - b[i], 2 * kPi);
    EXPECT_NEAR(d, 0.0, 1e-9) << what << " component " << i << ": " << a.transpose() << " vs "
                              << b.transpose();
  }
}

// A pose mirrored through the sagittal plane: lab y -> -y, and each segment's Y axis
// negated so that its frame stays right-handed (the right side's frames are built so).
// A relative rotation R becomes N R N, N = diag(1, -1, 1).
Mat3 mirrored(const Mat3& R) {
  const Mat3 N = Vec3(1, -1, 1).asDiagonal();
  return N * R * N;
}

struct Pair {
  const char* name;
  Vec3 (*cardan)(const Mat3&);
  Vec3 (*convention)(Side, const Vec3&);
};
const Pair kPairs[] = {
    {"shoulder (cardan_xyz)", cardan_xyz<Mat3>, shoulder_angles},
    {"wrist (cardan_yxz)", cardan_yxz<Mat3>, wrist_angles},
    {"thorax (cardan_yxz)", cardan_yxz<Mat3>, thorax_angles},
    {"head (cardan_yxz)", cardan_yxz<Mat3>, head_angles},
    {"neck and spine (cardan_zxy)", cardan_zxy<Mat3>, neck_spine_angles},
};

TEST(NexusAngles, AMirroredPoseReadsTheSameOnTheLeftAndTheRight) {
  std::mt19937_64 rng(7);
  for (const auto& p : kPairs) {
    for (int i = 0; i < 2000; ++i) {
      const Mat3 R_left = random_rotation(rng);
      const Vec3 left = p.convention(Side::Left, p.cardan(R_left));
      const Vec3 right = p.convention(Side::Right, p.cardan(mirrored(R_left)));
      expect_same_angles(left, right, p.name);
      if (::testing::Test::HasFailure()) return;
    }
  }
}

TEST(NexusAngles, TheSidesDifferForAnAsymmetricPose) {
  // Guards the property above against a convention that ignores the side.
  const Mat3 R = rotation_cardan_xyz(Vec3(0.3, 0.2, 0.1));
  for (const auto& p : kPairs) {
    const Vec3 c = p.cardan(R);
    EXPECT_FALSE(p.convention(Side::Left, c).isApprox(p.convention(Side::Right, c), 1e-6))
        << p.name;
  }
}

// The humerus frame of an arm hanging with the elbow bent 90 deg and the forearm forward:
// Z from EJC to SJC, X from the secondary direction (Gram-Schmidt), Y = Z x X.
Mat3 humerus_frame(const Vec3& sjc, const Vec3& ejc, const Vec3& wjc) {
  const Vec3 z = (sjc - ejc).normalized();
  const Vec3 secondary = humerus_secondary_x(ejc, wjc);
  const Vec3 x = (secondary - secondary.dot(z) * z).normalized();
  Mat3 R;
  R.col(0) = x;
  R.col(1) = z.cross(x);
  R.col(2) = z;
  return R;
}

TEST(NexusShoulder, TheNeutralArmReadsZeroNotAHalfTurnOnBothSides) {
  const Mat3 R_lab_thorax = Mat3::Identity();  // X forward, Y left, Z up
  for (Side s : {Side::Left, Side::Right}) {
    const double y = s == Side::Left ? 150.0 : -150.0;
    const Mat3 R_lab_humerus =
        humerus_frame(Vec3(0, y, 1400), Vec3(0, y, 1100), Vec3(250, y, 1100));
    // The humerus X points backwards: a half turn about Z from the thorax.
    EXPECT_TRUE(R_lab_humerus.col(0).isApprox(Vec3(-1, 0, 0)));
    const Vec3 c = cardan_xyz(Mat3(R_lab_thorax.transpose() * R_lab_humerus));
    expect_same_angles(shoulder_angles(s, c), Vec3::Zero(), "neutral shoulder");
  }
}

TEST(NexusShoulder, ArmRaisedForwardIsPositiveFlexionOnBothSides) {
  const Mat3 R_lab_thorax = Mat3::Identity();
  for (Side s : {Side::Left, Side::Right}) {
    const double y = s == Side::Left ? 150.0 : -150.0;
    // The elbow 30 deg forward of the shoulder, the forearm still perpendicular.
    const Vec3 sjc(0, y, 1400);
    const double a = 30.0 / kDegPerRad;
    const Vec3 ejc = sjc + 300.0 * Vec3(std::sin(a), 0, -std::cos(a));
    const Vec3 wjc = ejc + 250.0 * Vec3(std::cos(a), 0, std::sin(a));
    const Vec3 c = cardan_xyz(Mat3(R_lab_thorax.transpose() * humerus_frame(sjc, ejc, wjc)));
    const Vec3 angles = shoulder_angles(s, c);
    EXPECT_NEAR(std::remainder(angles.x(), 2 * kPi), a, 1e-9) << "flexion";
    EXPECT_NEAR(std::remainder(angles.y(), 2 * kPi), 0.0, 1e-9) << "abduction";
    EXPECT_NEAR(std::remainder(angles.z(), 2 * kPi), 0.0, 1e-9) << "rotation";
  }
}

TEST(NexusHeadOffset, TheMeasuredOffsetLevelsAPitchedHeadWhateverItsHeading) {
  for (double yaw : {0.0, 0.7, -2.5, kPi}) {
    for (double pitch : {-0.4, -0.1, 0.0, 0.25, 0.5}) {
      const Mat3 R_lab_head = rotation_z(yaw) * rotation_y(pitch);
      const double offset = head_offset_of(R_lab_head);
      EXPECT_NEAR(offset, -pitch, 1e-12) << "yaw " << yaw;
      const Mat3 levelled = head_with_offset(R_lab_head, offset);
      EXPECT_NEAR(levelled.col(0).z(), 0.0, 1e-12) << "head X axis is level";
      EXPECT_TRUE(levelled.isApprox(rotation_z(yaw), 1e-12));
    }
  }
}

TEST(NexusHeadOffset, TheOffsetTurnsAboutTheHeadsOwnYAxis) {
  const Mat3 R_lab_head = rotation_z(0.4) * rotation_x(0.2);
  const Mat3 turned = head_with_offset(R_lab_head, 0.3);
  EXPECT_TRUE(turned.col(1).isApprox(R_lab_head.col(1), 1e-12)) << "Y axis kept";
  EXPECT_NEAR(turned.col(0).dot(R_lab_head.col(0)), std::cos(0.3), 1e-12);
  // +offset turns X towards -Z of the head (a right-handed turn about Y).
  EXPECT_NEAR(turned.col(0).dot(R_lab_head.col(2)), -std::sin(0.3), 1e-12);
}

TEST(NexusArmSigns, TheLeftArmIsPositiveAndTheRightMirrorsIt) {
  constexpr ArmSigns l = arm_signs(Side::Left), r = arm_signs(Side::Right);
  static_assert(side_sign(Side::Left) == 1.0 && side_sign(Side::Right) == -1.0);
  EXPECT_EQ(l.elbow_chord, 1.0);
  EXPECT_EQ(l.wrist_offset, 1.0);
  EXPECT_EQ(l.clavicle_wand, 1.0);
  EXPECT_EQ(l.hand_y, 1.0);
  EXPECT_EQ(r.elbow_chord, -l.elbow_chord);
  EXPECT_EQ(r.wrist_offset, -l.wrist_offset);
  EXPECT_EQ(r.clavicle_wand, -l.clavicle_wand);
  EXPECT_EQ(r.hand_y, -l.hand_y);
}

TEST(NexusHumerus, TheSecondaryDirectionPointsFromTheWristToTheElbow) {
  EXPECT_TRUE(humerus_secondary_x(Vec3(0, 0, 1100), Vec3(250, 0, 1100)).isApprox(Vec3(-250, 0, 0)));
}

}  // namespace
}  // namespace pigstream::core::nexus
