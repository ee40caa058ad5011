// Golden tests: the pipeline on Nexus-processed C3D files (refdata) against Nexus's own
// outputs stored in the same files, as pigcheck.py compares them. Tolerances: 0.001 mm for
// joint centres and segment origins, 0.001 deg for segment axes and angles (the float32
// storage of the files limits any comparison to about 2e-4 mm).
#include "pigstream/core/model.hpp"
#include "pigstream/core/nexus.hpp"
#include "pigstream/core/pipeline.hpp"
#include "pigstream/core/rotation.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/jsonl.hpp"
#include "pigstream/protocol/vsk.hpp"
#include "refdata.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>
#include <vector>

namespace pigstream::core {
namespace {

constexpr double kTolMm = 1e-3;
constexpr double kTolDeg = 1e-3;

std::vector<std::uint8_t> bytes_of(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

protocol::C3dFile load_c3d(const std::filesystem::path& p) {
  auto bytes = bytes_of(p);
  auto r = protocol::parse_c3d(bytes);
  EXPECT_TRUE(r.ok()) << p << ": " << r.status().message();
  return r.ok() ? std::move(r).value() : protocol::C3dFile{};
}

Measurements vsk_measurements(const std::filesystem::path& p,
                              std::optional<double>* head = nullptr) {
  auto bytes = bytes_of(p);
  auto r = protocol::parse_vsk(
      std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
  EXPECT_TRUE(r.ok()) << p << ": " << r.status().message();
  if (head && r.ok()) *head = r->head_offset_rad;
  return r.ok() ? r->measurements : Measurements{};
}

// Nexus's point `label` per frame (nullopt where invalid or absent).
std::vector<std::optional<Vec3>> nexus_point(const protocol::C3dFile& f, const std::string& label) {
  std::vector<std::optional<Vec3>> out(f.frame_count);
  const auto i = f.point_index(label);
  if (!i) return out;
  for (std::size_t fr = 0; fr < f.frame_count; ++fr) {
    const std::size_t idx = fr * f.point_count() + *i;
    if (f.valid[idx]) out[fr] = Vec3(f.xyz[idx * 3], f.xyz[idx * 3 + 1], f.xyz[idx * 3 + 2]);
  }
  return out;
}

// Error statistics of one output: largest error, frames compared, frames Nexus has and
// we do not.
struct Stat {
  double max = 0;
  std::size_t compared = 0, missing = 0;
  void add(double e) {
    max = std::max(max, e);
    ++compared;
  }
};

// The segments whose Nexus bones pigstream relates to its own frames.
constexpr Segment kBoneSegments[] = {
    Segment::Head,     Segment::Thorax,  Segment::LClavicle, Segment::RClavicle, Segment::LHumerus,
    Segment::RHumerus, Segment::LRadius, Segment::RRadius,   Segment::LHand,     Segment::RHand,
};

double angle_between_deg(const Vec3& a, const Vec3& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * kDegPerRad;
}

// Compares every output Nexus wrote in `ref` with `ours` (one Kinematics per C3D frame).
void expect_matches_nexus(const protocol::C3dFile& ref, const std::vector<Kinematics>& ours) {
  ASSERT_EQ(ours.size(), ref.frame_count);
  const auto n = ref.frame_count;
  auto check_pos = [&](const std::string& what, const std::vector<std::optional<Vec3>>& nexus,
                       auto get) {
    Stat s;
    for (std::size_t f = 0; f < n; ++f) {
      if (!nexus[f]) continue;
      const std::optional<Vec3> v = get(ours[f]);
      if (!v) {
        ++s.missing;
        continue;
      }
      s.add((*v - *nexus[f]).norm());
    }
    EXPECT_GT(s.compared, 0u) << what;
    EXPECT_EQ(s.missing, 0u) << what;
    EXPECT_LT(s.max, kTolMm) << what << " max error mm";
  };
  constexpr std::pair<Joint, const char*> kJoints[] = {
      {Joint::LSJC, "LCLO"}, {Joint::RSJC, "RCLO"}, {Joint::LEJC, "LHUO"},
      {Joint::REJC, "RHUO"}, {Joint::LWJC, "LRAO"}, {Joint::RWJC, "RRAO"}};
  for (auto [j, label] : kJoints) {
    check_pos(std::string(name(j)), nexus_point(ref, label),
              [j = j](const Kinematics& k) -> std::optional<Vec3> {
                if (!k.has(j)) return std::nullopt;
                return k.at(j);
              });
  }
  const auto lf = nexus_point(ref, "LFHD"), rf = nexus_point(ref, "RFHD");
  for (const Segment seg : kBoneSegments) {
    const std::string code(nexus::bone_code(seg));
    const auto O = nexus_point(ref, code + "O");
    const auto A = nexus_point(ref, code + "A");
    const auto L = nexus_point(ref, code + "L");
    const auto P = nexus_point(ref, code + "P");
    // Our origins from Nexus's points, as pigcheck.py derives them.
    std::vector<std::optional<Vec3>> origin(n);
    const auto wjc = nexus_point(ref, seg == Segment::LHand ? "LRAO" : "RRAO");
    for (std::size_t f = 0; f < n; ++f) {
      if (seg == Segment::Head) {
        if (lf[f] && rf[f] && O[f]) origin[f] = nexus::head_origin(*lf[f], *rf[f]);
      } else if (seg == Segment::LHand || seg == Segment::RHand) {
        if (O[f] && wjc[f]) origin[f] = nexus::hand_origin_from_bone(*O[f], *wjc[f]);
      } else {
        origin[f] = O[f];
      }
    }
    check_pos(std::string(name(seg)) + ".origin", origin,
              [seg](const Kinematics& k) -> std::optional<Vec3> {
                if (!k.has(seg)) return std::nullopt;
                return k.at(seg).origin;
              });
    Stat s, points;
    nexus::Bones bones;
    for (std::size_t f = 0; f < n; ++f) {
      if (!(O[f] && A[f] && L[f] && P[f])) continue;
      if (!ours[f].has(seg)) {
        ++s.missing;
        continue;
      }
      Mat3 R_lab_bone;
      R_lab_bone << (*A[f] - *O[f]).normalized(), (*L[f] - *O[f]).normalized(),
          (*P[f] - *O[f]).normalized();
      const Mat3 nexus_axes = nexus::R_lab_segment_from_bone(seg, R_lab_bone);
      double worst = 0;
      for (int i = 0; i < 3; ++i) {
        worst = std::max(
            worst, angle_between_deg(ours[f].at(seg).R_lab_segment.col(i), nexus_axes.col(i)));
      }
      s.add(worst);
      // The bone points as we write them: every point of the arm bones; the head's origin
      // given Nexus's head length; the thorax's origin (its length is Nexus's own).
      nexus::bones_from_kinematics(ours[f], bones);
      if (!bones.has(seg)) continue;
      const nexus::BonePoints& b = bones.at(seg);
      const Vec3* nexus_points[4] = {&*O[f], &*A[f], &*L[f], &*P[f]};
      if (seg == Segment::Head) {
        points.add(
            (nexus::head_bone_origin(ours[f].at(seg), (*A[f] - *O[f]).norm()) - *O[f]).norm());
      } else if (seg == Segment::Thorax) {
        points.add((b.p_lab_O - *O[f]).norm());
      } else {
        double worst_mm = 0;
        for (std::size_t i = 0; i < 4; ++i) {
          worst_mm = std::max(worst_mm, (b.point(i) - *nexus_points[i]).norm());
        }
        points.add(worst_mm);
      }
    }
    EXPECT_GT(s.compared, 0u) << name(seg) << ".axes";
    EXPECT_EQ(s.missing, 0u) << name(seg) << ".axes";
    EXPECT_LT(s.max, kTolDeg) << name(seg) << ".axes max error deg";
    EXPECT_EQ(points.compared, s.compared) << code << " bone points";
    EXPECT_LT(points.max, kTolMm) << code << " bone points max error mm";
  }
  for (std::size_t ai = 0; ai < kAngleCount; ++ai) {
    const Angle a = static_cast<Angle>(ai);
    const auto nexus = nexus_point(ref, std::string(name(a)));
    Stat s;
    for (std::size_t f = 0; f < n; ++f) {
      if (!nexus[f]) continue;
      if (!ours[f].has(a)) {
        ++s.missing;
        continue;
      }
      // As written, without wrapping the difference (pigcheck.py --exact-angles): Nexus
      // keeps angles continuous, so a 360 deg or branch difference is an error.
      double worst = 0;
      for (int c = 0; c < 3; ++c) {
        worst = std::max(worst, std::abs(ours[f].at(a)[c] - (*nexus[f])[c]));
      }
      s.add(worst);
    }
    EXPECT_GT(s.compared, 0u) << name(a);
    EXPECT_EQ(s.missing, 0u) << name(a);
    EXPECT_LT(s.max, kTolDeg) << name(a) << " max error deg";
  }
}

struct PipelineRun {
  Calibration calibration;
  std::vector<Kinematics> frames;
  std::vector<FrameOutcome> outcomes;
};

// Calibrates on `stat`, then runs `trial` through the pipeline; offline progression
// (Nexus's whole-trial rule) unless `live`.
PipelineRun run_pipeline(const std::vector<MarkerFrame>& static_frames,
                         const protocol::C3dFile& trial, SubjectConfig cfg, bool live = false) {
  PipelineRun r;
  Pipeline p(cfg);
  Kinematics k;
  p.start_calibration();
  for (const auto& f : static_frames) p.process(f, k);
  auto c = p.lock();
  EXPECT_TRUE(c.ok()) << c.status().message();
  if (!c.ok()) return r;
  r.calibration = *c;
  const auto frames = protocol::marker_frames(trial);
  if (!live) p.set_offline_progression(progression_from_trial(frames));
  for (const auto& f : frames) {
    r.outcomes.push_back(p.process(f, k));
    r.frames.push_back(k);
  }
  return r;
}

PipelineRun run_pipeline(const protocol::C3dFile& stat, const protocol::C3dFile& trial,
                         SubjectConfig cfg, bool live = false) {
  return run_pipeline(protocol::marker_frames(stat), trial, std::move(cfg), live);
}

SubjectConfig config_with(const Measurements& m,
                          HeadOffsetPolicy::Mode head = HeadOffsetPolicy::Mode::Off) {
  SubjectConfig c;
  c.measurements = m;
  c.head_offset.mode = head;
  return c;
}

// Test_Files: Static_trial (facing +X) and Movement_trial (walking towards -X), Test.vsk.
class GoldenTestFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    PIGSTREAM_REQUIRE_REFDATA(stat_path, "cadop-pyCGM/Test_Files/Static_trial.c3d");
    PIGSTREAM_REQUIRE_REFDATA(trial_path, "cadop-pyCGM/Test_Files/Movement_trial.c3d");
    PIGSTREAM_REQUIRE_REFDATA(vsk_path, "cadop-pyCGM/Test_Files/Test.vsk");
    stat = load_c3d(stat_path);
    trial = load_c3d(trial_path);
    measurements = vsk_measurements(vsk_path);
  }
  protocol::C3dFile stat, trial;
  Measurements measurements;
};

// The kinematics messages of the walking trial hold the values the pipeline computed, to
// the fixed decimals of docs/messages.md (the shortest form once written them exactly):
// every joint, segment origin and axis, angle and Nexus bone point of every frame.
TEST_F(GoldenTestFiles, EncodedWalkingTrialReadsBackWithinTheFixedDecimals) {
  const PipelineRun r = run_pipeline(stat, trial, config_with(measurements));
  ASSERT_EQ(r.frames.size(), trial.frame_count);
  protocol::PartsFilter parts;
  parts.nexus_bones = true;
  std::size_t compared = 0;
  double max_mm_deg = 0, max_axis = 0;
  const auto compare = [&](const Vec3& written, const Vec3& value, double tol, double& max,
                           std::string_view what) {
    for (int c = 0; c < 3; ++c) {
      const double e = std::fabs(written[c] - value[c]);
      max = std::max(max, e);
      ++compared;
      ASSERT_LE(e, tol + std::ldexp(std::fabs(value[c]), -52)) << what << " " << c;
    }
  };
  for (const Kinematics& k : r.frames) {
    std::string line;
    protocol::encode_kinematics("Test", k, std::nullopt, parts, line);
    protocol::KinematicsMessage back;
    const auto e = protocol::decode_kinematics(line, back);
    ASSERT_TRUE(e.ok()) << e.message();
    const Kinematics& b = back.kinematics;
    ASSERT_EQ(b.joint_valid, k.joint_valid);
    ASSERT_EQ(b.segment_valid, k.segment_valid);
    ASSERT_EQ(b.angle_valid, k.angle_valid);
    for (std::size_t i = 0; i < kJointCount; ++i) {
      if (!k.joint_valid[i]) continue;
      compare(b.joints[i], k.joints[i], protocol::kKinematicsTolerance, max_mm_deg,
              name(static_cast<Joint>(i)));
    }
    for (std::size_t i = 0; i < kSegmentCount; ++i) {
      if (!k.segment_valid[i]) continue;
      const auto what = name(static_cast<Segment>(i));
      compare(b.segments[i].origin, k.segments[i].origin, protocol::kKinematicsTolerance,
              max_mm_deg, what);
      for (int c = 0; c < 3; ++c) {
        compare(b.segments[i].R_lab_segment.col(c), k.segments[i].R_lab_segment.col(c),
                protocol::kKinematicsAxisTolerance, max_axis, what);
      }
    }
    for (std::size_t i = 0; i < kAngleCount; ++i) {
      if (!k.angle_valid[i]) continue;
      compare(b.angles_deg[i], k.angles_deg[i], protocol::kKinematicsTolerance, max_mm_deg,
              name(static_cast<Angle>(i)));
    }
    nexus::Bones bones;
    nexus::bones_from_kinematics(k, bones);
    const auto j = nlohmann::json::parse(line)["nexus_bones"];
    for (std::size_t i = 0; i < kSegmentCount; ++i) {
      const auto s = static_cast<Segment>(i);
      if (s == Segment::Pelvis) continue;
      for (std::size_t p = 0; p < nexus::kBonePointSuffixes.size(); ++p) {
        const std::string code = std::string(nexus::bone_code(s)) + nexus::kBonePointSuffixes[p];
        ASSERT_EQ(j[code].is_null(), !bones.has(s)) << code;
        if (!bones.has(s)) continue;
        const Vec3 written(j[code][0].get<double>(), j[code][1].get<double>(),
                           j[code][2].get<double>());
        compare(written, bones.at(s).point(p), protocol::kKinematicsTolerance, max_mm_deg, code);
      }
    }
    if (HasFatalFailure()) return;
  }
  // Every output is valid on every frame of this trial: 6 joints, 11 segments (origin and
  // three axes), 14 angles and 40 bone points of 3 numbers.
  EXPECT_EQ(compared, r.frames.size() * 3 * (6 + 11 * 4 + 14 + 40));
  // The bounds are reached (so the test could fail), far below the 0.001 the outputs are
  // checked at.
  EXPECT_GT(max_mm_deg, 0.4 * protocol::kKinematicsTolerance);
  EXPECT_GT(max_axis, 0.4 * protocol::kKinematicsAxisTolerance);
}

TEST_F(GoldenTestFiles, WalkingTrialMatchesNexus) {
  const PipelineRun r = run_pipeline(stat, trial, config_with(measurements));
  EXPECT_EQ(progression_from_trial(protocol::marker_frames(trial)), Axis::NegX);
  EXPECT_EQ(r.calibration.facing, Axis::PosX);
  expect_matches_nexus(trial, r.frames);
}

struct StaticCase {
  const char* c3d;
  const char* vsk;
  HeadOffsetPolicy::Mode head;
  Axis progression;
};

class GoldenStatic : public ::testing::TestWithParam<StaticCase> {};

TEST_P(GoldenStatic, StaticTrialProcessedAsTrialMatchesNexus) {
  const StaticCase& c = GetParam();
  PIGSTREAM_REQUIRE_REFDATA(path, c.c3d);
  PIGSTREAM_REQUIRE_REFDATA(vsk_path, c.vsk);
  const auto file = load_c3d(path);
  const PipelineRun r = run_pipeline(file, file, config_with(vsk_measurements(vsk_path), c.head));
  ASSERT_FALSE(r.frames.empty());
  EXPECT_EQ(r.frames.front().progression, c.progression);
  expect_matches_nexus(file, r.frames);
}

// Sample_2's Nexus bones have its head offset applied (policy auto); the others do not.
INSTANTIATE_TEST_SUITE_P(
    Refdata, GoldenStatic,
    ::testing::Values(
        StaticCase{"cadop-pyCGM/Test_Files/Static_trial.c3d", "cadop-pyCGM/Test_Files/Test.vsk",
                   HeadOffsetPolicy::Mode::Off, Axis::PosX},
        StaticCase{"cadop-pyCGM/59993_Frame/59993_Frame_Static.c3d",
                   "cadop-pyCGM/59993_Frame/59993_Frame_SM.vsk", HeadOffsetPolicy::Mode::Off,
                   Axis::PosX},
        StaticCase{"cadop-pyCGM/ROM/Sample_Static.c3d", "cadop-pyCGM/ROM/Sample_SM.vsk",
                   HeadOffsetPolicy::Mode::Off, Axis::PosY},
        StaticCase{"cadop-pyCGM/Sample_2/RoboStatic.c3d", "cadop-pyCGM/Sample_2/RoboSM.vsk",
                   HeadOffsetPolicy::Mode::Auto, Axis::PosX}));

TEST(Golden, Sample2HeadOffsetMatchesTheVsk) {
  PIGSTREAM_REQUIRE_REFDATA(path, "cadop-pyCGM/Sample_2/RoboStatic.c3d");
  PIGSTREAM_REQUIRE_REFDATA(vsk_path, "cadop-pyCGM/Sample_2/RoboSM.vsk");
  std::optional<double> vsk_head;
  const auto m = vsk_measurements(vsk_path, &vsk_head);
  ASSERT_TRUE(vsk_head);
  EXPECT_NEAR(*vsk_head, 0.290629, 1e-6);
  const auto file = load_c3d(path);
  const PipelineRun r = run_pipeline(file, file, config_with(m));
  // Nexus's head offset: the head frame of the marker means (the mean of per-frame
  // angles, 0.2906277, is 1.3e-6 away).
  EXPECT_NEAR(*r.calibration.head_offset_rad, *vsk_head, 1e-6);
  EXPECT_FALSE(r.calibration.head_offset_applied);  // policy off reports it only
  // The offset Nexus applied to its head bone, read back from HEDO/HEDA/HEDL/HEDP against
  // the head frame without offset, averaged over the frames.
  const auto frames = protocol::marker_frames(file);
  const auto O = nexus_point(file, "HEDO"), A = nexus_point(file, "HEDA");
  double sum = 0;
  std::size_t n = 0;
  FixedValues fixed = fixed_values(m);
  ModelParams params;  // policy off: the head frame without offset
  for (std::size_t f = 0; f < frames.size(); ++f) {
    if (!O[f] || !A[f]) continue;
    Kinematics k;
    compute_kinematics(frames[f], fixed, params, k);
    if (!k.has(Segment::Head)) continue;
    const Mat3& R = k.at(Segment::Head).R_lab_segment;
    const Vec3 x_nexus = R.transpose() * (*A[f] - *O[f]).normalized();  // in our head frame
    // Ours rotated by +offset about Y: X' = (cos o, 0, -sin o).
    sum += std::atan2(-x_nexus.z(), x_nexus.x());
    ++n;
  }
  ASSERT_GT(n, 100u);
  EXPECT_NEAR(*r.calibration.head_offset_rad, sum / static_cast<double>(n), 1e-6);
}

TEST(Golden, EveryPublicStaticWithAHeadOffsetGivesNexussOffsetWithin1e6Rad) {
  // Sample_2 is the only public static whose VSK holds a non-zero (applied) offset; the
  // others hold 0 because Nexus did not compute one (policy off there).
  struct Case {
    const char* c3d;
    const char* vsk;
  };
  std::size_t with_offset = 0;
  for (const Case& c :
       {Case{"cadop-pyCGM/Sample_2/RoboStatic.c3d", "cadop-pyCGM/Sample_2/RoboSM.vsk"},
        Case{"cadop-pyCGM/Test_Files/Static_trial.c3d", "cadop-pyCGM/Test_Files/Test.vsk"},
        Case{"cadop-pyCGM/59993_Frame/59993_Frame_Static.c3d",
             "cadop-pyCGM/59993_Frame/59993_Frame_SM.vsk"},
        Case{"cadop-pyCGM/ROM/Sample_Static.c3d", "cadop-pyCGM/ROM/Sample_SM.vsk"}}) {
    PIGSTREAM_REQUIRE_REFDATA(path, c.c3d);
    PIGSTREAM_REQUIRE_REFDATA(vsk_path, c.vsk);
    std::optional<double> vsk_head;
    const auto m = vsk_measurements(vsk_path, &vsk_head);
    if (!vsk_head || *vsk_head == 0.0) continue;
    ++with_offset;
    const auto file = load_c3d(path);
    const PipelineRun r = run_pipeline(file, file, config_with(m, HeadOffsetPolicy::Mode::Auto));
    EXPECT_NEAR(*r.calibration.head_offset_rad, *vsk_head, 1e-6) << c.c3d;
  }
  EXPECT_EQ(with_offset, 1u);
}

TEST_F(GoldenTestFiles, LiveAutoProgressionMatchesNexusOnEveryFrame) {
  // The static faces +X, the walk -X: the live rule starts the trial's sequence with the
  // direction the thorax faces in its first frame (-X), which is also the axis of travel,
  // so there is no switch and every frame equals Nexus's whole-trial progression.
  const PipelineRun r = run_pipeline(stat, trial, config_with(measurements), /*live=*/true);
  ASSERT_EQ(r.frames.size(), trial.frame_count);
  EXPECT_EQ(r.calibration.facing, Axis::PosX);
  for (std::size_t i = 0; i < r.frames.size(); ++i) {
    EXPECT_EQ(r.frames[i].progression, Axis::NegX) << "frame " << i;
    if (i > 0) {
      EXPECT_FALSE(r.outcomes[i].progression_changed) << "frame " << i;
    }
  }
  expect_matches_nexus(trial, r.frames);
}

TEST_F(GoldenTestFiles, OneFrameStaticLocksAndTheWalkMatchesNexus) {
  // One frame cut from the middle of Static_trial: locks without force (warning
  // few_frames) and, with the same policies as the full static, the walk matches Nexus.
  const auto all = protocol::marker_frames(stat);
  const std::vector<MarkerFrame> one{all[all.size() / 2]};
  const PipelineRun r = run_pipeline(one, trial, config_with(measurements));
  ASSERT_EQ(r.calibration.quality.frames_used, 1);
  bool few = false;
  for (const auto& w : r.calibration.quality.warnings)
    few |= w.code == CalibrationWarningCode::FewFrames;
  EXPECT_TRUE(few);
  EXPECT_EQ(r.calibration.facing, Axis::PosX);
  expect_matches_nexus(trial, r.frames);
}

TEST_F(GoldenTestFiles, StaticQualityFiguresMatchAnIndependentComputation) {
  // Two-pass mean and RMS distance (not the pipeline's running Welford sums), per marker
  // over the frames where it is present; the per-frame head angle spread likewise.
  const auto frames = protocol::marker_frames(stat);
  const PipelineRun r = run_pipeline(stat, stat, config_with(measurements));
  const CalibrationQuality& q = r.calibration.quality;
  ASSERT_EQ(q.frames_used, static_cast<std::int64_t>(frames.size()));
  for (std::size_t mi = 0; mi < kMarkerCount; ++mi) {
    const Marker m = static_cast<Marker>(mi);
    Vec3 sum = Vec3::Zero();
    std::int64_t n = 0;
    for (const auto& f : frames) {
      if (f.has(m) && f.at(m).allFinite()) {
        sum += f.at(m);
        ++n;
      }
    }
    EXPECT_EQ(q.markers[mi].frames_missing, static_cast<std::int64_t>(frames.size()) - n)
        << name(m);
    if (n == 0) {
      EXPECT_FALSE(q.markers[mi].rms_motion_mm) << name(m);
      continue;
    }
    const Vec3 mean = sum / static_cast<double>(n);
    double ss = 0;
    for (const auto& f : frames) {
      if (f.has(m) && f.at(m).allFinite()) ss += (f.at(m) - mean).squaredNorm();
    }
    ASSERT_TRUE(q.markers[mi].rms_motion_mm) << name(m);
    EXPECT_NEAR(*q.markers[mi].rms_motion_mm, std::sqrt(ss / static_cast<double>(n)), 1e-9)
        << name(m);
  }
  std::vector<double> angles;
  for (const auto& f : frames) {
    if (auto a = head_offset_angle(f)) angles.push_back(*a);
  }
  ASSERT_FALSE(angles.empty());
  double mean = 0;
  for (double a : angles) mean += a / static_cast<double>(angles.size());
  double ss = 0;
  for (double a : angles) ss += (a - mean) * (a - mean);
  ASSERT_TRUE(q.head_offset_spread_rad);
  EXPECT_NEAR(*q.head_offset_spread_rad, std::sqrt(ss / static_cast<double>(angles.size())), 1e-12);
  ::testing::Test::RecordProperty("warnings", static_cast<int>(q.warnings.size()));
}

TEST_F(GoldenTestFiles, RealMarkerGapsNullOnlyTheirDependents) {
  const SubjectConfig cfg = config_with(measurements);
  FixedValues fixed = fixed_values(cfg.measurements);
  ModelParams params;
  params.progression = Axis::NegX;
  const auto frames = protocol::marker_frames(trial);
  // Occlude LELB and CLAV on every 5th frame: the left arm below the shoulder, then the
  // whole thorax chain, go null on those frames only; the head stays bit-identical.
  std::size_t checked = 0;
  for (std::size_t i = 0; i < frames.size(); i += 5) {
    Kinematics full, gap;
    compute_kinematics(frames[i], fixed, params, full);
    MarkerFrame f = frames[i];
    f.clear(Marker::LELB);
    compute_kinematics(f, fixed, params, gap);
    EXPECT_FALSE(gap.has(Joint::LEJC) || gap.has(Segment::LHand) || gap.has(Angle::LElbow) ||
                 gap.has(Angle::LShoulder));
    EXPECT_TRUE(gap.has(Joint::LSJC) && gap.has(Angle::RElbow) && gap.has(Angle::LNeck));
    EXPECT_EQ(std::memcmp(gap.at(Angle::RWrist).data(), full.at(Angle::RWrist).data(), 24), 0);
    EXPECT_EQ(std::memcmp(gap.at(Joint::LSJC).data(), full.at(Joint::LSJC).data(), 24), 0);
    f.clear(Marker::CLAV);
    compute_kinematics(f, fixed, params, gap);
    EXPECT_EQ(gap.joint_valid.count(), 0u);
    EXPECT_TRUE(gap.has(Segment::Head) && gap.has(Angle::LHead) && !gap.has(Angle::LNeck));
    EXPECT_EQ(std::memcmp(gap.at(Angle::LHead).data(), full.at(Angle::LHead).data(), 24), 0);
    ++checked;
  }
  EXPECT_GT(checked, 60u);
}

}  // namespace
}  // namespace pigstream::core
