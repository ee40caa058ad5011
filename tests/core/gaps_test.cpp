// Short-gap filling (core/gaps.hpp): rigid reconstruction of a cluster marker, the limit,
// and, on the reference walking trial with markers blanked for 5-20 frames, joint centres
// from filled markers against Nexus's (computed from the real markers).
#include "pigstream/core/gaps.hpp"
#include "pigstream/core/pipeline.hpp"
#include "pigstream/core/rotation.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/vsk.hpp"
#include "refdata.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <set>

namespace pigstream::core {
namespace {

// Joint centres from filled thorax markers against Nexus's (from the real markers).
constexpr double kFilledJointToleranceMm = 3.0;  // measured 2026-12-15: max 1.96, mean 0.57

MarkerFrame thorax_frame(const Mat3& R, const Vec3& t) {
  MarkerFrame f;
  f.set(Marker::C7, R * Vec3(0, 0, 500) + t);
  f.set(Marker::T10, R * Vec3(-20, 0, 300) + t);
  f.set(Marker::CLAV, R * Vec3(150, 0, 450) + t);
  f.set(Marker::STRN, R * Vec3(170, 0, 300) + t);
  return f;
}

TEST(GapFiller, OffByDefaultFillsNothing) {
  GapFiller g;
  MarkerFrame f = thorax_frame(Mat3::Identity(), Vec3::Zero());
  g.fill(f, 0.0);
  f.clear(Marker::C7);
  EXPECT_TRUE(g.fill(f, 0.01).none());
  EXPECT_FALSE(f.has(Marker::C7));
}

TEST(GapFiller, ReconstructsAMovedRigidClusterFromTheStaticShape) {
  GapFiller g;
  g.configure({true, 0.1});
  ClusterShapeMean mean;
  for (int i = 0; i < 10; ++i) mean.add(thorax_frame(Mat3::Identity(), Vec3::Zero()));
  g.set_reference(mean.shapes());
  const Mat3 R = Eigen::AngleAxisd(0.7, Vec3(0.2, 0.3, 1).normalized()).toRotationMatrix();
  const Vec3 t(1000, -200, 30);
  MarkerFrame full = thorax_frame(R, t);
  MarkerFrame f = full;
  g.fill(f, 0.0);
  f.clear(Marker::STRN);
  const auto filled = g.fill(f, 0.05);
  EXPECT_TRUE(filled.test(static_cast<std::size_t>(Marker::STRN)));
  EXPECT_EQ(filled.count(), 1u);
  ASSERT_TRUE(f.has(Marker::STRN));
  EXPECT_LT((f.at(Marker::STRN) - full.at(Marker::STRN)).norm(), 1e-9);
}

TEST(GapFiller, TheLockedShapeFillsAMarkerBeforeAnyCompleteFrame) {
  // Right after a restart: no complete frame yet, so only the calibration's shape can fill.
  ClusterShapeMean mean;
  mean.add(thorax_frame(Mat3::Identity(), Vec3::Zero()));
  const Mat3 R = Eigen::AngleAxisd(-0.4, Vec3::UnitZ()).toRotationMatrix();
  const Vec3 t(300, 40, 0);
  const MarkerFrame full = thorax_frame(R, t);
  auto run = [&](GapFiller& g) {
    g.configure({true, 0.1});
    MarkerFrame first = full;
    first.clear(Marker::T10);  // C7 seen, the cluster incomplete
    g.fill(first, 0.0);
    MarkerFrame f = full;
    f.clear(Marker::C7);
    const auto filled = g.fill(f, 0.01);
    return f.has(Marker::C7) && filled.count() == 1 ? std::optional<Vec3>(f.at(Marker::C7))
                                                    : std::nullopt;
  };
  GapFiller without;
  EXPECT_FALSE(run(without)) << "no complete frame, no calibration shape: nothing to fill from";
  GapFiller with;
  with.set_reference(mean.shapes());
  const auto c7 = run(with);
  ASSERT_TRUE(c7);
  EXPECT_LT((*c7 - full.at(Marker::C7)).norm(), 1e-9);
}

TEST(ClusterShapeMean, MeanOfCompleteFramesOnlyAndDegenerateShapesDropped) {
  ClusterShapeMean mean;
  EXPECT_FALSE(mean.shapes()[1]);
  mean.add(thorax_frame(Mat3::Identity(), Vec3::Zero()));
  mean.add(thorax_frame(Mat3::Identity(), Vec3(0, 0, 10)));
  MarkerFrame partial = thorax_frame(Mat3::Identity(), Vec3(0, 0, 1000));
  partial.clear(Marker::CLAV);
  mean.add(partial);  // not a complete cluster: ignored
  const auto shapes = mean.shapes();
  EXPECT_FALSE(shapes[0]) << "no head marker seen";
  ASSERT_TRUE(shapes[1]);
  EXPECT_LT(((*shapes[1])[0] - Vec3(0, 0, 505)).norm(), 1e-12);  // C7
  EXPECT_TRUE(cluster_shapes_error(shapes).empty());

  ClusterShapes bad{};
  bad[0] = ClusterShape{Vec3(0, 0, 0), Vec3(100, 0, 0), Vec3(200, 0, 0), Vec3(0, 100, 0)};
  EXPECT_NE(cluster_shapes_error(bad).find("head"), std::string::npos) << "three on a line";
  bad[0] = ClusterShape{Vec3(0, 0, 0), Vec3(100, 0, 0), Vec3(0, 100, 0), Vec3(0, 0, 2e6)};
  EXPECT_FALSE(cluster_shapes_error(bad).empty()) << "beyond 1e6 mm";
  bad[0]->at(3) = Vec3(0, 0, std::nan(""));
  EXPECT_FALSE(cluster_shapes_error(bad).empty()) << "not finite";

  ClusterShapeMean collinear;
  MarkerFrame line;
  for (std::size_t i = 0; i < 4; ++i) line.set(kGapClusters[1][i], Vec3(10.0 * i, 0, 0));
  collinear.add(line);
  EXPECT_FALSE(collinear.shapes()[1]) << "a shape import would refuse is not produced";
}

TEST(GapFiller, NeverFillsBeyondTheLimitNorWithTwoMarkersMissing) {
  GapFiller g;
  g.configure({true, 0.1});
  MarkerFrame f = thorax_frame(Mat3::Identity(), Vec3::Zero());
  g.fill(f, 0.0);  // no static: the last complete frame is the reference
  int filled = 0;
  for (int i = 1; i <= 20; ++i) {
    MarkerFrame g_f = thorax_frame(Mat3::Identity(), Vec3::Zero());
    g_f.clear(Marker::C7);
    if (g.fill(g_f, i * 0.01).any()) ++filled;
    EXPECT_EQ(g_f.has(Marker::C7), i * 0.01 <= 0.1 + 1e-12) << "frame " << i;
  }
  EXPECT_EQ(filled, 10);
  MarkerFrame two = thorax_frame(Mat3::Identity(), Vec3::Zero());
  g.fill(two, 1.0);
  two.clear(Marker::C7);
  two.clear(Marker::T10);
  EXPECT_TRUE(g.fill(two, 1.01).none()) << "three markers are needed to place a fourth";
}

TEST(OutputsUsing, HeadMarkersReachOnlyHeadOutputs) {
  std::bitset<kMarkerCount> head;
  head.set(static_cast<std::size_t>(Marker::LBHD));
  std::set<std::string> got;
  for_each_output_using(head, [&](std::string_view n) { got.emplace(n); });
  EXPECT_EQ(got, (std::set<std::string>{"Head", "LHeadAngles", "RHeadAngles", "LNeckAngles",
                                        "RNeckAngles"}));
  std::bitset<kMarkerCount> thorax;
  thorax.set(static_cast<std::size_t>(Marker::C7));
  got.clear();
  for_each_output_using(thorax, [&](std::string_view n) { got.emplace(n); });
  EXPECT_TRUE(got.count("LWJC") && got.count("Thorax") && got.count("LElbowAngles"));
  EXPECT_FALSE(got.count("Head") || got.count("LHeadAngles") || got.count("Pelvis"));
}

std::vector<std::uint8_t> bytes_of(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Walking trial, Test_Files: blanked markers filled from the static's cluster shape; the
// joint centres computed from them against Nexus's (from the real markers).
TEST(GapFillerGolden, WalkingTrialBlankedMarkersGiveJointCentresNearNexus) {
  PIGSTREAM_REQUIRE_REFDATA(stat_path, "cadop-pyCGM/Test_Files/Static_trial.c3d");
  PIGSTREAM_REQUIRE_REFDATA(trial_path, "cadop-pyCGM/Test_Files/Movement_trial.c3d");
  PIGSTREAM_REQUIRE_REFDATA(vsk_path, "cadop-pyCGM/Test_Files/Test.vsk");
  const auto stat_bytes = bytes_of(stat_path), trial_bytes = bytes_of(trial_path),
             vsk_bytes = bytes_of(vsk_path);
  auto stat = protocol::parse_c3d(stat_bytes);
  auto trial = protocol::parse_c3d(trial_bytes);
  auto vsk = protocol::parse_vsk(
      std::string_view(reinterpret_cast<const char*>(vsk_bytes.data()), vsk_bytes.size()));
  ASSERT_TRUE(stat.ok() && trial.ok() && vsk.ok());
  SubjectConfig cfg;
  cfg.measurements = vsk->measurements;
  cfg.head_offset.mode = HeadOffsetPolicy::Mode::Off;
  Pipeline p(cfg);
  GapFiller g;
  const double max_gap_s = kDefaultMaxGapS;
  g.configure({true, max_gap_s});
  Kinematics k;
  p.start_calibration();
  for (const auto& f : protocol::marker_frames(*stat)) p.process(f, k);
  auto locked = p.lock();
  ASSERT_TRUE(locked.ok());
  ASSERT_TRUE(locked->cluster_shapes[0] && locked->cluster_shapes[1]);
  g.set_reference(locked->cluster_shapes);  // the locked calibration's shapes
  const auto frames = protocol::marker_frames(*trial);
  p.set_offline_progression(progression_from_trial(frames));
  const double rate = trial->rate_hz;
  ASSERT_GT(rate, 0);

  // Nexus's joint centres (the origins of the segments they define).
  const std::pair<Joint, const char*> kJoints[] = {{Joint::LSJC, "LCLO"}, {Joint::RSJC, "RCLO"},
                                                   {Joint::LEJC, "LHUO"}, {Joint::REJC, "RHUO"},
                                                   {Joint::LWJC, "LRAO"}, {Joint::RWJC, "RRAO"}};
  auto nexus = [&](const char* label, std::size_t fr) -> std::optional<Vec3> {
    const auto i = trial->point_index(label);
    if (!i) return std::nullopt;
    const std::size_t idx = fr * trial->point_count() + *i;
    if (!trial->valid[idx]) return std::nullopt;
    return Vec3(trial->xyz[idx * 3], trial->xyz[idx * 3 + 1], trial->xyz[idx * 3 + 2]);
  };

  // Blanks: (marker, first frame, length), lengths 5..20 frames, across the trial.
  struct Blank {
    Marker m;
    std::size_t first, length;
  };
  std::vector<Blank> blanks;
  const Marker kBlanked[] = {Marker::C7,  Marker::STRN, Marker::CLAV,
                             Marker::T10, Marker::LFHD, Marker::RBHD};
  std::size_t at = 20, n = 0;
  while (at + 25 < frames.size()) {
    blanks.push_back({kBlanked[n % std::size(kBlanked)], at, 5 + (n * 5) % 16});
    at += 40;
    ++n;
  }
  double max_err = 0, sum_err = 0;
  std::size_t compared = 0, filled_frames = 0, beyond_limit_blank = 0;
  for (std::size_t fr = 0; fr < frames.size(); ++fr) {
    MarkerFrame f = frames[fr];
    const Blank* blank = nullptr;
    for (const auto& b : blanks) {
      if (fr >= b.first && fr < b.first + b.length && f.has(b.m)) blank = &b;
    }
    if (blank) f.clear(blank->m);
    const double t = static_cast<double>(fr) / rate;
    const auto filled = g.fill(f, t);
    p.process(f, k);
    if (!blank) continue;
    const double since_seen = static_cast<double>(fr + 1 - blank->first) / rate;
    if (since_seen > max_gap_s + 1e-9) {
      ++beyond_limit_blank;
      EXPECT_TRUE(filled.none()) << "frame " << fr << ": filled " << since_seen * 1e3
                                 << " ms into a gap (limit " << max_gap_s * 1e3 << " ms)";
      continue;
    }
    if (!filled.test(static_cast<std::size_t>(blank->m))) continue;  // cluster incomplete
    ++filled_frames;
    const bool thorax = blank->m == Marker::C7 || blank->m == Marker::T10 ||
                        blank->m == Marker::CLAV || blank->m == Marker::STRN;
    if (!thorax) continue;  // head markers feed no joint centre
    for (auto [j, label] : kJoints) {
      const auto ref = nexus(label, fr);
      if (!ref || !k.has(j)) continue;
      const double e = (k.at(j) - *ref).norm();
      max_err = std::max(max_err, e);
      sum_err += e;
      ++compared;
    }
  }
  std::printf(
      "gaps: %zu blanks, %zu filled frames, %zu frames beyond the limit left null, "
      "joint centres from filled thorax markers vs Nexus: max %.2f mm, mean %.2f mm "
      "(%zu compared)\n",
      blanks.size(), filled_frames, beyond_limit_blank, max_err,
      compared ? sum_err / static_cast<double>(compared) : 0.0, compared);
  EXPECT_GT(filled_frames, 50u);
  EXPECT_GT(beyond_limit_blank, 0u) << "some blanks must be longer than the limit";
  EXPECT_GT(compared, 100u);
  EXPECT_LT(max_err, kFilledJointToleranceMm);
}

}  // namespace
}  // namespace pigstream::core
