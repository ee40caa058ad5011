// The biofeedback target evaluator (core/targets.hpp): output names, band distance, the
// hold clock, null outputs, validation.
#include "pigstream/core/targets.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace pigstream::core {
namespace {

Kinematics with_left_elbow(double flexion_deg) {
  Kinematics k;
  k.angles_deg[static_cast<std::size_t>(Angle::LElbow)] = Vec3(flexion_deg, 1, 2);
  k.angle_valid.set(static_cast<std::size_t>(Angle::LElbow));
  return k;
}

Target elbow(double low, double high, std::optional<double> hold = {}) {
  Target t;
  t.name = "elbow";
  t.output = *target_output_from_name("LElbowAngles.x");
  t.low = low;
  t.high = high;
  t.hold_s = hold;
  return t;
}

TEST(TargetOutputNames, RoundTripEveryAngleComponentAndJointInThorax) {
  for (std::size_t a = 0; a < kAngleCount; ++a) {
    for (char c : {'x', 'y', 'z'}) {
      std::string n(name(static_cast<Angle>(a)));
      n.push_back('.');
      n.push_back(c);
      const auto o = target_output_from_name(n);
      ASSERT_TRUE(o) << n;
      EXPECT_EQ(target_output_name(*o), n);
    }
  }
  for (std::size_t j = 0; j < kJointCount; ++j) {
    std::string n(name(static_cast<Joint>(j)));
    n.append(".thorax.z");
    const auto o = target_output_from_name(n);
    ASSERT_TRUE(o) << n;
    EXPECT_EQ(o->kind, TargetOutput::Kind::JointInThorax);
    EXPECT_EQ(target_output_name(*o), n);
  }
}

TEST(TargetOutputNames, RejectsUnknownOutputsAndComponents) {
  for (const char* bad : {"", "LElbowAngles", "LElbowAngles.w", "LElbowAngles.xx", "Elbow.x",
                          "LWJC.x", "LWJC.thorax", "Thorax.thorax.x", "lelbowangles.x"}) {
    EXPECT_FALSE(target_output_from_name(bad)) << bad;
  }
}

TEST(TargetValue, JointInThoraxIsTheJointInTheThoraxFrame) {
  Kinematics k;
  SegmentPose& thorax = k.segments[static_cast<std::size_t>(Segment::Thorax)];
  thorax.origin = Vec3(100, 200, 300);
  // Thorax rotated 90 deg about lab Z: its x axis is lab +Y, its y axis lab -X.
  thorax.R_lab_segment << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  k.segment_valid.set(static_cast<std::size_t>(Segment::Thorax));
  k.joints[static_cast<std::size_t>(Joint::LWJC)] = Vec3(100 - 30, 200 + 50, 300 - 400);
  k.joint_valid.set(static_cast<std::size_t>(Joint::LWJC));
  const auto x = target_value(k, *target_output_from_name("LWJC.thorax.x"));
  const auto y = target_value(k, *target_output_from_name("LWJC.thorax.y"));
  const auto z = target_value(k, *target_output_from_name("LWJC.thorax.z"));
  ASSERT_TRUE(x && y && z);
  EXPECT_NEAR(*x, 50, 1e-12);
  EXPECT_NEAR(*y, 30, 1e-12);
  EXPECT_NEAR(*z, -400, 1e-12);
  k.segment_valid.reset(static_cast<std::size_t>(Segment::Thorax));
  EXPECT_FALSE(target_value(k, *target_output_from_name("LWJC.thorax.x")))
      << "no thorax, no joint in the thorax frame";
}

TEST(BandDistance, IsZeroInsideAndSignedOutside) {
  EXPECT_EQ(band_distance(5, 0, 10), 0);
  EXPECT_EQ(band_distance(0, 0, 10), 0);
  EXPECT_EQ(band_distance(10, 0, 10), 0);
  EXPECT_EQ(band_distance(12.5, 0, 10), 2.5);
  EXPECT_EQ(band_distance(-3, 0, 10), -3);
}

TEST(TargetEvaluator, HoldCountsFromEnteringTheBandAndRestartsOnLeaving) {
  TargetEvaluator ev;
  ev.set({elbow(80, 100, 0.5)});
  std::vector<TargetVerdict> v;
  ev.evaluate(with_left_elbow(70), 0.0, v);
  ASSERT_EQ(v.size(), 1u);
  EXPECT_TRUE(v[0].valid);
  EXPECT_FALSE(v[0].in_band);
  EXPECT_DOUBLE_EQ(v[0].distance, -10);
  EXPECT_EQ(v[0].held_s, 0);
  ev.evaluate(with_left_elbow(90), 1.0, v);
  EXPECT_TRUE(v[0].in_band);
  EXPECT_EQ(v[0].held_s, 0);
  EXPECT_FALSE(v[0].hold_met);
  ev.evaluate(with_left_elbow(95), 1.25, v);
  EXPECT_DOUBLE_EQ(v[0].held_s, 0.25);
  EXPECT_FALSE(v[0].hold_met);
  ev.evaluate(with_left_elbow(99), 1.5, v);
  EXPECT_DOUBLE_EQ(v[0].held_s, 0.5);
  EXPECT_TRUE(v[0].hold_met);
  ev.evaluate(with_left_elbow(101), 1.6, v);
  EXPECT_FALSE(v[0].in_band);
  EXPECT_DOUBLE_EQ(v[0].distance, 1);
  EXPECT_EQ(v[0].held_s, 0);
  ev.evaluate(with_left_elbow(90), 1.7, v);
  EXPECT_EQ(v[0].held_s, 0) << "re-entering starts a new hold";
}

TEST(TargetEvaluator, LeftCountsEveryLeaveOnEveryFrameAcrossFramesWithoutValue) {
  TargetEvaluator ev;
  ev.set({elbow(80, 100)});
  std::vector<TargetVerdict> v;
  ev.evaluate(with_left_elbow(70), 0.0, v);
  EXPECT_EQ(v[0].left, 0u) << "starting outside is not a leave";
  ev.evaluate(with_left_elbow(90), 0.001, v);
  ev.evaluate(with_left_elbow(101), 0.002, v);  // left for one frame only
  EXPECT_EQ(v[0].left, 1u);
  ev.evaluate(with_left_elbow(102), 0.003, v);
  EXPECT_EQ(v[0].left, 1u) << "staying outside is one leave";
  ev.evaluate(with_left_elbow(90), 0.004, v);
  EXPECT_EQ(v[0].left, 1u);
  ev.evaluate(Kinematics{}, 0.005, v);  // no value: neither in nor out
  EXPECT_EQ(v[0].left, 1u) << "the count is reported in frames without a value";
  ev.evaluate(with_left_elbow(79), 0.006, v);
  EXPECT_EQ(v[0].left, 2u) << "in band, no value, out of band is a leave";
  ev.set({elbow(80, 100)});  // unchanged: keeps its count
  ev.evaluate(with_left_elbow(79), 0.007, v);
  EXPECT_EQ(v[0].left, 2u);
  ev.set({elbow(81, 100)});  // changed: starts afresh
  ev.evaluate(with_left_elbow(79), 0.008, v);
  EXPECT_EQ(v[0].left, 0u);
}

TEST(TargetEvaluator, NullOutputIsNoVerdictAndRestartsTheHold) {
  TargetEvaluator ev;
  ev.set({elbow(80, 100)});
  std::vector<TargetVerdict> v;
  ev.evaluate(with_left_elbow(90), 0.0, v);
  ev.evaluate(Kinematics{}, 0.1, v);
  EXPECT_FALSE(v[0].valid);
  EXPECT_FALSE(v[0].in_band);
  ev.evaluate(with_left_elbow(90), 0.2, v);
  EXPECT_EQ(v[0].held_s, 0);
}

TEST(TargetEvaluator, TimeGoingBackRestartsHolds) {
  TargetEvaluator ev;
  ev.set({elbow(80, 100)});
  std::vector<TargetVerdict> v;
  ev.evaluate(with_left_elbow(90), 10.0, v);
  ev.evaluate(with_left_elbow(90), 11.0, v);
  EXPECT_DOUBLE_EQ(v[0].held_s, 1);
  ev.evaluate(with_left_elbow(90), 0.5, v);  // a replay started again
  EXPECT_EQ(v[0].held_s, 0);
}

TEST(TargetEvaluator, UnchangedTargetsKeepTheirHoldWhenTheSetChanges) {
  TargetEvaluator ev;
  ev.set({elbow(80, 100)});
  std::vector<TargetVerdict> v;
  ev.evaluate(with_left_elbow(90), 0.0, v);
  Target other = elbow(0, 1);
  other.name = "other";
  ev.set({other, elbow(80, 100)});
  ev.evaluate(with_left_elbow(90), 2.0, v);
  ASSERT_EQ(v.size(), 2u);
  EXPECT_FALSE(v[0].in_band);
  EXPECT_DOUBLE_EQ(v[1].held_s, 2);
  ev.set({elbow(85, 100)});  // a changed band starts afresh
  ev.evaluate(with_left_elbow(90), 3.0, v);
  EXPECT_EQ(v[0].held_s, 0);
}

TEST(TargetValidation, RefusesBadNamesBoundsAndHolds) {
  EXPECT_EQ(target_error(elbow(0, 10)), "");
  EXPECT_EQ(target_error(elbow(10, 10)), "") << "an empty band width is a value";
  EXPECT_NE(target_error(elbow(10, 0)).find("low is above high"), std::string::npos);
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_NE(target_error(elbow(0, inf)).find("finite"), std::string::npos);
  EXPECT_NE(target_error(elbow(std::nan(""), 1)).find("finite"), std::string::npos);
  EXPECT_NE(target_error(elbow(0, 1, -1)).find("hold_s"), std::string::npos);
  Target bad = elbow(0, 1);
  bad.name = "has space";
  EXPECT_NE(target_error(bad).find("name"), std::string::npos);
  EXPECT_NE(targets_error({elbow(0, 1), elbow(2, 3)}).find("used twice"), std::string::npos);
  std::vector<Target> many;
  for (std::size_t i = 0; i <= kMaxTargets; ++i) {
    many.push_back(elbow(0, 1));
    many.back().name = std::to_string(i);
  }
  EXPECT_NE(targets_error(many).find("at most"), std::string::npos);
}

}  // namespace
}  // namespace pigstream::core
