// The model's pure functions on synthetic geometry with known answers (tests/core/pose.hpp):
// chord function, fixed values, every segment and joint centre, the angle conventions,
// dependency of each output on its markers (every marker dropped in turn), degenerate input.
#include "pigstream/core/model.hpp"
#include "pigstream/core/rotation.hpp"
#include "pose.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <random>
#include <set>
#include <vector>

namespace pigstream::core {
namespace {

using testpose::mirror;

constexpr double kTol = 1e-9;

ModelParams params_plus_x() {
  ModelParams p;
  p.progression = Axis::PosX;
  return p;
}

Kinematics run(const MarkerFrame& f, const ModelParams& p = params_plus_x(),
               const Measurements& m = testpose::measurements()) {
  Kinematics k;
  compute_kinematics(f, fixed_values(m), p, k);
  return k;
}

void expect_vec(const Vec3& actual, const Vec3& expected, double tol = kTol) {
  EXPECT_LE((actual - expected).norm(), tol)
      << "actual " << actual.transpose() << " expected " << expected.transpose();
}

void expect_orthonormal_right_handed(const Mat3& R) {
  EXPECT_LT((R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
}

Vec3 unit(const Vec3& v) { return v.normalized(); }

// ------------------------------------------------------------------ chord

TEST(Chord, KnownAnswerOnBothSides) {
  // Circle of diameter MP = 100 along X, plane fixed by R on +Y, |J - M| = 50:
  // J is 60 deg from MP, J = (25, -+25*sqrt(3), 0); the sign of d picks the side.
  const Vec3 M(0, 0, 0), P(100, 0, 0), R(0, 10, 0);
  const auto pos = chord(M, P, R, 50);
  const auto neg = chord(M, P, R, -50);
  ASSERT_TRUE(pos && neg);
  expect_vec(*pos, {25, -25 * std::sqrt(3.0), 0}, 1e-12);
  expect_vec(*neg, {25, 25 * std::sqrt(3.0), 0}, 1e-12);
}

TEST(Chord, RandomGeometrySatisfiesTheDefinition) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> c(-1000, 1000);
  int checked = 0;
  for (int i = 0; i < 5000; ++i) {
    const Vec3 M(c(rng), c(rng), c(rng)), P(c(rng), c(rng), c(rng)), R(c(rng), c(rng), c(rng));
    const double L = (P - M).norm();
    const double d = std::uniform_real_distribution<double>(-L, L)(rng);
    const auto J = chord(M, P, R, d);
    ASSERT_TRUE(J);
    EXPECT_NEAR((*J - M).norm(), std::abs(d), 1e-9);
    EXPECT_NEAR((*J - M).dot(*J - P) / (L * L), 0.0, 1e-12);
    const Vec3 n = (R - M).cross(P - M).normalized();
    EXPECT_NEAR((*J - M).dot(n), 0.0, 1e-9);
    ++checked;
  }
  EXPECT_EQ(checked, 5000);
}

TEST(Chord, DegenerateGeometryIsNull) {
  const Vec3 M(0, 0, 0), P(100, 0, 0), R(0, 10, 0);
  EXPECT_FALSE(chord(M, P, R, 100.5));            // |d| > |PM|
  EXPECT_FALSE(chord(M, P, R, -101));             // on either side
  EXPECT_FALSE(chord(M, P, Vec3(50, 0, 0), 10));  // R on the line PM
  EXPECT_FALSE(chord(M, M, R, 10));               // P = M
  EXPECT_FALSE(chord(M, P, R, std::nan("")));
  EXPECT_FALSE(chord(Vec3(std::nan(""), 0, 0), P, R, 10));
  EXPECT_TRUE(chord(M, P, R, 100));  // |d| = |PM|: J = P
}

// ------------------------------------------------------------------ fixed values

TEST(FixedValues, OffsetsAddHalfTheMarkerDiameter) {
  Measurements m = testpose::measurements();
  FixedValues f = fixed_values(m);
  EXPECT_EQ(f.marker_diameter, 14);
  EXPECT_EQ(f.shoulder_offset[0], 57);
  EXPECT_EQ(f.elbow_offset[1], 40);
  EXPECT_EQ(f.wrist_offset[0], 30);
  EXPECT_EQ(f.hand_offset[1], 20);
  EXPECT_TRUE(f.side_ok[0] && f.side_ok[1]);
  m.set(Measure::MarkerDiameter, 16);
  f = fixed_values(m);
  EXPECT_EQ(f.shoulder_offset[1], 58);
  EXPECT_EQ(f.elbow_offset[0], 41);
  EXPECT_EQ(f.wrist_offset[1], 31);
  EXPECT_EQ(f.hand_offset[0], 21);
}

TEST(FixedValues, AbsentMeasurementDisablesOnlyItsOffset) {
  Measurements m = testpose::measurements();
  m.clear(Measure::RWristWidth);
  const FixedValues f = fixed_values(m);
  EXPECT_FALSE(f.wrist_ok[1]);
  EXPECT_FALSE(f.side_ok[1]);
  EXPECT_TRUE(f.elbow_ok[1] && f.shoulder_ok[1] && f.hand_ok[1]);
  EXPECT_TRUE(f.side_ok[0]);
}

// ------------------------------------------------------------------ segments

TEST(Segments, ThoraxAxesAreLabAxesAndOriginIsHalfAMarkerBehindClav) {
  const Kinematics k = run(testpose::frame());
  ASSERT_TRUE(k.has(Segment::Thorax));
  expect_vec(k.at(Segment::Thorax).origin, testpose::kThoraxOrigin);
  EXPECT_LT((k.at(Segment::Thorax).R_lab_segment - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  Measurements m16 = testpose::measurements();
  m16.set(Measure::MarkerDiameter, 16);
  expect_vec(run(testpose::frame(), params_plus_x(), m16).at(Segment::Thorax).origin,
             {-8, 0, 1500});
}

TEST(Segments, HeadFrameFromFrontBackLeftRight) {
  const Kinematics k = run(testpose::frame());
  ASSERT_TRUE(k.has(Segment::Head));
  const SegmentPose& h = k.at(Segment::Head);
  expect_vec(h.origin, {50, 0, 1700});
  expect_vec(h.R_lab_segment.col(0), unit(Vec3(150, 0, -20)), 1e-12);
  expect_vec(h.R_lab_segment.col(1), Vec3(0, 1, 0), 1e-12);
  expect_vec(h.R_lab_segment.col(2), unit(Vec3(20, 0, 150)), 1e-12);
}

TEST(Segments, HeadOffsetIsThePitchAndLevelsTheHeadWhenApplied) {
  const auto a = head_offset_angle(testpose::frame());
  ASSERT_TRUE(a);
  EXPECT_NEAR(*a, std::atan2(-20.0, 150.0), 1e-15);
  ModelParams p = params_plus_x();
  p.head_offset_rad = *a;
  const Kinematics k = run(testpose::frame(), p);
  expect_vec(k.at(Segment::Head).R_lab_segment.col(0), Vec3(1, 0, 0), 1e-12);
  expect_vec(k.at(Segment::Head).R_lab_segment.col(1), Vec3(0, 1, 0), 1e-12);
  expect_vec(k.at(Segment::Head).origin, {50, 0, 1700});
}

TEST(Segments, ShoulderJointCentresFromTheChordThroughTheWand) {
  // LSHO is 95 mm left of the thorax origin, offset 57: the SJC makes a 57-76-95 right
  // triangle, 34.2 mm medial and 45.6 mm below LSHO.
  const Kinematics k = run(testpose::frame());
  ASSERT_TRUE(k.has(Joint::LSJC) && k.has(Joint::RSJC));
  expect_vec(k.at(Joint::LSJC), testpose::kLSJC);
  expect_vec(k.at(Joint::RSJC), mirror(testpose::kLSJC));
}

TEST(Segments, ClaviclesPointToTheThoraxOriginWithLeftYUpRightYDown) {
  const Kinematics k = run(testpose::frame());
  const Mat3& L = k.at(Segment::LClavicle).R_lab_segment;
  const Mat3& R = k.at(Segment::RClavicle).R_lab_segment;
  expect_vec(k.at(Segment::LClavicle).origin, testpose::kLSJC);
  expect_vec(L.col(2), {0, -0.8, 0.6}, 1e-12);
  expect_vec(L.col(1), {0, 0.6, 0.8}, 1e-12);
  expect_vec(L.col(0), {1, 0, 0}, 1e-12);
  expect_vec(k.at(Segment::RClavicle).origin, mirror(testpose::kLSJC));
  expect_vec(R.col(2), {0, 0.8, 0.6}, 1e-12);
  expect_vec(R.col(1), {0, 0.6, -0.8}, 1e-12);
  expect_vec(R.col(0), {1, 0, 0}, 1e-12);
}

TEST(Segments, ElbowJointCentresAreMedialOfTheElbowMarkers) {
  const Kinematics k = run(testpose::frame());
  ASSERT_TRUE(k.has(Joint::LEJC) && k.has(Joint::REJC));
  expect_vec(k.at(Joint::LEJC), testpose::kLEJC);
  expect_vec(k.at(Joint::REJC), mirror(testpose::kLEJC));
}

TEST(Segments, WristJointCentresOffsetPerpendicularToBarAndForearm) {
  const MarkerFrame f = testpose::frame();
  const Kinematics k = run(f);
  for (int s = 0; s < 2; ++s) {
    const Joint wjc = s == 0 ? Joint::LWJC : Joint::RWJC;
    const Joint ejc = s == 0 ? Joint::LEJC : Joint::REJC;
    const Vec3 wra = f.at(s == 0 ? Marker::LWRA : Marker::RWRA);
    const Vec3 wrb = f.at(s == 0 ? Marker::LWRB : Marker::RWRB);
    const Vec3 wri = (wra + wrb) / 2;
    ASSERT_TRUE(k.has(wjc));
    const Vec3 off = k.at(wjc) - wri;
    EXPECT_NEAR(off.norm(), 30, 1e-9);
    EXPECT_NEAR(off.dot(wra - wrb), 0, 1e-9);
    EXPECT_NEAR(off.dot(k.at(ejc) - wri), 0, 1e-7);
    // Medial: towards the midline.
    EXPECT_LT(std::abs(k.at(wjc).y()), std::abs(wri.y()));
  }
  expect_vec(k.at(Joint::RWJC), mirror(k.at(Joint::LWJC)));
}

TEST(Segments, ZeroWristWidthPutsTheWristJointCentreHalfAMarkerFromTheBarMidpoint) {
  Measurements m = testpose::measurements();
  m.set(Measure::LWristWidth, 0);
  m.set(Measure::RWristWidth, 0);
  m.set(Measure::LHandThickness, 0);
  m.set(Measure::LShoulderOffset, 0);
  const FixedValues fixed = fixed_values(m);
  EXPECT_TRUE(fixed.wrist_ok[0] && fixed.wrist_ok[1] && fixed.side_ok[0]);
  EXPECT_EQ(fixed.wrist_offset[0], 7.0);  // (0 + 14) / 2
  const MarkerFrame f = testpose::frame();
  const Kinematics k = run(f, params_plus_x(), m);
  for (int s = 0; s < 2; ++s) {
    const Joint wjc = s == 0 ? Joint::LWJC : Joint::RWJC;
    const Vec3 wri =
        (f.at(s == 0 ? Marker::LWRA : Marker::RWRA) + f.at(s == 0 ? Marker::LWRB : Marker::RWRB)) /
        2;
    ASSERT_TRUE(k.has(wjc));
    EXPECT_NEAR((k.at(wjc) - wri).norm(), 7.0, 1e-9);
  }
  // Every output of the zero-measurement side is computed and finite.
  EXPECT_TRUE(k.has(Joint::LSJC) && k.has(Segment::LHand) && k.has(Angle::LWrist));
  EXPECT_TRUE(k.at(Segment::LHand).origin.allFinite());
}

TEST(Segments, HumerusRadiusAndHandFollowTheirDefinitions) {
  const MarkerFrame f = testpose::frame();
  const Kinematics k = run(f);
  for (int s = 0; s < 2; ++s) {
    const bool left = s == 0;
    const Vec3 sjc = k.at(left ? Joint::LSJC : Joint::RSJC);
    const Vec3 ejc = k.at(left ? Joint::LEJC : Joint::REJC);
    const Vec3 wjc = k.at(left ? Joint::LWJC : Joint::RWJC);
    const SegmentPose& hum = k.at(left ? Segment::LHumerus : Segment::RHumerus);
    const SegmentPose& rad = k.at(left ? Segment::LRadius : Segment::RRadius);
    const SegmentPose& hand = k.at(left ? Segment::LHand : Segment::RHand);
    expect_orthonormal_right_handed(hum.R_lab_segment);
    expect_orthonormal_right_handed(rad.R_lab_segment);
    expect_orthonormal_right_handed(hand.R_lab_segment);
    // Humerus: origin EJC, Z to the SJC (straight up here), X along EJC - WJC.
    expect_vec(hum.origin, ejc);
    expect_vec(hum.R_lab_segment.col(2), Vec3(0, 0, 1), 1e-12);
    expect_vec(hum.R_lab_segment.col(0), unit(ejc - wjc), 1e-12);  // EJC - WJC is horizontal
    EXPECT_LT(hum.R_lab_segment.col(2).dot(unit(sjc - ejc)), 1 + 1e-12);
    // Radius: origin WJC, Z to the EJC, Y = humerus Y.
    expect_vec(rad.origin, wjc);
    expect_vec(rad.R_lab_segment.col(2), unit(ejc - wjc), 1e-12);
    expect_vec(rad.R_lab_segment.col(1), hum.R_lab_segment.col(1), 1e-12);
    // Hand: origin from the chord on FIN (offset 20), Z from it to the WJC, Y along the
    // bar: WRI -> WRA on the right, WRA -> WRI on the left.
    const Vec3 fin = f.at(left ? Marker::LFIN : Marker::RFIN);
    const Vec3 wra = f.at(left ? Marker::LWRA : Marker::RWRA);
    const Vec3 wri = (wra + f.at(left ? Marker::LWRB : Marker::RWRB)) / 2;
    EXPECT_NEAR((hand.origin - fin).norm(), 20, 1e-9);
    EXPECT_NEAR((hand.origin - fin).dot(hand.origin - wjc), 0, 1e-9);
    EXPECT_NEAR((hand.origin - fin).dot((wri - fin).cross(wjc - fin).normalized()), 0, 1e-9);
    expect_vec(hand.R_lab_segment.col(2), unit(wjc - hand.origin), 1e-12);
    const Vec3 bar = left ? Vec3(wri - wra) : Vec3(wra - wri);
    EXPECT_GT(hand.R_lab_segment.col(1).dot(bar), 0);
    EXPECT_NEAR(hand.R_lab_segment.col(0).dot(bar), 0, 1e-9);
  }
}

TEST(Segments, PelvisFromAsisAndSacrumOrPsis) {
  MarkerFrame f = testpose::frame();
  const Kinematics k = run(f);
  ASSERT_TRUE(k.has(Segment::Pelvis));
  expect_vec(k.at(Segment::Pelvis).origin, {50, 0, 1000});
  expect_vec(k.at(Segment::Pelvis).R_lab_segment.col(1), {0, 1, 0}, 1e-12);
  expect_vec(k.at(Segment::Pelvis).R_lab_segment.col(0), unit(Vec3(200, 0, -20)), 1e-12);
  f.clear(Marker::SACR);
  EXPECT_FALSE(run(f).has(Segment::Pelvis));
  f.set(Marker::LPSI, {-150, 40, 1020});
  f.set(Marker::RPSI, {-150, -40, 1020});
  const Kinematics k2 = run(f);
  ASSERT_TRUE(k2.has(Segment::Pelvis));
  EXPECT_LT((k2.at(Segment::Pelvis).R_lab_segment - k.at(Segment::Pelvis).R_lab_segment)
                .cwiseAbs()
                .maxCoeff(),
            1e-12);
}

// ------------------------------------------------------------------ angles

TEST(Angles, KnownAnswersOfTheSyntheticPose) {
  const Kinematics k = run(testpose::frame());
  const double head_pitch = std::atan2(20.0, 150.0) * kDegPerRad;
  const double pelvis_tilt = std::atan2(20.0, 200.0) * kDegPerRad;
  for (Angle a : {Angle::LThorax, Angle::RThorax}) expect_vec(k.at(a), {0, 0, 0}, 1e-9);
  for (Angle a : {Angle::LHead, Angle::RHead}) expect_vec(k.at(a), {-head_pitch, 0, 0}, 1e-9);
  for (Angle a : {Angle::LNeck, Angle::RNeck}) expect_vec(k.at(a), {head_pitch, 0, 0}, 1e-9);
  for (Angle a : {Angle::LSpine, Angle::RSpine}) expect_vec(k.at(a), {-pelvis_tilt, 0, 0}, 1e-9);
  for (Angle a : {Angle::LElbow, Angle::RElbow}) expect_vec(k.at(a), {90, 0, 0}, 1e-9);
  // Arms hanging, the humerus turned about Z by psi (its X along EJC - WJC): shoulder
  // angles (0, 0, 180 - psi) on the left, (0, 0, 180 + psi_right) = the same on the right.
  const Vec3 hx = k.at(Segment::LHumerus).R_lab_segment.col(0);
  const double psi = std::atan2(hx.y(), hx.x()) * kDegPerRad;
  for (Angle a : {Angle::LShoulder, Angle::RShoulder}) {
    expect_vec(k.at(a), {0, 0, wrap_deg(180 - psi)}, 1e-9);
  }
}

TEST(Angles, ThoraxFacingAgainstTheProgressionIsTurned180) {
  ModelParams p;
  p.progression = Axis::NegX;
  const Kinematics k = run(testpose::frame(), p);
  expect_vec(k.at(Angle::LThorax), {0, 0, 180}, 1e-9);
  expect_vec(k.at(Angle::RThorax), {0, 0, 180}, 1e-9);
  p.progression = Axis::PosY;  // facing +X with progression +Y: a 90 deg turn
  const Kinematics k2 = run(testpose::frame(), p);
  EXPECT_NEAR(std::abs(k2.at(Angle::LThorax).z()), 90, 1e-9);
  EXPECT_NEAR(k2.at(Angle::LThorax).z(), -k2.at(Angle::RThorax).z(), 1e-9);
}

TEST(Angles, ElbowFlexionBeyond90DegreesIsNotFolded) {
  MarkerFrame f = testpose::frame();
  // Raise the left wrist bar and finger so the forearm points forward and up (135 deg).
  const Vec3 lelb = f.at(Marker::LELB);
  const Vec3 shift = Vec3(-250, 0, 0) + 250 * Vec3(std::cos(kPi / 4), 0, std::sin(kPi / 4));
  for (Marker m : {Marker::LWRA, Marker::LWRB, Marker::LFIN}) f.set(m, f.at(m) + shift);
  (void)lelb;
  const Kinematics k = run(f);
  ASSERT_TRUE(k.has(Angle::LElbow));
  EXPECT_GT(k.at(Angle::LElbow).x(), 120);
  EXPECT_LT(k.at(Angle::LElbow).x(), 150);
}

// Mirrors a frame in the sagittal plane (y -> -y) and swaps left and right markers.
MarkerFrame mirrored(const MarkerFrame& in) {
  static const std::pair<Marker, Marker> kPairs[] = {
      {Marker::LFHD, Marker::RFHD}, {Marker::LBHD, Marker::RBHD}, {Marker::LSHO, Marker::RSHO},
      {Marker::LELB, Marker::RELB}, {Marker::LWRA, Marker::RWRA}, {Marker::LWRB, Marker::RWRB},
      {Marker::LFIN, Marker::RFIN}, {Marker::LASI, Marker::RASI}, {Marker::LPSI, Marker::RPSI}};
  MarkerFrame out = in;
  for (auto& p : out.p_lab) p = mirror(p);
  for (auto [a, b] : kPairs) {
    const auto ia = static_cast<std::size_t>(a), ib = static_cast<std::size_t>(b);
    std::swap(out.p_lab[ia], out.p_lab[ib]);
    const bool pa = out.present[ia];
    out.present[ia] = out.present[ib];
    out.present[ib] = pa;
  }
  return out;
}

TEST(Angles, MirroredPoseSwapsLeftAndRightOutputs) {
  // Nexus's sign conventions make each left output equal the right output of the
  // mirrored subject. Random asymmetric poses around the synthetic one.
  std::mt19937_64 rng(11);
  std::normal_distribution<double> jitter(0, 8);
  const std::pair<Angle, Angle> kPairs[] = {
      {Angle::LHead, Angle::RHead},         {Angle::LThorax, Angle::RThorax},
      {Angle::LNeck, Angle::RNeck},         {Angle::LSpine, Angle::RSpine},
      {Angle::LShoulder, Angle::RShoulder}, {Angle::LElbow, Angle::RElbow},
      {Angle::LWrist, Angle::RWrist}};
  for (int i = 0; i < 200; ++i) {
    MarkerFrame f = testpose::frame();
    for (auto& p : f.p_lab) p += Vec3(jitter(rng), jitter(rng), jitter(rng));
    const Kinematics k = run(f);
    const Kinematics km = run(mirrored(f));
    for (auto [l, r] : kPairs) {
      ASSERT_TRUE(k.has(l) && km.has(r)) << name(l);
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(wrap_deg(k.at(l)[c] - km.at(r)[c]), 0, 1e-8) << name(l) << " component " << c;
        EXPECT_NEAR(wrap_deg(k.at(r)[c] - km.at(l)[c]), 0, 1e-8) << name(r) << " component " << c;
      }
    }
  }
}

TEST(Angles, WristComponentsRecomposeTheRadiusToHandRotation) {
  const Kinematics k = run(testpose::frame());
  const Vec3 l = k.at(Angle::LWrist) / kDegPerRad;
  const Vec3 r = k.at(Angle::RWrist) / kDegPerRad;
  const Mat3 RL =
      k.at(Segment::LRadius).R_lab_segment.transpose() * k.at(Segment::LHand).R_lab_segment;
  const Mat3 RR =
      k.at(Segment::RRadius).R_lab_segment.transpose() * k.at(Segment::RHand).R_lab_segment;
  // Left (alpha, -beta, -gamma), right (alpha, beta, gamma) of cardan_yxz.
  EXPECT_LT((rotation_cardan_yxz(Vec3(l.x(), -l.y(), -l.z())) - RL).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((rotation_cardan_yxz(r) - RR).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Angles, RigidMotionOfTheSubjectLeavesJointAnglesUnchanged) {
  const Mat3 R = rotation_z(0.7) * rotation_x(0.1) * rotation_y(-0.2);
  const Vec3 t(1234.5, -987.6, 55.5);
  const MarkerFrame f = testpose::frame();
  const Kinematics k = run(f);
  const Kinematics km = run(testpose::moved(f, R, t));
  for (std::size_t j = 0; j < kJointCount; ++j) {
    expect_vec(km.joints[j], R * k.joints[j] + t, 1e-9);
  }
  for (std::size_t s = 0; s < kSegmentCount; ++s) {
    EXPECT_LT(
        (km.segments[s].R_lab_segment - R * k.segments[s].R_lab_segment).cwiseAbs().maxCoeff(),
        1e-12);
  }
  for (Angle a : {Angle::LNeck, Angle::RNeck, Angle::LSpine, Angle::RSpine, Angle::LShoulder,
                  Angle::RShoulder, Angle::LElbow, Angle::RElbow, Angle::LWrist, Angle::RWrist}) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(wrap_deg(km.at(a)[c] - k.at(a)[c]), 0, 1e-8) << name(a);
  }
}

// ------------------------------------------------------------------ dependencies and gaps

using MarkerSet = std::set<Marker>;
const MarkerSet kHead{Marker::LFHD, Marker::RFHD, Marker::LBHD, Marker::RBHD};
const MarkerSet kThorax{Marker::C7, Marker::T10, Marker::CLAV, Marker::STRN};
const MarkerSet kPelvis{Marker::LASI, Marker::RASI, Marker::SACR};

MarkerSet join(std::initializer_list<MarkerSet> sets) {
  MarkerSet out;
  for (const auto& s : sets) out.insert(s.begin(), s.end());
  return out;
}

// The dependency table of docs/model.md, written out independently of the model.
struct Table {
  std::map<Joint, MarkerSet> joints;
  std::map<Segment, MarkerSet> segments;
  std::map<Angle, MarkerSet> angles;
};
Table dependency_table() {
  Table t;
  t.segments[Segment::Head] = kHead;
  t.segments[Segment::Thorax] = kThorax;
  t.segments[Segment::Pelvis] = kPelvis;
  for (int s = 0; s < 2; ++s) {
    const bool l = s == 0;
    const MarkerSet sjc = join({kThorax, {l ? Marker::LSHO : Marker::RSHO}});
    const MarkerSet arm = join({sjc,
                                {l ? Marker::LELB : Marker::RELB, l ? Marker::LWRA : Marker::RWRA,
                                 l ? Marker::LWRB : Marker::RWRB}});
    const MarkerSet hand = join({arm, {l ? Marker::LFIN : Marker::RFIN}});
    t.joints[l ? Joint::LSJC : Joint::RSJC] = sjc;
    t.joints[l ? Joint::LEJC : Joint::REJC] = arm;
    t.joints[l ? Joint::LWJC : Joint::RWJC] = arm;
    t.segments[l ? Segment::LClavicle : Segment::RClavicle] = sjc;
    t.segments[l ? Segment::LHumerus : Segment::RHumerus] = arm;
    t.segments[l ? Segment::LRadius : Segment::RRadius] = arm;
    t.segments[l ? Segment::LHand : Segment::RHand] = hand;
    t.angles[l ? Angle::LShoulder : Angle::RShoulder] = arm;
    t.angles[l ? Angle::LElbow : Angle::RElbow] = arm;
    t.angles[l ? Angle::LWrist : Angle::RWrist] = hand;
    t.angles[l ? Angle::LHead : Angle::RHead] = kHead;
    t.angles[l ? Angle::LThorax : Angle::RThorax] = kThorax;
    t.angles[l ? Angle::LNeck : Angle::RNeck] = join({kHead, kThorax});
    t.angles[l ? Angle::LSpine : Angle::RSpine] = join({kPelvis, kThorax});
  }
  return t;
}

bool same_bits(const Vec3& a, const Vec3& b) {
  return std::memcmp(a.data(), b.data(), sizeof(double) * 3) == 0;
}
bool same_bits(const SegmentPose& a, const SegmentPose& b) {
  return same_bits(a.origin, b.origin) &&
         std::memcmp(a.R_lab_segment.data(), b.R_lab_segment.data(), sizeof(double) * 9) == 0;
}

// Outputs depending on the dropped marker `m` are null; all others bit-identical to k0.
template <class Output>
void expect_only_dependents_null(const std::map<Output, MarkerSet>& table, Marker m,
                                 const Kinematics& k, const Kinematics& k0) {
  for (const auto& [o, deps] : table) {
    if (deps.count(m)) {
      EXPECT_FALSE(k.has(o)) << name(m) << " dropped, " << name(o) << " still valid";
    } else {
      ASSERT_TRUE(k.has(o)) << name(m) << " dropped, " << name(o) << " lost";
      EXPECT_TRUE(same_bits(k.at(o), k0.at(o))) << name(m) << " dropped changed " << name(o);
    }
  }
}

TEST(Gaps, EveryDroppedMarkerNullsExactlyItsDependentsAndLeavesTheRestBitIdentical) {
  const Table t = dependency_table();
  ModelParams p = params_plus_x();
  p.head_offset_rad = 0.2;
  const MarkerFrame full = testpose::frame();
  const Kinematics k0 = run(full, p);
  ASSERT_EQ(k0.joint_valid.count(), kJointCount);
  ASSERT_EQ(k0.segment_valid.count(), kSegmentCount);
  ASSERT_EQ(k0.angle_valid.count(), kAngleCount);
  for (std::size_t mi = 0; mi < kMarkerCount; ++mi) {
    const Marker m = static_cast<Marker>(mi);
    if (m == Marker::LPSI || m == Marker::RPSI) continue;  // not in the frame
    MarkerFrame f = full;
    f.clear(m);
    const Kinematics k = run(f, p);
    expect_only_dependents_null(t.joints, m, k, k0);
    expect_only_dependents_null(t.segments, m, k, k0);
    expect_only_dependents_null(t.angles, m, k, k0);
  }
}

// The synthetic pose turned about random axes and moved, every marker jittered by ~5 mm.
MarkerFrame random_pose(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> turn(-3.2, 3.2);
  std::normal_distribution<double> jitter(0.0, 5.0);
  MarkerFrame f =
      testpose::moved(testpose::frame(), rotation_cardan_xyz(Vec3(turn(rng), turn(rng), turn(rng))),
                      Vec3(jitter(rng) * 100, jitter(rng) * 100, 0));
  for (auto& q : f.p_lab) q += Vec3(jitter(rng), jitter(rng), jitter(rng));
  return f;
}
ModelParams params_with_head_offset() {
  ModelParams p = params_plus_x();
  p.head_offset_rad = 0.2;
  return p;
}

// The model computes both arms together (two SSE2 lanes where available) and one arm alone
// when the other fails at some stage: the surviving arm's outputs must not depend on which.
TEST(Gaps, OneArmFailingAtAnyStageLeavesTheOtherArmBitIdenticalOverRandomPoses) {
  std::mt19937_64 rng(13);
  const ModelParams p = params_with_head_offset();
  for (int i = 0; i < 2000; ++i) {
    const MarkerFrame full = random_pose(rng);
    const Kinematics k0 = run(full, p);
    const bool left_fails = i % 2 == 0;  // the arm made to fail; the other is compared
    const auto side = [&](Marker l, Marker r) { return left_fails ? l : r; };
    MarkerFrame f = full;
    switch ((i / 2) % 5) {
      case 0:  // shoulder stage: no shoulder marker
        f.clear(side(Marker::LSHO, Marker::RSHO));
        break;
      case 1:  // elbow and wrist stage: the wrist bar has no direction
        f.set(side(Marker::LWRA, Marker::RWRA), f.at(side(Marker::LWRB, Marker::RWRB)));
        break;
      case 2:  // elbow and wrist stage: a finite marker whose arithmetic overflows
        f.set(side(Marker::LWRB, Marker::RWRB), Vec3(1e300, -1e300, 1e300));
        break;
      case 3:  // hand stage: no finger marker
        f.clear(side(Marker::LFIN, Marker::RFIN));
        break;
      case 4:  // hand stage: the finger on the wrist bar's midpoint
        f.set(side(Marker::LFIN, Marker::RFIN),
              (f.at(side(Marker::LWRA, Marker::RWRA)) + f.at(side(Marker::LWRB, Marker::RWRB))) *
                  0.5);
        break;
    }
    const Kinematics k = run(f, p);
    // The compared arm's outputs: same validity, same bits.
    const auto expect_kept = [&](auto left, auto right) {
      const auto o = left_fails ? right : left;
      ASSERT_EQ(k.has(o), k0.has(o)) << i << " " << name(o);
      if (k0.has(o)) {
        EXPECT_TRUE(same_bits(k.at(o), k0.at(o))) << i << " " << name(o);
      }
    };
    expect_kept(Joint::LSJC, Joint::RSJC);
    expect_kept(Joint::LEJC, Joint::REJC);
    expect_kept(Joint::LWJC, Joint::RWJC);
    expect_kept(Segment::LClavicle, Segment::RClavicle);
    expect_kept(Segment::LHumerus, Segment::RHumerus);
    expect_kept(Segment::LRadius, Segment::RRadius);
    expect_kept(Segment::LHand, Segment::RHand);
    expect_kept(Angle::LShoulder, Angle::RShoulder);
    expect_kept(Angle::LElbow, Angle::RElbow);
    expect_kept(Angle::LWrist, Angle::RWrist);
    // The failing arm did fail at its stage (so the comparison ran the one-arm path).
    const Segment failed = left_fails ? Segment::LHand : Segment::RHand;
    EXPECT_FALSE(k.has(failed)) << i;
    EXPECT_TRUE(k0.has(failed)) << i;
  }
}

// The head and thorax frames are built in the two lanes of SSE2 registers when both have
// their markers (core/src/model.cpp): one of them failing (so both are built one by one)
// must leave the other, and everything computed from it, bit for bit the same.
TEST(Gaps, HeadOrThoraxFailingLeavesTheOtherBitIdenticalOverRandomPoses) {
  std::mt19937_64 rng(17);
  const ModelParams p = params_with_head_offset();
  for (int i = 0; i < 2000; ++i) {
    const bool head_fails = i % 2 == 0;  // else the thorax fails
    MarkerFrame f = random_pose(rng);
    const Kinematics k0 = run(f, p);  // both frames in lanes
    switch ((i / 2) % 3) {
      case 0:  // a marker missing
        f.clear(head_fails ? Marker::LFHD : Marker::C7);
        break;
      case 1:  // no first axis
        if (head_fails) {
          f.set(Marker::LFHD, f.at(Marker::LBHD));
          f.set(Marker::RFHD, f.at(Marker::RBHD));
        } else {
          f.set(Marker::CLAV, f.at(Marker::STRN));
          f.set(Marker::C7, f.at(Marker::T10));
        }
        break;
      case 2:  // a finite marker whose arithmetic overflows
        f.set(head_fails ? Marker::LBHD : Marker::T10, Vec3(1e300, -1e300, 1e300));
        break;
    }
    const Kinematics k = run(f, p);
    const auto expect_kept = [&](auto o) {
      ASSERT_EQ(k.has(o), k0.has(o)) << i << " " << name(o);
      if (k0.has(o)) {
        EXPECT_TRUE(same_bits(k.at(o), k0.at(o))) << i << " " << name(o);
      }
    };
    if (head_fails) {
      EXPECT_FALSE(k.has(Segment::Head)) << i;
      for (Segment s : {Segment::Thorax, Segment::LClavicle, Segment::RHumerus, Segment::LHand})
        expect_kept(s);
      for (Joint j : {Joint::LSJC, Joint::REJC, Joint::LWJC}) expect_kept(j);
      for (Angle a : {Angle::LThorax, Angle::RThorax, Angle::LShoulder, Angle::RShoulder,
                      Angle::LElbow, Angle::RWrist, Angle::LSpine})
        expect_kept(a);
    } else {
      EXPECT_FALSE(k.has(Segment::Thorax)) << i;
      expect_kept(Segment::Head);
      expect_kept(Angle::LHead);
      expect_kept(Angle::RHead);
    }
  }
}

TEST(Gaps, NonFiniteMarkerCountsAsOccluded) {
  MarkerFrame f = testpose::frame();
  f.set(Marker::LELB, Vec3(std::nan(""), 0, 0));
  const Kinematics k = run(f);
  EXPECT_FALSE(k.has(Joint::LEJC));
  EXPECT_FALSE(k.has(Angle::LElbow));
  EXPECT_TRUE(k.has(Joint::LSJC));
  EXPECT_TRUE(k.has(Joint::REJC));
}

TEST(Gaps, MissingElbowWidthNullsTheArmBelowTheShoulderOnThatSideOnly) {
  Measurements m = testpose::measurements();
  m.clear(Measure::LElbowWidth);
  const Kinematics k = run(testpose::frame(), params_plus_x(), m);
  EXPECT_TRUE(k.has(Joint::LSJC));
  EXPECT_TRUE(k.has(Segment::LClavicle));
  for (Joint j : {Joint::LEJC, Joint::LWJC}) EXPECT_FALSE(k.has(j));
  for (Segment s : {Segment::LHumerus, Segment::LRadius, Segment::LHand}) EXPECT_FALSE(k.has(s));
  for (Angle a : {Angle::LShoulder, Angle::LElbow, Angle::LWrist}) EXPECT_FALSE(k.has(a));
  EXPECT_TRUE(k.has(Angle::RWrist));
}

TEST(Gaps, HeadOutputsWaitForARequiredOffset) {
  ModelParams p = params_plus_x();
  p.head_needs_offset = true;
  const Kinematics k = run(testpose::frame(), p);
  EXPECT_FALSE(k.has(Segment::Head));
  EXPECT_FALSE(k.has(Angle::LHead));
  EXPECT_FALSE(k.has(Angle::RNeck));
  EXPECT_TRUE(k.has(Angle::LThorax));
  p.head_offset_rad = 0.1;
  EXPECT_TRUE(run(testpose::frame(), p).has(Angle::LNeck));
  p.head_offset_rad = std::nan("");  // never turns into NaN outputs
  EXPECT_FALSE(run(testpose::frame(), p).has(Segment::Head));
}

TEST(Gaps, NoProgressionNullsOnlyHeadAndThoraxAngles) {
  const Kinematics k = run(testpose::frame(), ModelParams{});
  for (Angle a : {Angle::LHead, Angle::RHead, Angle::LThorax, Angle::RThorax})
    EXPECT_FALSE(k.has(a));
  EXPECT_EQ(k.angle_valid.count(), kAngleCount - 4);
  EXPECT_FALSE(k.progression);
}

// ------------------------------------------------------------------ degenerate geometry

bool all_valid_finite(const Kinematics& k) {
  for (std::size_t j = 0; j < kJointCount; ++j) {
    if (k.joint_valid[j] && !k.joints[j].allFinite()) return false;
  }
  for (std::size_t s = 0; s < kSegmentCount; ++s) {
    if (k.segment_valid[s] &&
        !(k.segments[s].origin.allFinite() && k.segments[s].R_lab_segment.allFinite())) {
      return false;
    }
  }
  for (std::size_t a = 0; a < kAngleCount; ++a) {
    if (k.angle_valid[a] && !k.angles_deg[a].allFinite()) return false;
  }
  return true;
}

TEST(Degenerate, CoincidentMarkersGiveNullNeverNaN) {
  MarkerFrame f = testpose::frame();
  f.set(Marker::RFHD, f.at(Marker::LFHD));
  f.set(Marker::RBHD, f.at(Marker::LBHD));  // no left-right head direction
  f.set(Marker::STRN, f.at(Marker::CLAV));
  f.set(Marker::T10, f.at(Marker::C7));  // thorax Z and X parallel
  const Kinematics k = run(f);
  EXPECT_FALSE(k.has(Segment::Head));
  EXPECT_FALSE(k.has(Segment::Thorax));
  EXPECT_FALSE(k.has(Joint::LSJC));
  EXPECT_TRUE(all_valid_finite(k));
}

TEST(Degenerate, ShoulderOffsetLongerThanMarkerToOriginGivesNull) {
  MarkerFrame f = testpose::frame();
  f.set(Marker::LSHO, testpose::kThoraxOrigin + Vec3(0, 50, 0));  // 50 mm < offset 57
  const Kinematics k = run(f);
  EXPECT_FALSE(k.has(Joint::LSJC));
  EXPECT_FALSE(k.has(Angle::LWrist));
  EXPECT_TRUE(k.has(Joint::RSJC));
  EXPECT_TRUE(all_valid_finite(k));
}

TEST(Degenerate, RandomGarbageNeverProducesNaN) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> c(-2, 2);
  std::uniform_int_distribution<int> pick(0, 3);
  for (int i = 0; i < 3000; ++i) {
    MarkerFrame f;
    for (std::size_t m = 0; m < kMarkerCount; ++m) {
      // Few distinct points so that coincidences and collinearity are common.
      const int kind = pick(rng);
      const Vec3 p = kind == 0 ? Vec3::Zero() : Vec3(std::round(c(rng)), std::round(c(rng)), 0);
      f.set(static_cast<Marker>(m), p * 100);
    }
    ModelParams p = params_plus_x();
    p.head_offset_rad = 0.3;
    ASSERT_TRUE(all_valid_finite(run(f, p)));
  }
}

TEST(InputConvention, YUpMetresBecomeZUpMillimetres) {
  MarkerFrame f;
  f.set(Marker::C7, {0.1, 1.5, -0.2});
  to_lab_mm({UpAxis::Y, Units::Metres}, f);
  expect_vec(f.at(Marker::C7), {100, 200, 1500}, 1e-12);
  to_lab_mm({}, f);
  expect_vec(f.at(Marker::C7), {100, 200, 1500}, 0);
}

TEST(Progression, SnapToAxisPicksTheLargerHorizontalComponent) {
  EXPECT_EQ(snap_to_axis({10, 3, 100}), Axis::PosX);
  EXPECT_EQ(snap_to_axis({-10, 3, 0}), Axis::NegX);
  EXPECT_EQ(snap_to_axis({std::cos(0.9), std::sin(0.9), 0}), Axis::PosY);    // 51.6 deg
  EXPECT_EQ(snap_to_axis({std::cos(0.72), std::sin(0.72), 0}), Axis::PosX);  // 41 deg
  EXPECT_EQ(snap_to_axis({1, -20, 0}), Axis::NegY);
  EXPECT_FALSE(snap_to_axis({0, 0, 5}));
  EXPECT_EQ(R_lab_progression(Axis::PosY) * Vec3::UnitX(), Vec3::UnitY());
  EXPECT_EQ(R_lab_progression(Axis::NegY) * Vec3::UnitX(), -Vec3::UnitY());
  EXPECT_EQ(R_lab_progression(Axis::NegX) * Vec3::UnitX(), -Vec3::UnitX());
}

}  // namespace
}  // namespace pigstream::core

namespace pigstream::core {
namespace {

// The rotation an output triple stands for, rebuilt through the conventions table:
// continuity must only ever pick another writing of the same rotation.
Mat3 thorax_rotation_of(const Vec3& left_deg) {
  const Vec3 r = left_deg / kDegPerRad;
  return rotation_cardan_yxz(Vec3(r.x(), r.y(), -r.z()));
}

double max_abs_diff(const Vec3& a, const Vec3& b) { return (a - b).cwiseAbs().maxCoeff(); }

TEST(Continuity, UnwrapsThroughPlusMinus180) {
  // Thorax z turning steadily through 180: the principal wraps to -179, the written
  // value keeps going (181, 182, ...), the rotation unchanged.
  Vec3 prev(10, 5, 170);
  for (int i = 1; i <= 30; ++i) {
    const double z = 170 + i;
    const Vec3 principal(10, 5, wrap_deg(z));
    const Vec3 written = continuous_angle_deg(Angle::LThorax, principal, prev);
    EXPECT_NEAR(written.z(), z, 1e-9) << i;
    EXPECT_NEAR(written.x(), 10, 1e-9);
    EXPECT_TRUE(thorax_rotation_of(written).isApprox(thorax_rotation_of(principal), 1e-12));
    prev = written;
  }
}

TEST(Continuity, StaysOnTheOtherBranchThroughGimbal) {
  // A thorax rotation whose beta passes through 90 deg and comes back beyond it: the
  // arcsine folds beta back below 90 and flips alpha and gamma by 180; continuity writes
  // beta 91, 92, ... with alpha and gamma unflipped, the same rotation.
  Vec3 prev;
  for (int i = 0; i <= 40; ++i) {
    const double beta = 70.5 + i;  // 70.5 .. 110.5 deg (never exactly 90)
    const Vec3 truth_rad(0.3, beta / kDegPerRad, -0.2);
    const Mat3 R = rotation_cardan_yxz(truth_rad);
    const Vec3 c = cardan_yxz(R) * kDegPerRad;
    const Vec3 principal(c.x(), c.y(), -c.z());  // LThorax (alpha, beta, -gamma)
    const Vec3 written = i == 0 ? principal : continuous_angle_deg(Angle::LThorax, principal, prev);
    EXPECT_NEAR(written.y(), beta, 1e-6) << "beta " << beta;
    EXPECT_NEAR(written.x(), 0.3 * kDegPerRad, 1e-6) << "beta " << beta;
    EXPECT_TRUE(thorax_rotation_of(written).isApprox(R, 1e-9)) << "beta " << beta;
    prev = written;
  }
}

TEST(Continuity, PicksByTheLargestComponentDifference) {
  // Principal (0, 80, 0) against previous (170, 100, 175): the other solution
  // (180, 100, 180) differs by at most 10, the principal by 175.
  const Vec3 w = continuous_angle_deg(Angle::LThorax, Vec3(0, 80, 0), Vec3(170, 100, 175));
  EXPECT_LT(max_abs_diff(w, Vec3(180, 100, 180)), 1e-12);
  // The shoulder's beta is its x component.
  const Vec3 s = continuous_angle_deg(Angle::LShoulder, Vec3(80, 0, 0), Vec3(100, 170, 175));
  EXPECT_LT(max_abs_diff(s, Vec3(100, 180, 180)), 1e-12);
  // A sum of differences would pick differently here; the rule does not: principal
  // (0, 0, 0), previous (100, 80, 100) -> other (180, 180, 180) has largest diff 100,
  // principal 100: a tie keeps the principal.
  EXPECT_LT(max_abs_diff(continuous_angle_deg(Angle::LNeck, Vec3(0, 0, 0), Vec3(100, 80, 100)),
                         Vec3(0, 0, 0)),
            1e-12);
}

TEST(Continuity, ElbowFlexionIsOnlyUnwrapped) {
  EXPECT_EQ(continuous_angle_deg(Angle::LElbow, Vec3(95, 0, 0), Vec3(89, 0, 0)), Vec3(95, 0, 0));
  EXPECT_EQ(continuous_angle_deg(Angle::RElbow, Vec3(-178, 0, 0), Vec3(179, 0, 0)),
            Vec3(182, 0, 0));
}

}  // namespace
}  // namespace pigstream::core
