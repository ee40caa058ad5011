#include "pigstream/protocol/jsonl.hpp"
#include "pigstream/protocol/messages.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pigstream::protocol {
namespace {

core::Kinematics random_kinematics(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-2000.0, 2000.0);
  core::Kinematics k;
  k.frame = static_cast<std::int64_t>(rng() % 100000);
  if (rng() % 2) k.time = u(rng);
  k.state = static_cast<core::State>(rng() % 3);
  if (rng() % 3) k.progression = static_cast<core::Axis>(rng() % 4);
  for (std::size_t i = 0; i < core::kJointCount; ++i) {
    k.joints[i] = core::Vec3(u(rng), u(rng), u(rng));
    k.joint_valid[i] = rng() % 4 != 0;
  }
  for (std::size_t i = 0; i < core::kSegmentCount; ++i) {
    k.segments[i].origin = core::Vec3(u(rng), u(rng), u(rng));
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) k.segments[i].R_lab_segment(r, c) = u(rng) / 2000.0;
    }
    k.segment_valid[i] = rng() % 4 != 0;
  }
  for (std::size_t i = 0; i < core::kAngleCount; ++i) {
    k.angles_deg[i] = core::Vec3(u(rng) / 10, u(rng) / 10, u(rng) / 10);
    k.angle_valid[i] = rng() % 4 != 0;
  }
  return k;
}

// Each coordinate of `b` within `tol` (plus the double's own rounding) of `a`'s.
void expect_near(const core::Vec3& a, const core::Vec3& b, double tol) {
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(a[c], b[c], tol + std::ldexp(std::fabs(a[c]), -52));
}

// `b` is `a` read back: equal but for the fixed decimals of the vectors.
void expect_same(const core::Kinematics& a, const core::Kinematics& b) {
  EXPECT_EQ(a.frame, b.frame);
  EXPECT_EQ(a.time, b.time);
  EXPECT_EQ(a.state, b.state);
  EXPECT_EQ(a.progression, b.progression);
  EXPECT_EQ(a.joint_valid, b.joint_valid);
  EXPECT_EQ(a.segment_valid, b.segment_valid);
  EXPECT_EQ(a.angle_valid, b.angle_valid);
  for (std::size_t i = 0; i < core::kJointCount; ++i) {
    if (a.joint_valid[i]) expect_near(a.joints[i], b.joints[i], kKinematicsTolerance);
  }
  for (std::size_t i = 0; i < core::kSegmentCount; ++i) {
    if (!a.segment_valid[i]) continue;
    expect_near(a.segments[i].origin, b.segments[i].origin, kKinematicsTolerance);
    for (int c = 0; c < 3; ++c) {
      expect_near(a.segments[i].R_lab_segment.col(c), b.segments[i].R_lab_segment.col(c),
                  kKinematicsAxisTolerance);
    }
  }
  for (std::size_t i = 0; i < core::kAngleCount; ++i) {
    if (a.angle_valid[i]) expect_near(a.angles_deg[i], b.angles_deg[i], kKinematicsTolerance);
  }
}

TEST(DecodeKinematics, RoundTripsEncodedFramesWithinTheirFixedDecimals) {
  std::mt19937_64 rng(21);
  for (int i = 0; i < 300; ++i) {
    const core::Kinematics k = random_kinematics(rng);
    std::string text;
    const std::optional<std::int64_t> latency =
        (i % 2) ? std::optional<std::int64_t>(i) : std::nullopt;
    encode_kinematics("S01", k, latency, PartsFilter{}, text);
    KinematicsMessage back;
    auto e = decode_kinematics(text, back);
    ASSERT_TRUE(e.ok()) << e.message();
    EXPECT_EQ(back.subject, "S01");
    EXPECT_EQ(back.latency_us, latency);
    expect_same(k, back.kinematics);
  }
}

TEST(DecodeKinematics, FilteredOutPartsAreInvalid) {
  std::mt19937_64 rng(1);
  core::Kinematics k = random_kinematics(rng);
  k.joint_valid.set();
  PartsFilter parts;
  parts.joints = false;
  std::string text;
  encode_kinematics("S01", k, std::nullopt, parts, text);
  KinematicsMessage back;
  ASSERT_TRUE(decode_kinematics(text, back).ok());
  EXPECT_TRUE(back.kinematics.joint_valid.none());
}

TEST(DecodeKinematics, RejectsBadMessages) {
  KinematicsMessage m;
  for (const char* bad :
       {"", "[]", R"({"type":"markers","subject":"S","frame":1})",
        R"({"type":"kinematics","subject":"S","frame":1.5})",
        R"({"type":"kinematics","subject":"S","frame":1,"state":"asleep"})",
        R"({"type":"kinematics","subject":"S","frame":1,"joints":{"LKJC":null}})",
        R"({"type":"kinematics","subject":"S","frame":1,"joints":{"LSJC":[1,2]}})",
        R"({"type":"kinematics","subject":"S","frame":1,"segments":{"Head":{"origin":[1,2,3]}}})",
        R"({"v":2,"type":"kinematics","subject":"S","frame":1})"}) {
    auto e = decode_kinematics(bad, m);
    ASSERT_FALSE(e.ok()) << bad;
    EXPECT_FALSE(e.message().empty());
  }
}

std::string sample_recording() {
  core::Calibration c;
  core::MarkerFrame f;
  f.frame = 10;
  f.set(core::Marker::C7, core::Vec3(1, 2, 3));
  core::Kinematics k;
  k.frame = 10;
  std::string text;
  encode_calibration("S01", c, core::Axis::PosX, text);
  text += "\n\n";
  encode_markers("S01", f, text);
  text += "\r\n";
  encode_kinematics("S01", k, std::nullopt, PartsFilter{}, text);
  text += "\n{\"type\":\"future_message\",\"x\":1}\n";
  encode_dropped(1, 2, text);
  text += "\n";
  return text;
}

TEST(JsonlReader, ReadsEachKindOfLine) {
  auto r = read_jsonl(sample_recording());
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(r->markers.size(), 1u);
  EXPECT_EQ(r->markers[0].frame.frame, 10);
  EXPECT_TRUE(r->markers[0].frame.has(core::Marker::C7));
  ASSERT_EQ(r->kinematics.size(), 1u);
  EXPECT_EQ(r->kinematics[0].kinematics.frame, 10);
  ASSERT_EQ(r->calibrations.size(), 1u);
  EXPECT_NE(r->calibrations[0].find("\"calibration\""), std::string::npos);
  EXPECT_EQ(r->other_lines, 2u);
  EXPECT_EQ(r->blank_lines, 1u);
}

TEST(JsonlReader, OptionsSkipUnwantedKinds) {
  JsonlOptions opt;
  opt.kinematics = false;
  auto r = read_jsonl(sample_recording(), opt);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->kinematics.empty());
  EXPECT_EQ(r->other_lines, 3u);
}

TEST(JsonlReader, BadLineRejectsTheFileNamingTheLine) {
  std::string text = sample_recording();
  text.insert(0, "{\"type\":\"markers\",\"subject\":\"S01\",\"frame\":\"x\",\"markers\":{}}\n");
  auto r = read_jsonl(text);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().message().rfind("line 1: ", 0), 0u) << r.status().message();
  auto g = read_jsonl("{\"type\":\"error\",\"error\":\"x\"}\nnot json\n");
  ASSERT_FALSE(g.ok());
  EXPECT_EQ(g.status().message(), "line 2: not valid JSON");
}

TEST(JsonlReader, CutShortLastLineIsDroppedWhenAllowed) {
  std::string text = sample_recording();
  text += "{\"type\":\"markers\",\"subject\":\"S01\",\"fra";
  EXPECT_FALSE(read_jsonl(text).ok());
  std::size_t tail = 0;
  auto r = read_jsonl(text, {}, &tail);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(tail, 1u);
  EXPECT_EQ(r->markers.size(), 1u);
}

}  // namespace
}  // namespace pigstream::protocol
