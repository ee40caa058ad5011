// The per-subject pipeline: states, calibration lock checks, head offset and progression
// policies (live switching), frame sequencing, import/export, no allocation per frame.
#include "pigstream/core/pipeline.hpp"
#include "pigstream/core/gaps.hpp"
#include "pigstream/core/model.hpp"
#include "pigstream/core/rotation.hpp"
#include "pose.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <new>

// Counts heap allocations so that tests can assert that process() makes none.
static std::atomic<std::size_t> g_allocations{0};
// Replacing operator new/delete with malloc/free is what the standard intends; GCC's
// mismatched-new-delete check sees the inlined pair and warns, wrongly.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace pigstream::core {
namespace {

SubjectConfig config(ProgressionPolicy progression = ProgressionPolicy::Auto,
                     HeadOffsetPolicy head = {}) {
  SubjectConfig c;
  c.measurements = testpose::measurements();
  c.progression = progression;
  c.head_offset = head;
  return c;
}

// Feeds `n` static frames numbered from `first`.
void feed_static(Pipeline& p, std::int64_t first, int n,
                 const MarkerFrame& pose = testpose::frame()) {
  Kinematics k;
  for (int i = 0; i < n; ++i) {
    MarkerFrame f = pose;
    f.frame = first + i;
    ASSERT_TRUE(p.process(f, k).processed);
  }
}

Calibration calibrate(Pipeline& p, int frames = 50, const MarkerFrame& pose = testpose::frame()) {
  p.start_calibration();
  feed_static(p, 1, frames, pose);
  auto c = p.lock();
  EXPECT_TRUE(c.ok()) << c.status().message();
  return c.ok() ? *c : Calibration{};
}

TEST(Pipeline, UncalibratedFramesHaveJointsButNoProgressionAngles) {
  Pipeline p(config());
  EXPECT_EQ(p.state(), State::Uncalibrated);
  Kinematics k;
  const FrameOutcome o = p.process(testpose::frame(), k);
  EXPECT_TRUE(o.processed);
  EXPECT_TRUE(o.new_sequence);
  EXPECT_EQ(k.state, State::Uncalibrated);
  EXPECT_EQ(k.joint_valid.count(), kJointCount);
  EXPECT_TRUE(k.has(Segment::Head));  // policy off needs no offset
  EXPECT_FALSE(k.progression);
  EXPECT_FALSE(k.has(Angle::LThorax));
  EXPECT_FALSE(k.has(Angle::RHead));
  EXPECT_TRUE(k.has(Angle::LNeck));
}

TEST(Pipeline, FixedProgressionAxisIsUsedFromTheFirstFrame) {
  Pipeline p(config(ProgressionPolicy::NegY));
  Kinematics k;
  EXPECT_TRUE(p.process(testpose::frame(), k).progression_changed);
  EXPECT_EQ(k.progression, Axis::NegY);
  EXPECT_TRUE(k.has(Angle::LThorax));
}

TEST(Pipeline, HeadOffsetAutoWaitsForTheLockAndAppliesTheMean) {
  Pipeline p(config(ProgressionPolicy::Auto, {HeadOffsetPolicy::Mode::Auto, 0}));
  Kinematics k;
  p.process(testpose::frame(), k);
  EXPECT_FALSE(k.has(Segment::Head));
  EXPECT_FALSE(k.has(Angle::LNeck));
  const Calibration c = calibrate(p);
  EXPECT_NEAR(*c.head_offset_rad, std::atan2(-20.0, 150.0), 1e-12);
  EXPECT_TRUE(c.head_offset_applied);
  feed_static(p, 100, 1);
  p.process(testpose::frame(101), k);
  ASSERT_TRUE(k.has(Segment::Head));
  EXPECT_NEAR(k.at(Segment::Head).R_lab_segment(2, 0), 0.0, 1e-12);  // head levelled
  EXPECT_NEAR(k.at(Angle::LNeck).x(), 0.0, 1e-9);
}

TEST(Pipeline, HeadOffsetOffIsReportedButNotApplied) {
  Pipeline p(config());
  const Calibration c = calibrate(p);
  EXPECT_NEAR(*c.head_offset_rad, std::atan2(-20.0, 150.0), 1e-12);
  EXPECT_FALSE(c.head_offset_applied);
  Kinematics k;
  p.process(testpose::frame(500), k);
  EXPECT_NEAR(k.at(Angle::LNeck).x(), std::atan2(20.0, 150.0) * kDegPerRad, 1e-9);
}

TEST(Pipeline, GivenHeadOffsetAppliesWithoutCalibration) {
  Pipeline p(
      config(ProgressionPolicy::PosX, {HeadOffsetPolicy::Mode::Given, -std::atan2(20.0, 150.0)}));
  Kinematics k;
  p.process(testpose::frame(), k);
  ASSERT_TRUE(k.has(Angle::LHead));
  EXPECT_NEAR(k.at(Angle::LHead).x(), 0.0, 1e-9);
  const Calibration c = calibrate(p);
  EXPECT_EQ(c.head_offset_rad, -std::atan2(20.0, 150.0));
  EXPECT_TRUE(c.head_offset_applied);
}

TEST(Pipeline, LockFacingComesFromTheThoraxOfTheStatic) {
  Pipeline p(config());
  EXPECT_EQ(calibrate(p).facing, Axis::PosX);
  EXPECT_EQ(p.progression(), Axis::PosX);
  const MarkerFrame turned =
      testpose::moved(testpose::frame(), rotation_z(kPi / 2 - 0.7), Vec3(500, 0, 0));
  EXPECT_EQ(calibrate(p, 50, turned).facing, Axis::PosY);  // 50 deg from +X: nearer +Y
}

bool has_warning(const Calibration& c, CalibrationWarningCode code,
                 std::string_view fragment = {}) {
  for (const auto& w : c.quality.warnings) {
    if (w.code == code && w.message.find(fragment) != std::string::npos) return true;
  }
  return false;
}

TEST(Pipeline, LockAcceptsASingleFrameAndWarnsOfFewFrames) {
  Pipeline p(config(ProgressionPolicy::Auto, {HeadOffsetPolicy::Mode::Auto, 0}));
  p.start_calibration();
  feed_static(p, 1, 1);
  auto r = p.lock();
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(p.state(), State::Tracking);
  EXPECT_EQ(r->quality.frames_used, 1);
  EXPECT_TRUE(has_warning(*r, CalibrationWarningCode::FewFrames, "only 1 static frame"));
  EXPECT_NEAR(*r->head_offset_rad, std::atan2(-20.0, 150.0), 1e-12);
  EXPECT_EQ(r->quality.head_offset_spread_rad, 0.0);
}

TEST(Pipeline, MinFramesLimitRefusesUnlessForced) {
  SubjectConfig cfg = config();
  cfg.limits.min_frames = 10;
  Pipeline p(cfg);
  p.start_calibration();
  feed_static(p, 1, 3);
  auto r = p.lock();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("only 3 static frames"), std::string::npos)
      << r.status().message();
  EXPECT_EQ(p.state(), State::Calibrating);
  EXPECT_TRUE(p.lock(true).ok());
  EXPECT_EQ(p.state(), State::Tracking);
}

TEST(Pipeline, AMarkerMissingInMostFramesLocksWithAWarningThatNamesIt) {
  Pipeline p(config());
  p.start_calibration();
  Kinematics k;
  for (int i = 0; i < 40; ++i) {
    MarkerFrame f = testpose::frame(i + 1);
    if (i % 4 != 0) f.clear(Marker::RELB);
    p.process(f, k);
  }
  auto r = p.lock();
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->quality.markers[static_cast<std::size_t>(Marker::RELB)].frames_missing, 30);
  EXPECT_TRUE(
      has_warning(*r, CalibrationWarningCode::MarkerMissing, "RELB is missing in 30 of 40"));
}

TEST(Pipeline, AFingerMarkerMissingThroughoutLocksAndOnlyThatHandIsNull) {
  Pipeline p(config(ProgressionPolicy::Auto, {HeadOffsetPolicy::Mode::Auto, 0}));
  p.start_calibration();
  Kinematics k;
  for (int i = 0; i < 30; ++i) {
    MarkerFrame f = testpose::frame(i + 1);
    f.clear(Marker::RFIN);
    p.process(f, k);
  }
  auto r = p.lock();
  ASSERT_TRUE(r.ok()) << r.status().message();
  const auto& rfin = r->quality.markers[static_cast<std::size_t>(Marker::RFIN)];
  EXPECT_EQ(rfin.frames_missing, 30);
  EXPECT_FALSE(rfin.rms_motion_mm);
  EXPECT_TRUE(has_warning(*r, CalibrationWarningCode::MarkerMissing, "RFIN"));
  MarkerFrame f = testpose::frame(100);
  f.clear(Marker::RFIN);
  p.process(f, k);
  EXPECT_FALSE(k.has(Segment::RHand) || k.has(Angle::RWrist));
  EXPECT_TRUE(k.has(Segment::LHand) && k.has(Angle::RElbow) && k.has(Angle::LHead));
}

TEST(Pipeline, AMovingSubjectLocksWithWarningsAndMotionLimitsRefuseUnlessForced) {
  auto feed_moving = [](Pipeline& p) {
    p.start_calibration();
    Kinematics k;
    for (int i = 0; i < 40; ++i) {
      MarkerFrame f = testpose::frame(i + 1);
      f.set(Marker::LFIN, f.at(Marker::LFIN) + Vec3(0, 0, (i % 2) ? 30.0 : -30.0));  // RMS 30
      f.set(Marker::LFHD, f.at(Marker::LFHD) + Vec3(0, 0, (i % 2) ? 12.0 : -12.0));  // RMS 12
      p.process(f, k);
    }
  };
  Pipeline p(config());
  feed_moving(p);
  auto r = p.lock();
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_NEAR(*r->quality.markers[static_cast<std::size_t>(Marker::LFIN)].rms_motion_mm, 30, 1e-9);
  EXPECT_TRUE(has_warning(*r, CalibrationWarningCode::ArmMotion, "LFIN moved 30.0 mm"));
  EXPECT_TRUE(has_warning(*r, CalibrationWarningCode::HeadMotion, "LFHD moved 12.0 mm"));

  SubjectConfig strict = config();
  strict.limits.max_arm_motion_mm = 20;
  p.configure(strict);
  feed_moving(p);
  r = p.lock();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("moved"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("LFIN"), std::string::npos) << r.status().message();
  EXPECT_TRUE(p.lock(true).ok());

  strict.limits = {};
  strict.limits.max_head_motion_mm = 10;
  p.configure(strict);
  feed_moving(p);
  r = p.lock();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("head marker LFHD"), std::string::npos)
      << r.status().message();
  strict.limits.max_head_motion_mm = 15;  // within the limit: locks without force
  p.configure(strict);
  EXPECT_TRUE(p.lock().ok());
}

TEST(Pipeline, LockRefusesOnlyWhatCannotBeComputedEvenWhenForced) {
  Pipeline p(config(ProgressionPolicy::Auto, {HeadOffsetPolicy::Mode::Auto, 0}));
  p.start_calibration();
  Kinematics k;
  for (int i = 0; i < 20; ++i) {
    MarkerFrame f = testpose::frame(i + 1);
    f.clear(i % 2 ? Marker::LFHD : Marker::RBHD);  // never all four head markers at once
    p.process(f, k);
  }
  auto r = p.lock(true);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("LFHD RFHD LBHD RBHD"), std::string::npos);
  // Policy off: the same static locks (the offset is reported unknown).
  p.configure(config());
  r = p.lock();
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(has_warning(*r, CalibrationWarningCode::NoHead));
  EXPECT_FALSE(r->quality.head_offset_spread_rad);
  EXPECT_FALSE(r->head_offset_rad);  // not computed: null, never a made-up 0
  // Such a calibration imports (a restart restores it), also when the policy was changed to
  // one that applies the offset afterwards: the head outputs are then null, as they are live.
  Pipeline off;
  EXPECT_TRUE(off.import_calibration(*r).ok());
  Calibration applied = *r;
  applied.config.head_offset.mode = HeadOffsetPolicy::Mode::Auto;
  applied.head_offset_applied = true;
  Pipeline restored;
  ASSERT_TRUE(restored.import_calibration(applied).ok());
  Kinematics kr;
  restored.process(testpose::frame(100), kr);
  EXPECT_FALSE(kr.has(Segment::Head));
  EXPECT_TRUE(kr.has(Segment::Thorax));

  p.start_calibration();
  for (int i = 0; i < 20; ++i) {
    MarkerFrame f = testpose::frame(i + 1);
    f.clear(Marker::STRN);
    p.process(f, k);
  }
  r = p.lock(true);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("C7 T10 CLAV STRN"), std::string::npos);
}

TEST(Pipeline, HeadOffsetComesFromTheMarkerMeansNotTheMeanOfPerFrameAngles) {
  Pipeline p(config(ProgressionPolicy::Auto, {HeadOffsetPolicy::Mode::Auto, 0}));
  p.start_calibration();
  Kinematics k;
  // The head pitched by a different amount in each frame, LBHD lost in the frames where
  // it is pitched most (as a marker hidden by a nod): per-frame angles never see those.
  std::array<Vec3, 4> sum;
  sum.fill(Vec3::Zero());
  std::array<int, 4> count{};
  double per_frame_sum = 0;
  int per_frame_n = 0;
  const Marker head[4] = {Marker::LFHD, Marker::RFHD, Marker::LBHD, Marker::RBHD};
  for (int i = 0; i < 30; ++i) {
    const double pitch = 0.05 * std::sin(0.7 * i) + (i % 3 == 1 ? 0.4 : 0.0);
    MarkerFrame f = testpose::frame(i + 1);
    const Vec3 pivot(-25, 0, 1600);
    for (Marker m : head) f.set(m, pivot + rotation_y(pitch) * (f.at(m) - pivot));
    if (i % 3 == 1) f.clear(Marker::LBHD);
    for (int j = 0; j < 4; ++j) {
      if (f.has(head[j])) {
        sum[j] += f.at(head[j]);
        ++count[j];
      }
    }
    if (auto a = head_offset_angle(f)) {
      per_frame_sum += *a;
      ++per_frame_n;
    }
    p.process(f, k);
  }
  MarkerFrame means;
  for (int j = 0; j < 4; ++j) means.set(head[j], sum[j] / count[j]);
  const double expected = *head_offset_angle(means);
  const auto r = p.lock();
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_NEAR(*r->head_offset_rad, expected, 1e-12);
  EXPECT_GT(std::abs(*r->head_offset_rad - per_frame_sum / per_frame_n), 1e-3);
  ASSERT_TRUE(r->quality.head_offset_spread_rad);
  EXPECT_GT(*r->quality.head_offset_spread_rad, Pipeline::kHeadOffsetSpreadWarningRad);
  EXPECT_TRUE(has_warning(*r, CalibrationWarningCode::HeadOffsetSpread));
}

TEST(Pipeline, SmallSwayIsAcceptedWithoutWarnings) {
  Pipeline p(config());
  p.start_calibration();
  Kinematics k;
  for (int i = 0; i < 40; ++i) {
    const Vec3 sway(5 * std::sin(i * 0.3), 4 * std::cos(i * 0.2), 0);
    p.process(testpose::moved(testpose::frame(i + 1), Mat3::Identity(), sway), k);
  }
  auto r = p.lock();
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->quality.warnings.empty()) << r->quality.warnings.front().message;
}

TEST(Pipeline, LockWithoutCalibrationOrFramesIsAnError) {
  Pipeline p(config());
  EXPECT_FALSE(p.lock(true).ok());
  p.start_calibration();
  EXPECT_FALSE(p.lock(true).ok());
}

TEST(Pipeline, LateFramesAreDroppedAndCountedAndLeaveTheOutputUntouched) {
  Pipeline p(config());
  Kinematics k;
  p.process(testpose::frame(100), k);
  Kinematics before = k;
  FrameOutcome o = p.process(testpose::frame(100), k);
  EXPECT_FALSE(o.processed);
  o = p.process(testpose::frame(50), k);
  EXPECT_FALSE(o.processed);
  EXPECT_EQ(k.frame, before.frame);
  EXPECT_EQ(p.counters().late, 2u);
  EXPECT_EQ(p.counters().frames_in, 3u);
  EXPECT_EQ(p.counters().frames_processed, 1u);
}

TEST(Pipeline, ForwardJumpsCountLostFrames) {
  Pipeline p(config());
  Kinematics k;
  p.process(testpose::frame(10), k);
  EXPECT_EQ(p.process(testpose::frame(11), k).lost, 0);
  EXPECT_EQ(p.process(testpose::frame(15), k).lost, 3);
  EXPECT_EQ(p.counters().lost, 3u);
}

TEST(Pipeline, LargeJumpBackAndControlCallsStartNewSequences) {
  Pipeline p(config());
  Kinematics k;
  p.process(testpose::frame(5000), k);
  EXPECT_EQ(p.counters().sequences, 1u);
  EXPECT_TRUE(p.process(testpose::frame(3999), k).new_sequence);  // back 1001
  EXPECT_FALSE(p.process(testpose::frame(3000), k).processed);    // late in the new one
  p.start_calibration();
  EXPECT_TRUE(p.process(testpose::frame(1), k).new_sequence);
  feed_static(p, 2, 20);
  ASSERT_TRUE(p.lock().ok());
  EXPECT_TRUE(p.process(testpose::frame(1), k).new_sequence);
  p.reset();
  EXPECT_EQ(p.state(), State::Uncalibrated);
  EXPECT_FALSE(p.calibration());
  const FrameOutcome o = p.process(testpose::frame(1), k);
  EXPECT_TRUE(o.new_sequence && o.processed);
  EXPECT_EQ(p.counters().sequences, 5u);
  EXPECT_EQ(p.counters().lost, 0u);
}

TEST(Pipeline, AForwardJumpBeyondTheLimitStartsASequenceAndTheRealFramesAfterItAreNotLate) {
  Pipeline p(config());
  p.set_max_frame_jump(100);
  Kinematics k;
  p.process(testpose::frame(10), k);
  EXPECT_EQ(p.process(testpose::frame(110), k).lost, 99);  // a jump of 100: lost frames
  const FrameOutcome forged = p.process(testpose::frame(110 + 101 + 1'000'000'000'000LL), k);
  EXPECT_TRUE(forged.processed && forged.new_sequence);
  EXPECT_EQ(forged.lost, 0);
  const FrameOutcome real = p.process(testpose::frame(111), k);  // far below: a new sequence
  EXPECT_TRUE(real.processed && real.new_sequence);
  EXPECT_TRUE(p.process(testpose::frame(112), k).processed);
  EXPECT_EQ(p.counters().late, 0u);
  EXPECT_EQ(p.counters().lost, 99u);
  EXPECT_EQ(p.counters().sequences, 3u);
}

TEST(Pipeline, NoOneFrameNumberCountsMoreLostThanTheJumpLimit) {
  Pipeline p(config());
  Kinematics k;
  p.process(testpose::frame(std::numeric_limits<std::int64_t>::min()), k);
  p.process(testpose::frame(std::numeric_limits<std::int64_t>::max()), k);
  p.process(testpose::frame(0), k);
  p.process(testpose::frame(Pipeline::kDefaultMaxFrameJump), k);
  EXPECT_EQ(p.counters().lost, static_cast<std::uint64_t>(Pipeline::kDefaultMaxFrameJump - 1));
  EXPECT_EQ(p.counters().late, 0u);
}

// Walks the synthetic subject (facing +X) backwards along -X by `step` mm per frame.
MarkerFrame walked(std::int64_t frame, double x) {
  MarkerFrame f = testpose::moved(testpose::frame(frame), Mat3::Identity(), Vec3(x, 0, 0));
  return f;
}

TEST(Pipeline, AutoProgressionSwitchesToTheAxisOfTravelAfter800mm) {
  Pipeline p(config());
  calibrate(p);
  Kinematics k;
  int changes = 0;
  std::int64_t switched_at = 0;
  for (int i = 0; i < 120; ++i) {
    const FrameOutcome o = p.process(walked(1000 + i, -10.0 * i), k);
    if (i > 0 && o.progression_changed) {
      ++changes;
      switched_at = i;
    }
    EXPECT_EQ(k.progression, i <= 80 ? Axis::PosX : Axis::NegX) << "frame " << i;
  }
  EXPECT_EQ(changes, 1);
  EXPECT_EQ(switched_at, 81);                                  // 810 mm > 800 mm
  EXPECT_NEAR(std::abs(k.at(Angle::LThorax).z()), 180, 1e-9);  // facing +X, progressing -X
  // A new sequence starts again from the calibration's facing.
  p.start_calibration();
  feed_static(p, 1, 20);
  ASSERT_TRUE(p.lock().ok());
  p.process(walked(1, 0), k);
  EXPECT_EQ(k.progression, Axis::PosX);
}

TEST(Pipeline, AutoProgressionStartsEachSequenceWithTheDirectionTheThoraxFaces) {
  // Calibrated facing +X; the trial faces -X from its first frame and walks -X: -X from
  // the first frame, and no switch at 800 mm (the travel axis is the same).
  Pipeline p(config());
  calibrate(p);
  Kinematics k;
  int changes = 0;
  for (int i = 0; i < 150; ++i) {
    const MarkerFrame f =
        testpose::moved(testpose::frame(2000 + i), rotation_z(kPi), Vec3(-10.0 * i, 0, 0));
    const FrameOutcome o = p.process(f, k);
    if (i > 0 && o.progression_changed) ++changes;
    EXPECT_EQ(k.progression, Axis::NegX) << "frame " << i;
  }
  EXPECT_EQ(changes, 0);
  EXPECT_NEAR(k.at(Angle::LThorax).z(), 0.0, 1e-9);  // facing its progression
  // Standing (or on a treadmill) facing +Y: keeps +Y.
  p.start_calibration();
  feed_static(p, 1, 20);
  ASSERT_TRUE(p.lock().ok());
  for (int i = 0; i < 300; ++i) {
    const Vec3 sway(20 * std::sin(i * 0.1), 0, 0);
    p.process(testpose::moved(testpose::frame(100 + i), rotation_z(kPi / 2), sway), k);
    EXPECT_EQ(k.progression, Axis::PosY) << "frame " << i;
  }
}

TEST(Pipeline, AnglesStayContinuousThroughPlusMinus180AndRestartPerSequence) {
  // A subject turning steadily about the vertical, progression fixed +X: Thorax z goes
  // past 180 instead of wrapping to -180.
  Pipeline p(config(ProgressionPolicy::PosX));
  Kinematics k;
  double prev = 0;
  for (int i = 0; i <= 300; ++i) {
    const double yaw = 2.0 * i / kDegPerRad;  // 0 .. 600 deg
    p.process(testpose::moved(testpose::frame(5000 + i), rotation_z(yaw), Vec3::Zero()), k);
    ASSERT_TRUE(k.has(Angle::RThorax));
    const double z = k.at(Angle::RThorax).z();
    if (i > 0) {
      EXPECT_NEAR(z - prev, 2.0, 1e-6) << "frame " << i;
    }
    prev = z;
  }
  EXPECT_NEAR(prev, 600.0, 1e-6);
  // A new sequence (jump back) starts from the principal solution again.
  p.process(testpose::moved(testpose::frame(1), rotation_z(kPi + 0.1), Vec3::Zero()), k);
  EXPECT_NEAR(k.at(Angle::RThorax).z(), wrap_deg(180 + 0.1 * kDegPerRad), 1e-6);
}

TEST(Pipeline, TravelPolicyHasNoProgressionUntilTravelled) {
  Pipeline p(config(ProgressionPolicy::Travel));
  calibrate(p);
  Kinematics k;
  p.process(walked(1, 0), k);
  EXPECT_FALSE(k.progression);
  EXPECT_FALSE(k.has(Angle::LThorax));
  p.process(walked(2, 900), k);
  EXPECT_EQ(k.progression, Axis::PosX);
  EXPECT_TRUE(k.has(Angle::LThorax));
}

TEST(Pipeline, FacingPolicyNeverSwitches) {
  Pipeline p(config(ProgressionPolicy::Facing));
  Kinematics k;
  p.process(walked(1, 0), k);
  EXPECT_FALSE(k.progression);
  calibrate(p);
  for (int i = 0; i < 150; ++i) p.process(walked(100 + i, -10.0 * i), k);
  EXPECT_EQ(k.progression, Axis::PosX);
}

TEST(Pipeline, OfflineProgressionOverridesTheLiveRuleForAuto) {
  Pipeline p(config());
  calibrate(p);
  p.set_offline_progression(Axis::NegX);
  Kinematics k;
  p.process(walked(100, 0), k);
  EXPECT_EQ(k.progression, Axis::NegX);
}

TEST(Pipeline, ImportedCalibrationReproducesTheExportedOneBitForBit) {
  Pipeline a(config(ProgressionPolicy::Auto, {HeadOffsetPolicy::Mode::Auto, 0}));
  const Calibration c = calibrate(a);
  Pipeline b;  // no measurements of its own
  ASSERT_TRUE(b.import_calibration(c).ok());
  EXPECT_EQ(b.state(), State::Tracking);
  Kinematics ka, kb;
  const MarkerFrame f = testpose::frame(777);
  a.process(f, ka);
  b.process(f, kb);
  EXPECT_EQ(ka.angle_valid, kb.angle_valid);
  EXPECT_EQ(std::memcmp(ka.angles_deg.data(), kb.angles_deg.data(), sizeof(ka.angles_deg)), 0);
  EXPECT_EQ(std::memcmp(ka.joints.data(), kb.joints.data(), sizeof(ka.joints)), 0);
  Calibration bad = c;
  bad.head_offset_rad = std::nan("");
  EXPECT_FALSE(b.import_calibration(bad).ok());
  bad = c;
  bad.config.measurements.set(Measure::LElbowWidth, -3);
  EXPECT_FALSE(b.import_calibration(bad).ok());
  bad = c;
  ASSERT_TRUE(bad.cluster_shapes[1]);
  bad.cluster_shapes[1]->at(1) = bad.cluster_shapes[1]->at(0);  // two markers at one point
  EXPECT_FALSE(b.import_calibration(bad).ok());
}

TEST(Pipeline, LockKeepsTheStaticsClusterShapesForTheGapFiller) {
  Pipeline p(config());
  const Calibration c = calibrate(p);
  const MarkerFrame f = testpose::frame(1);  // the static's pose
  for (std::size_t k = 0; k < kRigidClusters; ++k) {
    ASSERT_TRUE(c.cluster_shapes[k]) << k;
    for (std::size_t i = 0; i < kRigidClusterSize; ++i) {
      EXPECT_LT(((*c.cluster_shapes[k])[i] - f.at(kGapClusters[k][i])).norm(), 1e-9);
    }
  }
}

TEST(Pipeline, ConfigureAfterLockKeepsTheCalibrationsMeasurements) {
  Pipeline p(config());
  calibrate(p);
  Kinematics k0, k1;
  p.process(testpose::frame(100), k0);
  SubjectConfig other = config();
  other.measurements.set(Measure::LShoulderOffset, 10);
  other.head_offset = {HeadOffsetPolicy::Mode::Given, 0.25};
  p.configure(other);
  p.process(testpose::frame(101), k1);
  EXPECT_EQ(k1.at(Joint::LSJC), k0.at(Joint::LSJC));
  EXPECT_EQ(p.calibration()->head_offset_rad, 0.25);
  EXPECT_TRUE(p.calibration()->head_offset_applied);
}

TEST(Pipeline, CountsOcclusionsPerMarker) {
  Pipeline p(config());
  Kinematics k;
  MarkerFrame f = testpose::frame(1);
  f.clear(Marker::LFIN);
  p.process(f, k);
  f.frame = 2;
  p.process(f, k);
  EXPECT_EQ(p.counters().occlusions[static_cast<std::size_t>(Marker::LFIN)], 2u);
  EXPECT_EQ(p.counters().occlusions[static_cast<std::size_t>(Marker::C7)], 0u);
  EXPECT_FALSE(k.has(Segment::LHand));
}

TEST(Pipeline, ProcessDoesNotAllocateInAnyState) {
  Pipeline p(config(ProgressionPolicy::Auto, {HeadOffsetPolicy::Mode::Auto, 0}));
  Kinematics k;
  MarkerFrame f = testpose::frame(1);
  p.process(f, k);
  std::size_t before = g_allocations.load();
  for (int i = 2; i < 500; ++i) {
    f.frame = i;
    p.process(f, k);
  }
  EXPECT_EQ(g_allocations.load() - before, 0u) << "uncalibrated";
  p.start_calibration();
  before = g_allocations.load();
  for (int i = 1; i < 2000; ++i) {
    f.frame = i;
    p.process(f, k);
  }
  EXPECT_EQ(g_allocations.load() - before, 0u) << "calibrating";
  ASSERT_TRUE(p.lock().ok());
  before = g_allocations.load();
  for (int i = 1; i < 2000; ++i) {
    p.process(walked(i, -10.0 * i), k);
  }
  EXPECT_EQ(g_allocations.load() - before, 0u) << "tracking";
}

TEST(ProgressionFromTrial, TravelBeatsFacingAndStaticUsesTheMiddleFrames) {
  std::vector<MarkerFrame> frames;
  for (int i = 0; i < 100; ++i) frames.push_back(walked(i, -10.0 * i));
  EXPECT_EQ(progression_from_trial(frames), Axis::NegX);  // 990 mm towards -X
  frames.clear();
  for (int i = 0; i < 100; ++i) {
    // Turned to face -Y in the middle 10% only; the rest facing +X.
    const bool middle = i >= 45 && i < 55;
    frames.push_back(
        testpose::moved(testpose::frame(i), rotation_z(middle ? -kPi / 2 : 0), Vec3::Zero()));
  }
  EXPECT_EQ(progression_from_trial(frames), Axis::NegY);
  EXPECT_FALSE(progression_from_trial({}));
  EXPECT_EQ(travel_axis(Vec3(0, 0, 0), Vec3(300, -801, 2000)), Axis::NegY);
  EXPECT_FALSE(travel_axis(Vec3(0, 0, 0), Vec3(0, 0, 2000)));  // vertical only
}

// A standing trial facing +X except frames [from, to), which face -Y.
std::vector<MarkerFrame> standing(int n, int from, int to, bool thorax_in_turn = true) {
  std::vector<MarkerFrame> frames;
  for (int i = 0; i < n; ++i) {
    const bool turned = i >= from && i < to;
    MarkerFrame f =
        testpose::moved(testpose::frame(i), rotation_z(turned ? -kPi / 2 : 0), Vec3::Zero());
    if (turned && !thorax_in_turn) f.clear(Marker::STRN);
    frames.push_back(f);
  }
  return frames;
}

std::optional<Axis> fed(const std::vector<MarkerFrame>& frames, std::size_t declared) {
  TrialProgression p(declared);
  for (const auto& f : frames) p.add(f);
  return p.result();
}

TEST(TrialProgression, FedFrameByFrameDecidesAsTheWholeTrialWithTheMiddleTenPercent) {
  // 1000 frames: the middle 10% is [450, 550).
  EXPECT_EQ(fed(standing(1000, 450, 550), 1000), Axis::NegY);
  EXPECT_EQ(fed(standing(1000, 440, 450), 1000), Axis::PosX);   // just before the middle
  EXPECT_EQ(fed(standing(1000, 550, 1000), 1000), Axis::PosX);  // after it, even half
  // No facing anywhere in the middle: the mean over every frame that has one (here the 400
  // +X frames: the 600 turned ones lack STRN).
  EXPECT_EQ(fed(standing(1000, 200, 800, false), 1000), Axis::PosX);
  std::vector<MarkerFrame> frames = standing(1000, 0, 600);
  for (int i = 450; i < 550; ++i) frames[static_cast<std::size_t>(i)].clear(Marker::STRN);
  EXPECT_EQ(fed(frames, 1000), Axis::NegY);
  EXPECT_EQ(fed(frames, 1000), progression_from_trial(frames));
  // One frame: it is the middle.
  EXPECT_EQ(fed(standing(1, 0, 1), 1), Axis::NegY);
  EXPECT_FALSE(fed({}, 0));
}

TEST(TrialProgression, FramesBeyondTheDeclaredCountTakePartInTheTravelRuleOnly) {
  std::vector<MarkerFrame> frames = standing(120, 100, 120);  // the extra 20 face -Y
  EXPECT_EQ(fed(frames, 100), Axis::PosX);
  for (int i = 0; i < 120; ++i) frames.push_back(walked(i, -10.0 * i));  // then 1190 mm -X
  EXPECT_EQ(fed(frames, 100), Axis::NegX);
}

}  // namespace
}  // namespace pigstream::core
