#include "pigstream/protocol/messages.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

namespace pigstream::protocol {
namespace {

using nlohmann::json;

double read_back(const std::string& s) {
  double v = 0;
  auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  EXPECT_EQ(ec, std::errc()) << s;
  EXPECT_EQ(ptr, s.data() + s.size()) << s;
  return v;
}

// A kinematics frame with every output valid and distinct values.
core::Kinematics full_kinematics() {
  core::Kinematics k;
  k.frame = 695;
  k.time = 5.791666666666667;
  k.state = core::State::Tracking;
  k.progression = core::Axis::NegX;
  for (std::size_t i = 0; i < core::kJointCount; ++i) {
    k.joints[i] = core::Vec3(100.0 + static_cast<double>(i), -2.5, 0.1);
    k.joint_valid.set(i);
  }
  for (std::size_t i = 0; i < core::kSegmentCount; ++i) {
    k.segments[i].origin = core::Vec3(static_cast<double>(i), 1.0 / 3.0, 1500.0);
    core::Mat3 R;
    R << 0.0, -1.0, 0.0,  //
        1.0, 0.0, 0.0,    //
        0.0, 0.0, 1.0;    // X axis = lab +Y, Y axis = lab -X, Z axis = lab Z
    k.segments[i].R_lab_segment = R;
    k.segment_valid.set(i);
  }
  for (std::size_t i = 0; i < core::kAngleCount; ++i) {
    k.angles_deg[i] = core::Vec3(static_cast<double>(i) + 0.125, -90.0, 179.99);
    k.angle_valid.set(i);
  }
  return k;
}

// ---------------------------------------------------------------- append_double

TEST(AppendDouble, WritesShortestFormThatReadsBackExactly) {
  std::mt19937_64 rng(7);
  for (int i = 0; i < 20000; ++i) {
    double v = 0;
    const std::uint64_t bits = rng();
    std::memcpy(&v, &bits, sizeof v);
    if (!std::isfinite(v)) continue;
    std::string s;
    append_double(v, s);
    EXPECT_EQ(read_back(s), v) << s;
    EXPECT_EQ(json::parse(s).get<double>(), v) << s;
  }
  std::string s;
  append_double(50.0, s);
  EXPECT_EQ(s, "50");
  s.clear();
  append_double(0.1, s);
  EXPECT_EQ(s, "0.1");
  s.clear();
  append_double(static_cast<double>(902.2787475585938f), s);
  EXPECT_EQ(s, "902.2787475585938");
}

TEST(AppendDouble, NonFiniteBecomesNull) {
  std::string s;
  append_double(std::numeric_limits<double>::infinity(), s);
  append_double(std::nan(""), s);
  EXPECT_EQ(s, "nullnull");
}

TEST(AppendDouble, AppendsWithoutTouchingExistingText) {
  std::string s = "x=";
  append_double(-1.5, s);
  EXPECT_EQ(s, "x=-1.5");
}

// ---------------------------------------------------------------- kinematics

TEST(EncodeKinematics, WritesTheInterfacesShape) {
  const auto k = full_kinematics();
  std::string out;
  encode_kinematics("S01", k, 42, PartsFilter{}, out);
  const json j = json::parse(out);
  EXPECT_EQ(j["v"], 1);
  EXPECT_EQ(j["type"], "kinematics");
  EXPECT_EQ(j["subject"], "S01");
  EXPECT_EQ(j["frame"], 695);
  EXPECT_EQ(j["time"].get<double>(), 5.791666666666667);
  EXPECT_EQ(j["state"], "tracking");
  EXPECT_EQ(j["progression"], "-X");
  EXPECT_EQ(j["latency_us"], 42);
  ASSERT_EQ(j["joints"].size(), core::kJointCount);
  EXPECT_EQ(j["joints"]["LEJC"], json::parse("[102,-2.5,0.1]"));
  ASSERT_EQ(j["segments"].size(), core::kSegmentCount);
  EXPECT_TRUE(j["segments"].contains("Pelvis"));
  EXPECT_EQ(j["segments"]["Thorax"]["origin"][1].get<double>(), 1.0 / 3.0);
  ASSERT_EQ(j["angles"].size(), core::kAngleCount);
  EXPECT_EQ(j["angles"]["RWristAngles"], json::parse("[13.125,-90,179.99]"));
  EXPECT_EQ(out.find('\n'), std::string::npos);
}

TEST(EncodeKinematics, AxesRowsAreTheColumnsOfRLabSegment) {
  const auto k = full_kinematics();
  std::string out;
  encode_kinematics("S01", k, std::nullopt, PartsFilter{}, out);
  const json axes = json::parse(out)["segments"]["LHumerus"]["axes"];
  EXPECT_EQ(axes[0], json::parse("[0,1,0]"));   // segment X in lab
  EXPECT_EQ(axes[1], json::parse("[-1,0,0]"));  // segment Y in lab
  EXPECT_EQ(axes[2], json::parse("[0,0,1]"));   // segment Z in lab
}

TEST(EncodeKinematics, InvalidOutputsAreNullAndLatencyAbsentOffline) {
  auto k = full_kinematics();
  k.joint_valid.reset(static_cast<std::size_t>(core::Joint::RWJC));
  k.segment_valid.reset(static_cast<std::size_t>(core::Segment::Pelvis));
  k.angle_valid.reset(static_cast<std::size_t>(core::Angle::LHead));
  k.progression.reset();
  k.time.reset();
  k.state = core::State::Uncalibrated;
  std::string out;
  encode_kinematics("S01", k, std::nullopt, PartsFilter{}, out);
  const json j = json::parse(out);
  EXPECT_FALSE(j.contains("latency_us"));
  EXPECT_TRUE(j["time"].is_null());
  EXPECT_TRUE(j["progression"].is_null());
  EXPECT_EQ(j["state"], "uncalibrated");
  EXPECT_TRUE(j["joints"]["RWJC"].is_null());
  EXPECT_TRUE(j["segments"]["Pelvis"].is_null());
  EXPECT_TRUE(j["angles"]["LHeadAngles"].is_null());
  EXPECT_FALSE(j["angles"]["RHeadAngles"].is_null());
}

TEST(EncodeKinematics, PartsFilterDropsPartsAndKeepsNamedOutputsOnly) {
  const auto k = full_kinematics();
  PartsFilter parts;
  parts.segments = false;
  std::string out;
  encode_kinematics("S01", k, std::nullopt, parts, out);
  json j = json::parse(out);
  EXPECT_FALSE(j.contains("segments"));
  EXPECT_TRUE(j.contains("joints"));

  PartsFilter named;
  named.named_only = true;
  named.angle_only.set(static_cast<std::size_t>(core::Angle::LElbow));
  named.joint_only.set(static_cast<std::size_t>(core::Joint::REJC));
  out.clear();
  encode_kinematics("S01", k, std::nullopt, named, out);
  j = json::parse(out);
  EXPECT_FALSE(j.contains("segments"));
  ASSERT_EQ(j["angles"].size(), 1u);
  EXPECT_TRUE(j["angles"].contains("LElbowAngles"));
  ASSERT_EQ(j["joints"].size(), 1u);
  EXPECT_TRUE(j["joints"].contains("REJC"));
}

TEST(EncodeKinematics, AppendsToTheCallersBuffer) {
  std::string out = "prefix";
  encode_kinematics("S01", full_kinematics(), std::nullopt, PartsFilter{}, out);
  EXPECT_EQ(out.rfind("prefix{", 0), 0u);
}

TEST(EncodeKinematics, NumbersReadBackAsTheSameDoubles) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-3000.0, 3000.0);
  auto k = full_kinematics();
  for (auto& v : k.joints) v = core::Vec3(u(rng), u(rng), u(rng));
  for (auto& a : k.angles_deg) a = core::Vec3(u(rng), u(rng), u(rng));
  std::string out;
  encode_kinematics("S01", k, std::nullopt, PartsFilter{}, out);
  const json j = json::parse(out);
  for (std::size_t i = 0; i < core::kJointCount; ++i) {
    const auto& arr = j["joints"][std::string(core::name(static_cast<core::Joint>(i)))];
    for (int c = 0; c < 3; ++c) EXPECT_EQ(arr[c].get<double>(), k.joints[i][c]);
  }
  for (std::size_t i = 0; i < core::kAngleCount; ++i) {
    const auto& arr = j["angles"][std::string(core::name(static_cast<core::Angle>(i)))];
    for (int c = 0; c < 3; ++c) EXPECT_EQ(arr[c].get<double>(), k.angles_deg[i][c]);
  }
}

// ---------------------------------------------------------------- calibration

core::Calibration sample_calibration() {
  core::Calibration c;
  using M = core::Measure;
  c.config.measurements.set(M::LShoulderOffset, 40);
  c.config.measurements.set(M::RShoulderOffset, 40);
  c.config.measurements.set(M::LElbowWidth, 80);
  c.config.measurements.set(M::RElbowWidth, 80.5);
  c.config.head_offset.mode = core::HeadOffsetPolicy::Mode::Auto;
  c.config.progression = core::ProgressionPolicy::Facing;
  c.head_offset_rad = 0.29062873125076294;
  c.head_offset_applied = true;
  c.facing = core::Axis::PosX;
  c.frames_used = 560;
  return c;
}

TEST(EncodeCalibration, WritesTheInterfacesShape) {
  std::string out;
  encode_calibration("S01", sample_calibration(), core::Axis::NegY, out);
  const json j = json::parse(out);
  EXPECT_EQ(j["type"], "calibration");
  EXPECT_EQ(j["subject"], "S01");
  EXPECT_EQ(j["head_offset_rad"].get<double>(), 0.29062873125076294);
  EXPECT_EQ(j["head_offset_applied"], true);
  EXPECT_EQ(j["progression"], "-Y");
  EXPECT_EQ(j["marker_diameter_mm"], 14);
  EXPECT_EQ(j["measurements"]["RElbowWidth"], 80.5);
  EXPECT_EQ(j["measurements"]["LWristWidth"], 0);
  EXPECT_EQ(j["measurements"].size(), core::kMeasureCount);
  EXPECT_EQ(j["locked"], true);
  EXPECT_EQ(j["head_offset_policy"], "auto");
  EXPECT_EQ(j["progression_policy"], "facing");
  EXPECT_EQ(j["facing"], "+X");
  EXPECT_EQ(j["frames_used"], 560);
}

TEST(EncodeCalibration, ProgressionNullWhileThereIsNone) {
  std::string out;
  encode_calibration("S01", sample_calibration(), std::nullopt, out);
  EXPECT_TRUE(json::parse(out)["progression"].is_null());
}

TEST(EncodeCalibration, NoCalibrationHasNullHeadOffset) {
  core::SubjectConfig cfg;
  cfg.measurements.set(core::Measure::MarkerDiameter, 16);
  std::string out;
  encode_no_calibration("S02", cfg, std::nullopt, out);
  const json j = json::parse(out);
  EXPECT_EQ(j["type"], "calibration");
  EXPECT_EQ(j["locked"], false);
  EXPECT_TRUE(j["head_offset_rad"].is_null());
  EXPECT_EQ(j["head_offset_applied"], false);
  EXPECT_EQ(j["marker_diameter_mm"], 16);
  EXPECT_EQ(j["head_offset_policy"], "off");
  EXPECT_EQ(j["progression_policy"], "auto");
}

TEST(EncodeCalibration, GivenHeadOffsetIsWrittenAsANumber) {
  core::SubjectConfig cfg;
  cfg.head_offset = {core::HeadOffsetPolicy::Mode::Given, -0.125};
  std::string out;
  encode_no_calibration("S02", cfg, core::Axis::PosY, out);
  const json j = json::parse(out);
  EXPECT_EQ(j["head_offset_policy"], -0.125);
  EXPECT_EQ(j["head_offset_rad"], -0.125);
  EXPECT_EQ(j["head_offset_applied"], true);
  EXPECT_EQ(j["progression"], "+Y");
}

TEST(EncodeError, EscapesTheMessage) {
  std::string out;
  encode_error("bad \"x\"\n\x01", out);
  const json j = json::parse(out);
  EXPECT_EQ(j["type"], "error");
  EXPECT_EQ(j["error"], "bad \"x\"\n\x01");
}

TEST(EncodeDropped, WritesCountAndTotal) {
  std::string out;
  encode_dropped(3, 12345678901234ULL, out);
  const json j = json::parse(out);
  EXPECT_EQ(j["type"], "dropped");
  EXPECT_EQ(j["count"], 3);
  EXPECT_EQ(j["total"], 12345678901234ULL);
}

}  // namespace
}  // namespace pigstream::protocol
