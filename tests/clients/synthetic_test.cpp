// The synthetic subject as ground truth: core::Pipeline, fed its markers, recovers the
// skeleton's joint centres (within 0.01 mm), thorax, head, pelvis, humerus and radius frames,
// hand origins, elbow flexion (every angle output present), the head offset of the static,
// and the auto progression's switch from +X to -X.
#include "pigstream/clients/synthetic.hpp"
#include "pigstream/core/pipeline.hpp"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

using namespace pigstream;
using clients::SyntheticOptions;
using clients::SyntheticSubject;
using core::Joint;
using core::Segment;

namespace {

constexpr double kTolMm = 0.01;

core::SubjectConfig config_of(const SyntheticSubject& s, core::HeadOffsetPolicy::Mode head) {
  core::SubjectConfig c;
  c.measurements = s.options().measurements;
  c.head_offset.mode = head;
  c.progression = core::ProgressionPolicy::Auto;
  return c;
}

// Streams the static take into a calibration and locks it.
core::Result<core::Calibration> calibrate(core::Pipeline& p, const SyntheticSubject& s) {
  p.start_calibration();
  core::Kinematics k;
  for (std::size_t i = 0; i < s.static_frame_count(); ++i)
    p.process(s.markers(s.static_pose(i)), k);
  return p.lock();
}

// A pipeline calibrated on the static take.
core::Pipeline calibrated(const SyntheticSubject& s,
                          core::HeadOffsetPolicy::Mode head = core::HeadOffsetPolicy::Mode::Off) {
  core::Pipeline p(config_of(s, head));
  const auto locked = calibrate(p, s);
  EXPECT_TRUE(locked.ok()) << locked.status().message();
  return p;
}

std::string fmt_g(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

double angle_between_deg(const core::Vec3& a, const core::Vec3& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
}

void expect_trial_recovered(const SyntheticSubject& s) {
  core::Pipeline p = calibrated(s);
  core::Kinematics k;
  double worst_joint = 0, worst_origin = 0, worst_axis_deg = 0, worst_elbow = 0;
  for (std::size_t i = 0; i < s.trial_frame_count(); ++i) {
    const auto pose = s.trial_pose(i);
    const auto markers = s.markers(pose);
    ASSERT_EQ(markers.present.count(), core::kMarkerCount) << "frame " << pose.frame;
    ASSERT_TRUE(p.process(markers, k).processed) << "frame " << pose.frame;
    for (std::size_t j = 0; j < core::kJointCount; ++j) {
      ASSERT_TRUE(k.joint_valid.test(j))
          << core::name(static_cast<Joint>(j)) << " frame " << pose.frame;
      worst_joint = std::max(worst_joint, (k.joints[j] - pose.joints[j]).norm());
    }
    // Segments with a full truth frame: origin and every axis.
    const std::pair<Segment, const core::SegmentPose*> framed[] = {
        {Segment::Thorax, &pose.thorax},       {Segment::Head, &pose.head},
        {Segment::Pelvis, &pose.pelvis},       {Segment::LHumerus, &pose.humerus[0]},
        {Segment::RHumerus, &pose.humerus[1]}, {Segment::LRadius, &pose.radius[0]},
        {Segment::RRadius, &pose.radius[1]}};
    for (const auto& [seg, truth] : framed) {
      ASSERT_TRUE(k.has(seg)) << core::name(seg) << " frame " << pose.frame;
      worst_origin = std::max(worst_origin, (k.at(seg).origin - truth->origin).norm());
      for (int c = 0; c < 3; ++c) {
        worst_axis_deg = std::max(worst_axis_deg, angle_between_deg(k.at(seg).R_lab_segment.col(c),
                                                                    truth->R_lab_segment.col(c)));
      }
    }
    for (int side = 0; side < 2; ++side) {
      const auto hand = side == 0 ? Segment::LHand : Segment::RHand;
      ASSERT_TRUE(k.has(hand));
      worst_origin = std::max(worst_origin, (k.at(hand).origin - pose.hand_origin[side]).norm());
    }
    for (std::size_t a = 0; a < core::kAngleCount; ++a) {
      EXPECT_TRUE(k.angle_valid.test(a))
          << core::name(static_cast<core::Angle>(a)) << " frame " << pose.frame;
    }
    for (int side = 0; side < 2; ++side) {
      const auto a = side == 0 ? core::Angle::LElbow : core::Angle::RElbow;
      ASSERT_TRUE(k.has(a));
      worst_elbow = std::max(worst_elbow, std::abs(k.at(a).x() - pose.elbow_flexion_deg[side]));
    }
  }
  EXPECT_LT(worst_joint, kTolMm);
  EXPECT_LT(worst_origin, kTolMm);
  EXPECT_LT(worst_axis_deg, 1e-6);
  EXPECT_LT(worst_elbow, 1e-6);
  ::testing::Test::RecordProperty("worst_joint_mm", fmt_g(worst_joint));
  ::testing::Test::RecordProperty("worst_elbow_deg", fmt_g(worst_elbow));
}

}  // namespace

TEST(SyntheticSubject, EveryMarkerPresentInEveryFrame) {
  SyntheticSubject s;
  for (std::size_t i = 0; i < s.trial_frame_count(); ++i) {
    EXPECT_EQ(s.markers(s.trial_pose(i)).present.count(), core::kMarkerCount)
        << "trial frame " << i + 1;
  }
  EXPECT_EQ(s.static_frame_count(), 300u);
  EXPECT_EQ(s.trial_frame_count(), 1400u);
}

TEST(SyntheticSubject, StaticTakeStandsStill) {
  SyntheticSubject s;
  const auto first = s.markers(s.static_pose(0));
  const auto last = s.markers(s.static_pose(s.static_frame_count() - 1));
  for (std::size_t m = 0; m < core::kMarkerCount; ++m) EXPECT_EQ(first.p_lab[m], last.p_lab[m]);
  EXPECT_EQ(last.frame, 300);
  EXPECT_DOUBLE_EQ(*last.time, 3.0);  // frame 300 / 100 Hz
}

TEST(SyntheticSubject, PipelineRecoversJointCentresSegmentsAndElbowFlexion) {
  expect_trial_recovered(SyntheticSubject{});
}

TEST(SyntheticSubject, RecoveryHoldsForOtherMeasurementsAndA16mmMarker) {
  SyntheticOptions o;
  using core::Measure;
  o.measurements.set(Measure::LShoulderOffset, 38);
  o.measurements.set(Measure::RShoulderOffset, 52);
  o.measurements.set(Measure::LElbowWidth, 64);
  o.measurements.set(Measure::RElbowWidth, 90);
  o.measurements.set(Measure::LWristWidth, 48);
  o.measurements.set(Measure::RWristWidth, 60);
  o.measurements.set(Measure::LHandThickness, 18);
  o.measurements.set(Measure::RHandThickness, 30);
  o.measurements.set(Measure::MarkerDiameter, 16);
  o.body.humerus_length = 330;
  o.body.radius_length = 270;
  expect_trial_recovered(SyntheticSubject(o));
}

TEST(SyntheticSubject, CalibrationFindsTheStaticHeadOffsetFacingPlusX) {
  SyntheticSubject s;
  core::Pipeline p(config_of(s, core::HeadOffsetPolicy::Mode::Auto));
  auto c = calibrate(p, s);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_NEAR(*c->head_offset_rad, s.head_offset_rad(), 1e-9);
  EXPECT_TRUE(c->head_offset_applied);
  ASSERT_TRUE(c->facing.has_value());
  EXPECT_EQ(*c->facing, s.static_facing());
}

bool has_warning(const core::Calibration& c, core::CalibrationWarningCode code) {
  for (const auto& w : c.quality.warnings) {
    if (w.code == code) return true;
  }
  return false;
}

// RMS distance of a marker from its mean over the static take.
double static_rms_mm(const SyntheticSubject& s, core::Marker m) {
  core::Vec3 mean = core::Vec3::Zero();
  const std::size_t n = s.static_frame_count();
  for (std::size_t i = 0; i < n; ++i) mean += s.markers(s.static_pose(i)).at(m) / double(n);
  double ss = 0;
  for (std::size_t i = 0; i < n; ++i)
    ss += (s.markers(s.static_pose(i)).at(m) - mean).squaredNorm();
  return std::sqrt(ss / double(n));
}

TEST(SyntheticSubject, NoddingHeadStaticLocksWithoutForceAndGivesTheBuiltHeadOffset) {
  SyntheticOptions o;
  o.static_head_nod_rad = 0.29;  // about 30 mm RMS at the forehead markers
  const SyntheticSubject s(o);
  const double rms = static_rms_mm(s, core::Marker::LFHD);
  EXPECT_GT(rms, 28.0);
  EXPECT_LT(rms, 34.0);
  core::Pipeline p(config_of(s, core::HeadOffsetPolicy::Mode::Auto));
  auto c = calibrate(p, s);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_NEAR(*c->head_offset_rad, s.head_offset_rad(), 1e-9);
  EXPECT_NEAR(*c->quality.markers[static_cast<std::size_t>(core::Marker::LFHD)].rms_motion_mm, rms,
              1e-9);
  EXPECT_TRUE(has_warning(*c, core::CalibrationWarningCode::HeadMotion));
  EXPECT_TRUE(has_warning(*c, core::CalibrationWarningCode::HeadOffsetSpread));
  EXPECT_NEAR(*c->quality.head_offset_spread_rad, 0.29 / std::sqrt(2.0), 1e-3);
}

TEST(SyntheticSubject, LooseArmsStaticLocksWithoutForceAndGivesTheBuiltHeadOffset) {
  SyntheticOptions o;
  o.static_arm_swing_deg = 5;  // wrists and fingers swing some 25-35 mm RMS
  const SyntheticSubject s(o);
  EXPECT_GT(static_rms_mm(s, core::Marker::RFIN), 22.0);
  core::Pipeline p(config_of(s, core::HeadOffsetPolicy::Mode::Auto));
  auto c = calibrate(p, s);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_NEAR(*c->head_offset_rad, s.head_offset_rad(), 1e-9);
  EXPECT_EQ(*c->facing, s.static_facing());
  EXPECT_TRUE(has_warning(*c, core::CalibrationWarningCode::ArmMotion));
  EXPECT_FALSE(has_warning(*c, core::CalibrationWarningCode::HeadMotion));
}

TEST(SyntheticSubject, AutoProgressionSwitchesToTheTravelAxisAfter800mm) {
  SyntheticSubject s;
  const double t_switch = s.travel_switch_time();
  ASSERT_GT(t_switch, 8.0);
  core::Pipeline p = calibrated(s);
  core::Kinematics k;
  int changes = 0;
  double switched_at = -1;
  for (std::size_t i = 0; i < s.trial_frame_count(); ++i) {
    const auto pose = s.trial_pose(i);
    const auto out = p.process(s.markers(pose), k);
    ASSERT_TRUE(k.progression.has_value()) << "frame " << pose.frame;
    // The first frame after the lock changes from the calibration's none to the facing.
    if (out.progression_changed && i > 0) {
      ++changes;
      switched_at = pose.time;
    }
    EXPECT_EQ(*k.progression, pose.time < t_switch - 1e-9 ? s.static_facing() : s.travel_axis())
        << "t=" << pose.time;
  }
  EXPECT_EQ(changes, 1);
  EXPECT_NEAR(switched_at, t_switch, 1e-9);
}
