#include "pigstream/protocol/messages.hpp"

#include "pigstream/core/nexus.hpp"
#include "pigstream/core/pipeline.hpp"

#include "samples.hpp"

#include <gtest/gtest.h>
#include <Eigen/Geometry>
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

TEST(AppendDouble, NegativeZeroIsWrittenAsZero) {
  std::string s;
  append_double(-0.0, s);
  s.push_back(' ');
  append_double(-1e-300 * 1e-300, s);  // underflows to -0
  EXPECT_EQ(s, "0 0");
}

TEST(ShortestJson, WritesEveryNumberShortestAndKeepsTheRest) {
  EXPECT_EQ(shortest_json(R"({"b":50.0,"a":[-0.0,0.1,1e2,7,-3],"s":"x\"y","t":true,"n":null})"),
            R"({"b":50,"a":[0,0.1,100,7,-3],"s":"x\"y","t":true,"n":null})");
  EXPECT_EQ(shortest_json(json({{"LShoulderOffset", 40.0}}).dump()), R"({"LShoulderOffset":40})");
  EXPECT_EQ(shortest_json("not json"), "not json");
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
  const auto k = testing::full_kinematics();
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
  EXPECT_NE(out.find(R"("Head":{"origin":[0,0.333333,1500],"axes":[[0,1,0],[-1,0,0],[0,0,1]]})"),
            std::string::npos)
      << out;
  ASSERT_EQ(j["angles"].size(), core::kAngleCount);
  EXPECT_EQ(j["angles"]["RWristAngles"], json::parse("[13.125,-90,179.99]"));
  EXPECT_EQ(out.find('\n'), std::string::npos);
}

TEST(EncodeKinematics, AxesRowsAreTheColumnsOfRLabSegment) {
  const auto k = testing::full_kinematics();
  std::string out;
  encode_kinematics("S01", k, std::nullopt, PartsFilter{}, out);
  const json axes = json::parse(out)["segments"]["LHumerus"]["axes"];
  EXPECT_EQ(axes[0], json::parse("[0,1,0]"));   // segment X in lab
  EXPECT_EQ(axes[1], json::parse("[-1,0,0]"));  // segment Y in lab
  EXPECT_EQ(axes[2], json::parse("[0,0,1]"));   // segment Z in lab
}

TEST(EncodeKinematics, InvalidOutputsAreNullAndLatencyAbsentOffline) {
  auto k = testing::full_kinematics();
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
  const auto k = testing::full_kinematics();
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
  encode_kinematics("S01", testing::full_kinematics(), std::nullopt, PartsFilter{}, out);
  EXPECT_EQ(out.rfind("prefix{", 0), 0u);
}

// Reads `text` back and checks every vector against `k`: within the documented tolerance.
void expect_within_fixed_decimals(const std::string& text, const core::Kinematics& k) {
  const json j = json::parse(text);
  const auto near = [](const json& arr, const core::Vec3& v, double tol, const std::string& what) {
    ASSERT_TRUE(arr.is_array()) << what;
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(arr[c].get<double>(), v[c], tol + std::ldexp(std::fabs(v[c]), -52)) << what;
    }
  };
  for (std::size_t i = 0; i < core::kJointCount; ++i) {
    const std::string name(core::name(static_cast<core::Joint>(i)));
    near(j["joints"][name], k.joints[i], kKinematicsTolerance, name);
  }
  for (std::size_t i = 0; i < core::kSegmentCount; ++i) {
    const std::string name(core::name(static_cast<core::Segment>(i)));
    const json& s = j["segments"][name];
    near(s["origin"], k.segments[i].origin, kKinematicsTolerance, name);
    for (int c = 0; c < 3; ++c) {
      near(s["axes"][c], k.segments[i].R_lab_segment.col(c), kKinematicsAxisTolerance, name);
    }
  }
  for (std::size_t i = 0; i < core::kAngleCount; ++i) {
    const std::string name(core::name(static_cast<core::Angle>(i)));
    near(j["angles"][name], k.angles_deg[i], kKinematicsTolerance, name);
  }
}

TEST(EncodeKinematics, NumbersReadBackWithinTheirFixedDecimals) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n = 0; n < 2000; ++n) {
    // Magnitudes from 1e-9 to 1e8: the range of millimetres and degrees, and beyond.
    const double scale = std::pow(10.0, static_cast<double>(n % 18) - 9.0);
    auto k = testing::full_kinematics();
    for (auto& v : k.joints) v = scale * core::Vec3(u(rng), u(rng), u(rng));
    for (auto& a : k.angles_deg) a = scale * core::Vec3(u(rng), u(rng), u(rng));
    for (auto& s : k.segments) {
      s.origin = scale * core::Vec3(u(rng), u(rng), u(rng));
      s.R_lab_segment =
          Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
    }
    std::string out;
    encode_kinematics("S01", k, std::nullopt, PartsFilter{}, out);
    expect_within_fixed_decimals(out, k);
    // Never "-0", never a trailing zero in a fraction, never an exponent in this range.
    EXPECT_EQ(out.find("-0,"), std::string::npos) << out;
    EXPECT_EQ(out.find("-0]"), std::string::npos) << out;
    for (std::size_t i = 1; i + 1 < out.size(); ++i) {
      const bool digit_before = out[i - 1] >= '0' && out[i - 1] <= '9';
      ASSERT_FALSE(digit_before && out[i] == 'e') << out;
      if (out[i] != '.') continue;
      std::size_t end = i + 1;
      while (end < out.size() && out[end] >= '0' && out[end] <= '9') ++end;
      ASSERT_NE(out[end - 1], '0') << out.substr(i - 1, end - i + 1);
    }
    if (HasFailure()) break;
  }
}

// One joint written with three given coordinates: its "[x,y,z]" text.
std::string written(const core::Vec3& v) {
  auto k = testing::full_kinematics();
  k.joints[0] = v;
  std::string out;
  PartsFilter parts;
  parts.segments = parts.angles = false;
  encode_kinematics("S01", k, std::nullopt, parts, out);
  const auto at = out.find(R"("LSJC":)") + 7;
  return out.substr(at, out.find(']', at) + 1 - at);
}

TEST(EncodeKinematics, FixedDecimalsRoundHalfAwayDropTrailingZerosAndNeverWriteMinusZero) {
  EXPECT_EQ(written({12.5, -2.25, 3}), "[12.5,-2.25,3]");
  EXPECT_EQ(written({-0.0, -4e-7, 4e-7}), "[0,0,0]");
  EXPECT_EQ(written({-6e-7, 6e-7, 0.1}), "[-0.000001,0.000001,0.1]");
  EXPECT_EQ(written({1.0 / 3.0, -2.0 / 3.0, 999999.9999996}), "[0.333333,-0.666667,1000000]");
  EXPECT_EQ(written({123456789.25, -1500, 179.99}), "[123456789.25,-1500,179.99]");
  // Beyond the fixed range (10^9): the shortest round-trip form; not finite: null.
  EXPECT_EQ(written({1e15, -2.5e9, std::nan("")}), "[1e+15,-2.5e+09,null]");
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
  EXPECT_TRUE(j["measurements"]["LWristWidth"].is_null());  // absent: null, never 0
  EXPECT_EQ(j["measurements"].size(), core::kMeasureCount);
  EXPECT_EQ(j["locked"], true);
  EXPECT_EQ(j["head_offset_policy"], "auto");
  EXPECT_EQ(j["progression_policy"], "facing");
  EXPECT_EQ(j["facing"], "+X");
  EXPECT_EQ(j["frames_used"], 560);
  EXPECT_EQ(j["units"], json::parse(R"({"length":"mm","angle":"deg","up_axis":"Z"})"));
  ASSERT_TRUE(j["quality"].is_object());
}

TEST(EncodeCalibration, CarriesTheQualityWithStableWarningCodes) {
  core::Calibration c = sample_calibration();
  c.quality.frames_used = 1;
  c.quality.markers[static_cast<std::size_t>(core::Marker::LFHD)].rms_motion_mm = 23.5;
  c.quality.markers[static_cast<std::size_t>(core::Marker::RFIN)].frames_missing = 1;
  c.quality.head_offset_spread_rad = 0.01;
  c.quality.warnings.push_back({core::CalibrationWarningCode::FewFrames, "only 1 static frame"});
  c.quality.warnings.push_back({core::CalibrationWarningCode::MarkerMissing, "RFIN is missing"});
  std::string out;
  encode_calibration("S01", c, core::Axis::PosX, out);
  const json q = json::parse(out)["quality"];
  EXPECT_EQ(q["frames_used"], 1);
  EXPECT_EQ(q["markers"]["LFHD"]["rms_motion_mm"], 23.5);
  EXPECT_EQ(q["markers"]["RFIN"]["frames_missing"], 1);
  EXPECT_TRUE(q["markers"]["RFIN"]["rms_motion_mm"].is_null());  // never seen
  EXPECT_FALSE(q["markers"].contains("LASI"));                   // optional, never seen
  EXPECT_EQ(q["head_offset_spread_rad"], 0.01);
  ASSERT_EQ(q["warnings"].size(), 2u);
  EXPECT_EQ(q["warnings"][0]["code"], "few_frames");
  EXPECT_EQ(q["warnings"][1]["code"], "marker_missing");
  EXPECT_EQ(q["warnings"][1]["message"], "RFIN is missing");
}

TEST(EncodeCalibration, ProgressionNullWhileThereIsNone) {
  std::string out;
  encode_calibration("S01", sample_calibration(), std::nullopt, out);
  EXPECT_TRUE(json::parse(out)["progression"].is_null());
}

TEST(EncodeCalibration, AHeadOffsetThatCouldNotBeComputedIsNull) {
  core::Calibration c = sample_calibration();
  c.head_offset_rad.reset();
  c.head_offset_applied = false;
  std::string out;
  encode_calibration("S01", c, core::Axis::PosX, out);
  const json j = json::parse(out);
  ASSERT_TRUE(j.contains("head_offset_rad"));
  EXPECT_TRUE(j["head_offset_rad"].is_null());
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
  EXPECT_EQ(j["units"]["length"], "mm");
  EXPECT_EQ(j["units"]["angle"], "deg");
  EXPECT_EQ(j["units"]["up_axis"], "Z");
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

namespace pigstream::protocol {
namespace {

// ---------------------------------------------------------------- decode_markers

MarkerMessage decode_ok(std::string_view text) {
  MarkerMessage m;
  auto e = decode_markers(text, m);
  EXPECT_TRUE(e.ok()) << e.message() << " in " << text;
  return m;
}

ErrorKind decode_kind(std::string_view text, std::string* message = nullptr) {
  MarkerMessage m;
  auto e = decode_markers(text, m);
  EXPECT_FALSE(e.ok()) << text;
  if (e.ok()) return ErrorKind::BadJson;
  EXPECT_FALSE(e.message().empty());
  if (message) *message = e.message();
  return error_kind(e);
}

// A random JSON number literal: the shortest forms of doubles and float32s of every
// magnitude (what senders write), fixed decimals, and random digit strings with exponents.
std::string random_literal(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double magnitude = std::pow(10.0, static_cast<double>(rng() % 61) - 30.0);
  char buf[64];
  switch (rng() % 4) {
    case 0:
      return std::string(buf, std::to_chars(buf, buf + 64, u(rng) * magnitude).ptr);
    case 1: {
      const auto f = static_cast<double>(static_cast<float>(u(rng) * 4000.0));
      return std::string(buf, std::to_chars(buf, buf + 64, f).ptr);
    }
    case 2: {
      const int decimals = static_cast<int>(rng() % 12);
      return std::string(
          buf, std::to_chars(buf, buf + 64, u(rng) * 1e4, std::chars_format::fixed, decimals).ptr);
    }
    default: {
      std::string s = (rng() % 2) ? "-" : "";
      const std::size_t whole = rng() % 22, fraction = rng() % 26;
      s += static_cast<char>('1' + rng() % 9);
      for (std::size_t i = 0; i < whole; ++i) s += static_cast<char>('0' + rng() % 10);
      if (rng() % 5 == 0) s = s.substr(0, s[0] == '-' ? 1 : 0) + "0";
      if (fraction) {
        s += '.';
        for (std::size_t i = 0; i < fraction; ++i) {
          s += static_cast<char>('0' + (rng() % 3 == 0 ? 0 : rng() % 10));
        }
      }
      if (rng() % 3 == 0) s += "e" + std::to_string(static_cast<int>(rng() % 61) - 30);
      return s;
    }
  }
}

TEST(DecodeMarkers, CoordinatesAreTheDoublesStdFromCharsReads) {
  std::mt19937_64 rng(11);
  std::size_t compared = 0;
  for (int n = 0; n < 20000; ++n) {
    std::string literal[3];
    double expected[3];
    for (int c = 0; c < 3; ++c) {
      literal[c] = random_literal(rng);
      const auto [p, ec] =
          std::from_chars(literal[c].data(), literal[c].data() + literal[c].size(), expected[c]);
      ASSERT_EQ(p, literal[c].data() + literal[c].size()) << literal[c];
      if (ec == std::errc::result_out_of_range) {  // overflow and underflow: tested elsewhere
        literal[c] = "1";
        expected[c] = 1.0;
      }
    }
    const std::string text = R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":[)" +
                             literal[0] + "," + literal[1] + "," + literal[2] + "]}}";
    const MarkerMessage m = decode_ok(text);
    ASSERT_TRUE(m.frame.has(core::Marker::C7)) << text;
    for (int c = 0; c < 3; ++c) {
      const double got = m.frame.at(core::Marker::C7)[c];
      ASSERT_EQ(std::memcmp(&got, &expected[c], sizeof got), 0)
          << literal[c] << " read as " << got << ", std::from_chars reads " << expected[c];
      ++compared;
    }
  }
  EXPECT_EQ(compared, 60000u);
}

TEST(DecodeMarkers, LongAndShortLiteralsAtTheLimitsOfTheFastPaths) {
  for (const char* literal : {"9007199254740993",
                              "9007199254740993.5",
                              "0.9007199254740993",
                              "1234567890123456789",
                              "12345678901234567890",
                              "1.7976931348623157e308",
                              "4.9e-324",
                              "2.2250738585072014e-308",
                              "-0",
                              "-0.0",
                              "0.000000000000000000000000000001",
                              "123456789012345678.9e-10",
                              "1e22",
                              "1e23",
                              "9999999999999999999e-19",
                              "0.30000000000000004",
                              "1645.4322509765625",
                              "-1454.371826171875",
                              "18446744073709551615",
                              "18446744073709551616e-19"}) {
    double expected = 0;
    std::from_chars(literal, literal + std::strlen(literal), expected);
    const MarkerMessage m =
        decode_ok(std::string(R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":[)") +
                  literal + ",0,0]}}");
    ASSERT_TRUE(m.frame.has(core::Marker::C7)) << literal;
    const double got = m.frame.at(core::Marker::C7).x();
    EXPECT_EQ(std::memcmp(&got, &expected, sizeof got), 0) << literal << " read as " << got;
  }
}

TEST(DecodeMarkers, ReadsTheInterfacesExample) {
  const auto m = decode_ok(
      R"({"type":"markers","subject":"S01","frame":695,"time":5.7917,
          "markers":{"LFHD":[1.5,-2,3e2],"C7":null,"RFIN":[0.1,0.2,0.3]}})");
  EXPECT_EQ(m.subject, "S01");
  EXPECT_EQ(m.frame.frame, 695);
  ASSERT_TRUE(m.frame.time.has_value());
  EXPECT_EQ(*m.frame.time, 5.7917);
  EXPECT_TRUE(m.frame.has(core::Marker::LFHD));
  EXPECT_EQ(m.frame.at(core::Marker::LFHD), core::Vec3(1.5, -2, 300));
  EXPECT_EQ(m.frame.at(core::Marker::RFIN), core::Vec3(0.1, 0.2, 0.3));
  EXPECT_FALSE(m.frame.has(core::Marker::C7));
  EXPECT_FALSE(m.frame.has(core::Marker::RBAK));  // absent
  EXPECT_EQ(m.frame.present.count(), 2u);
  EXPECT_EQ(m.unknown_labels, 0u);
}

TEST(DecodeMarkers, VersionOneAndFieldOrderAndUnknownFieldsAreAccepted) {
  const auto m = decode_ok(
      R"( {"markers":{"C7":[1,2,3]},"extra":{"a":[1,{"b":null}],"c":"\u00e9"},"frame":1,
           "subject":"a.b-c_9","v":1,"type":"markers"} )"
      "\r\n");
  EXPECT_EQ(m.subject, "a.b-c_9");
  EXPECT_TRUE(m.frame.has(core::Marker::C7));
  EXPECT_FALSE(m.frame.time.has_value());
}

TEST(DecodeMarkers, SubjectPrefixesAreStrippedAndUnknownLabelsCounted) {
  const auto m = decode_ok(
      R"({"type":"markers","subject":"S01","frame":2,
          "markers":{"S01:LFHD":[1,2,3],"Other:RBHD":[4,5,6],"LUPA":[7,8,9],"*12":null,"lfhdx":[1,1,1]}})");
  EXPECT_TRUE(m.frame.has(core::Marker::LFHD));
  EXPECT_TRUE(m.frame.has(core::Marker::RBHD));
  EXPECT_EQ(m.frame.at(core::Marker::LFHD), core::Vec3(1, 2, 3));
  EXPECT_EQ(m.unknown_labels, 3u);
}

TEST(DecodeMarkers, LabelsMatchIgnoringCaseAsFromAC3d) {
  const auto m = decode_ok(
      R"({"type":"markers","subject":"S01","frame":2,"markers":{"S01:lfhd":[1,2,3],"c7":[4,5,6]}})");
  EXPECT_EQ(m.frame.at(core::Marker::LFHD), core::Vec3(1, 2, 3));
  EXPECT_EQ(m.frame.at(core::Marker::C7), core::Vec3(4, 5, 6));
  EXPECT_EQ(m.unknown_labels, 0u);
}

TEST(DecodeMarkers, NonFiniteMarkersAreOccluded) {
  const auto m = decode_ok(
      R"({"type":"markers","subject":"S01","frame":3,
          "markers":{"LFHD":[1e999,2,3],"RFHD":[1,-1e999,3],"LBHD":[NaN,1,2],
                     "RBHD":[Infinity,1,2],"C7":[-Infinity,0,0],"T10":[1e-999,2,3]}})");
  for (auto mk : {core::Marker::LFHD, core::Marker::RFHD, core::Marker::LBHD, core::Marker::RBHD,
                  core::Marker::C7}) {
    EXPECT_FALSE(m.frame.has(mk)) << core::name(mk);
  }
  ASSERT_TRUE(m.frame.has(core::Marker::T10));  // underflow reads as 0
  EXPECT_EQ(m.frame.at(core::Marker::T10), core::Vec3(0, 2, 3));
}

TEST(DecodeMarkers, ReusesTheMessageAndClearsThePreviousFrame) {
  MarkerMessage m;
  ASSERT_TRUE(
      decode_markers(
          R"({"type":"markers","subject":"S01","frame":1,"time":1,"markers":{"LFHD":[1,2,3],"X":1}})",
          m)
          .ok());
  EXPECT_EQ(m.unknown_labels, 1u);
  ASSERT_TRUE(
      decode_markers(R"({"type":"markers","subject":"S2","frame":2,"markers":{"C7":[1,2,3]}})", m)
          .ok());
  EXPECT_EQ(m.subject, "S2");
  EXPECT_FALSE(m.frame.has(core::Marker::LFHD));
  EXPECT_TRUE(m.frame.has(core::Marker::C7));
  EXPECT_FALSE(m.frame.time.has_value());
  EXPECT_EQ(m.unknown_labels, 0u);
}

TEST(DecodeMarkers, FrameMayBeAnIntegralNumberButNotAFraction) {
  EXPECT_EQ(decode_ok(R"({"type":"markers","subject":"S","frame":7.0,"markers":{}})").frame.frame,
            7);
  EXPECT_EQ(decode_ok(R"({"type":"markers","subject":"S","frame":1e3,"markers":{}})").frame.frame,
            1000);
  EXPECT_EQ(decode_kind(R"({"type":"markers","subject":"S","frame":7.5,"markers":{}})"),
            ErrorKind::BadFrame);
  EXPECT_EQ(decode_kind(R"({"type":"markers","subject":"S","frame":"7","markers":{}})"),
            ErrorKind::BadFrame);
  EXPECT_EQ(
      decode_kind(R"({"type":"markers","subject":"S","frame":99999999999999999999,"markers":{}})"),
      ErrorKind::BadFrame);
  EXPECT_EQ(
      decode_kind(R"({"type":"markers","subject":"S","frame":9007199254740992,"markers":{}})"),
      ErrorKind::BadFrame);
  EXPECT_EQ(decode_kind(R"({"type":"markers","subject":"S","markers":{}})"), ErrorKind::BadFrame);
}

TEST(DecodeMarkers, RejectsOversizeMessages) {
  std::string big = R"({"type":"markers","subject":"S","frame":1,"markers":{},"pad":")";
  big.append(kMaxMessageBytes, 'x');
  big.append("\"}");
  EXPECT_EQ(decode_kind(big), ErrorKind::TooLarge);
}

TEST(DecodeMarkers, RejectsBadAndTruncatedJson) {
  const std::string good =
      R"({"type":"markers","subject":"S01","frame":695,"markers":{"LFHD":[1,2,3],"C7":null}})";
  for (std::size_t cut = 0; cut < good.size(); ++cut) {
    std::string message;
    EXPECT_EQ(decode_kind(good.substr(0, cut), &message), ErrorKind::BadJson) << cut;
    if (cut > 0) {
      EXPECT_NE(message.find("truncated"), std::string::npos) << message;
    }
  }
  for (const char* bad :
       {"garbage", "[1,2,3]", "{\"type\":\"markers\",}", "{'type':'markers'}",
        R"({"type":"markers","subject":"S","frame":1,"markers":{}} trailing)",
        R"({"type":"markers","subject":"S","frame":01,"markers":{}})",
        R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":[1,2,3,]}})",
        R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":[nan,2,3]}})",
        "{\"type\":\"mark\x01ers\"}"}) {
    EXPECT_EQ(decode_kind(bad), ErrorKind::BadJson) << bad;
  }
}

TEST(DecodeMarkers, UnknownVersionNamesTheSupportedOne) {
  std::string message;
  EXPECT_EQ(
      decode_kind(R"({"v":2,"type":"markers","subject":"S","frame":1,"markers":{}})", &message),
      ErrorKind::BadVersion);
  EXPECT_NE(message.find("supported: 1"), std::string::npos) << message;
  EXPECT_EQ(decode_kind(R"({"v":"1","type":"markers","subject":"S","frame":1,"markers":{}})"),
            ErrorKind::BadVersion);
  // A version error wins over the other field errors of that message.
  EXPECT_EQ(decode_kind(R"({"type":"kinematics2","v":3,"frame":"x"})"), ErrorKind::BadVersion);
}

TEST(DecodeMarkers, RejectsWrongTypes) {
  for (const char* bad : {
           R"({"subject":"S","frame":1,"markers":{}})",
           R"({"type":"subscribe","subject":"S","frame":1,"markers":{}})",
           R"({"type":7,"subject":"S","frame":1,"markers":{}})",
           R"({"type":"markers","subject":"S","frame":1})",
           R"({"type":"markers","subject":"S","frame":1,"markers":[]})",
           R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":[1,2]}})",
           R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":[1,2,3,4]}})",
           R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":["1",2,3]}})",
           R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":{"x":1}}})",
           R"({"type":"markers","subject":"S","frame":1,"markers":{"C7":5}})",
           R"({"type":"markers","subject":"S","frame":1,"time":"now","markers":{}})",
       }) {
    EXPECT_EQ(decode_kind(bad), ErrorKind::BadType) << bad;
  }
}

TEST(DecodeMarkers, RejectsBadSubjectNames) {
  for (
      const char* bad : {
          R"({"type":"markers","frame":1,"markers":{}})",
          R"({"type":"markers","subject":"","frame":1,"markers":{}})",
          R"({"type":"markers","subject":"a b","frame":1,"markers":{}})",
          R"({"type":"markers","subject":"S/01","frame":1,"markers":{}})",
          R"({"type":"markers","subject":"S\n","frame":1,"markers":{}})",
          R"({"type":"markers","subject":5,"frame":1,"markers":{}})",
          R"({"type":"markers","subject":"xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx","frame":1,"markers":{}})",
      }) {
    EXPECT_EQ(decode_kind(bad), ErrorKind::BadSubject) << bad;
  }
  EXPECT_EQ(decode_ok(R"({"type":"markers","subject":"S\u0030","frame":1,"markers":{}})").subject,
            "S0");
}

TEST(DecodeMarkers, RandomBytesAndMutationsNeverThrowOrCrash) {
  std::mt19937 rng(99);
  const std::string good =
      R"({"v":1,"type":"markers","subject":"S01","frame":695,"time":5.79,"markers":{"LFHD":[1.5,-2,3e2],"C7":null,"S:RFIN":[0.1,0.2,0.3],"X":[1,[2,{}]]}})";
  MarkerMessage m;
  int ok = 0;
  for (int i = 0; i < 20000; ++i) {
    std::string s = good;
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int k = 0; k < edits; ++k) {
      const std::size_t at = rng() % s.size();
      switch (rng() % 3) {
        case 0:
          s[at] = static_cast<char>(rng());
          break;
        case 1:
          s.erase(at, 1 + rng() % 8);
          break;
        default: {
          const char c = "{}[]\",:0-e.n\\"[rng() % 13];
          s = s.substr(0, at) + std::string(1, c) + s.substr(at);
          break;
        }
      }
      if (s.empty()) s.push_back('{');
    }
    auto e = decode_markers(s, m);
    if (e.ok()) {
      ++ok;
      // Whatever was accepted must also be valid JSON to a strict parser (NaN aside).
      if (s.find("NaN") == std::string::npos && s.find("Infinity") == std::string::npos) {
        EXPECT_FALSE(json::parse(s, nullptr, false).is_discarded()) << s;
      }
    } else {
      EXPECT_FALSE(e.message().empty());
    }
  }
  EXPECT_GT(ok, 0);
}

// ---------------------------------------------------------------- encode_markers round trip

TEST(EncodeMarkers, RoundTripsRandomFramesExactly) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-5000.0, 5000.0);
  MarkerMessage back;
  std::string text;
  for (int i = 0; i < 500; ++i) {
    core::MarkerFrame f;
    f.frame = static_cast<std::int64_t>(rng() % 1000000);
    if (rng() % 2) f.time = u(rng);
    for (std::size_t k = 0; k < core::kMarkerCount; ++k) {
      if (rng() % 4 == 0) continue;
      double c[3];
      for (double& v : c) {
        v = u(rng);
        if (rng() % 3 == 0) v = static_cast<double>(static_cast<float>(v));  // C3D float32
      }
      f.set(static_cast<core::Marker>(k), core::Vec3(c[0], c[1], c[2]));
    }
    text.clear();
    encode_markers("Sub_1", f, text);
    ASSERT_TRUE(decode_markers(text, back).ok()) << text;
    EXPECT_EQ(back.subject, "Sub_1");
    EXPECT_EQ(back.frame.frame, f.frame);
    EXPECT_EQ(back.frame.time, f.time);
    EXPECT_EQ(back.frame.present, f.present);
    for (std::size_t k = 0; k < core::kMarkerCount; ++k) {
      if (f.present.test(k)) {
        EXPECT_EQ(back.frame.p_lab[k], f.p_lab[k]);
      }
    }
    EXPECT_FALSE(json::parse(text, nullptr, false).is_discarded());
  }
}

TEST(EncodeMarkers, NonFiniteMarkerIsWrittenAsNull) {
  core::MarkerFrame f;
  f.set(core::Marker::C7, core::Vec3(1, std::nan(""), 3));
  std::string text;
  encode_markers("S", f, text);
  EXPECT_TRUE(json::parse(text)["markers"]["C7"].is_null());
}

TEST(EncodeKinematics, NexusBonesAreOffByDefault) {
  std::string out;
  encode_kinematics("S01", testing::full_kinematics(), std::nullopt, PartsFilter{}, out);
  EXPECT_FALSE(json::parse(out).contains("nexus_bones"));
}

TEST(EncodeKinematics, NexusBonesWriteTheFourPointsOfEveryUpperBodyBone) {
  auto k = testing::full_kinematics();
  k.segment_valid.reset(static_cast<std::size_t>(core::Segment::RHand));
  PartsFilter parts;
  parts.joints = parts.segments = parts.angles = false;
  parts.nexus_bones = true;
  std::string out;
  encode_kinematics("S01", k, std::nullopt, parts, out);
  const json j = json::parse(out);
  EXPECT_FALSE(j.contains("joints") || j.contains("segments") || j.contains("angles"));
  const json& b = j["nexus_bones"];
  ASSERT_EQ(b.size(), 40u);  // 10 bones x O A L P; no pelvis bone
  EXPECT_FALSE(b.contains("PELO"));
  core::nexus::Bones bones;
  core::nexus::bones_from_kinematics(k, bones);
  const auto& thorax = bones.at(core::Segment::Thorax);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(b["TRXO"][c].get<double>(), thorax.p_lab_O[c], kKinematicsTolerance);
  }
  EXPECT_NEAR(b["TRXP"][2].get<double>(), thorax.p_lab_P.z(), kKinematicsTolerance);
  for (const char* p : {"RHNO", "RHNA", "RHNL", "RHNP"}) EXPECT_TRUE(b[p].is_null()) << p;
  EXPECT_FALSE(b["LHNO"].is_null());
}

TEST(EncodeKinematics, NamedSegmentsLimitTheNexusBonesToTheirs) {
  PartsFilter parts;
  parts.nexus_bones = true;
  parts.named_only = true;
  parts.segment_only.set(static_cast<std::size_t>(core::Segment::Head));
  std::string out;
  encode_kinematics("S01", testing::full_kinematics(), std::nullopt, parts, out);
  const json j = json::parse(out);
  EXPECT_EQ(j["nexus_bones"].size(), 4u);
  EXPECT_TRUE(j["nexus_bones"].contains("HEDO"));
}

TEST(DecodeSubscribe, NexusBonesIsAPartOfItsOwnNotInKinematics) {
  SubscribeRequest r;
  ASSERT_TRUE(decode_subscribe(R"({"type":"subscribe","parts":["kinematics"]})", r).ok());
  EXPECT_FALSE(r.parts.nexus_bones);
  ASSERT_TRUE(decode_subscribe(R"({"type":"subscribe","parts":["nexus_bones"]})", r).ok());
  EXPECT_TRUE(r.parts.nexus_bones);
  EXPECT_TRUE(r.kinematics);
  EXPECT_FALSE(r.parts.joints || r.parts.segments || r.parts.angles);
  std::string out;
  encode_subscribed(r, out);
  EXPECT_EQ(json::parse(out)["parts"], json::parse(R"(["nexus_bones"])"));
}

// ---------------------------------------------------------------- subscribe

TEST(DecodeSubscribe, DefaultsToEverythingButMarkers) {
  SubscribeRequest r;
  ASSERT_TRUE(decode_subscribe(R"({"type":"subscribe"})", r).ok());
  EXPECT_TRUE(r.subjects.empty());
  EXPECT_TRUE(r.kinematics);
  EXPECT_TRUE(r.calibrations);
  EXPECT_FALSE(r.markers);
  EXPECT_TRUE(r.parts.joints && r.parts.segments && r.parts.angles);
  EXPECT_FALSE(r.parts.named_only);
  EXPECT_EQ(r.max_rate_hz, 0.0);
}

TEST(DecodeSubscribe, ReadsTheInterfacesExample) {
  SubscribeRequest r;
  ASSERT_TRUE(decode_subscribe(
                  R"({"type":"subscribe","subjects":["S01"],"parts":["joints","angles","markers"],
          "outputs":["LElbowAngles"],"max_rate_hz":60})",
                  r)
                  .ok());
  EXPECT_EQ(r.subjects, std::vector<std::string>{"S01"});
  EXPECT_TRUE(r.parts.joints);
  EXPECT_FALSE(r.parts.segments);
  EXPECT_TRUE(r.parts.angles);
  EXPECT_TRUE(r.markers);
  EXPECT_TRUE(r.kinematics);
  EXPECT_TRUE(r.parts.named_only);
  EXPECT_TRUE(r.parts.angle_only.test(static_cast<std::size_t>(core::Angle::LElbow)));
  EXPECT_EQ(r.parts.angle_only.count(), 1u);
  EXPECT_EQ(r.max_rate_hz, 60.0);

  std::string out;
  encode_subscribed(r, out);
  const json j = json::parse(out);
  EXPECT_EQ(j["type"], "subscribed");
  EXPECT_EQ(j["subjects"], json::parse(R"(["S01"])"));
  EXPECT_EQ(j["parts"], json::parse(R"(["joints","angles","markers"])"));
  EXPECT_EQ(j["outputs"], json::parse(R"(["LElbowAngles"])"));
  EXPECT_EQ(j["max_rate_hz"], 60);
  EXPECT_EQ(j["calibrations"], true);
}

TEST(DecodeSubscribe, MarkersOnlyMeansNoKinematics) {
  SubscribeRequest r;
  ASSERT_TRUE(
      decode_subscribe(R"({"type":"subscribe","parts":["markers"],"calibrations":false})", r).ok());
  EXPECT_FALSE(r.kinematics);
  EXPECT_TRUE(r.markers);
  EXPECT_FALSE(r.calibrations);
}

TEST(DecodeSubscribe, RejectsBadRequestsClearly) {
  struct Case {
    const char* text;
    ErrorKind kind;
  };
  for (const Case& c : {
           Case{"not json", ErrorKind::BadJson},
           Case{"[1]", ErrorKind::BadJson},
           Case{R"({"parts":["joints"]})", ErrorKind::BadType},
           Case{R"({"type":"markers"})", ErrorKind::BadType},
           Case{R"({"v":9,"type":"subscribe"})", ErrorKind::BadVersion},
           Case{R"({"type":"subscribe","subjects":"S01"})", ErrorKind::BadType},
           Case{R"({"type":"subscribe","subjects":["bad name"]})", ErrorKind::BadSubject},
           Case{R"({"type":"subscribe","parts":["legs"]})", ErrorKind::BadType},
           Case{R"({"type":"subscribe","outputs":["LKneeAngles"]})", ErrorKind::BadType},
           Case{R"({"type":"subscribe","max_rate_hz":-1})", ErrorKind::BadType},
           Case{R"({"type":"subscribe","max_rate_hz":"60"})", ErrorKind::BadType},
       }) {
    SubscribeRequest r;
    auto e = decode_subscribe(c.text, r);
    ASSERT_FALSE(e.ok()) << c.text;
    EXPECT_EQ(error_kind(e), c.kind) << c.text << ": " << e.message();
    EXPECT_FALSE(e.message().empty());
  }
}

// ---------------------------------------------------------------- calibration state

TEST(CalibrationState, RoundTripsRandomCalibrationsExactly) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 200.0);
  for (int i = 0; i < 300; ++i) {
    core::Calibration c;
    for (auto& v : c.config.measurements.mm) {
      const auto pick = rng() % 6;
      v = pick == 0 ? std::optional<double>() : pick == 1 ? 0.0 : u(rng);  // absent, 0, value
    }
    if (rng() % 2) c.config.limits.min_frames = static_cast<std::int64_t>(rng() % 100 + 1);
    if (rng() % 2) c.config.limits.max_arm_motion_mm = u(rng);
    c.quality.frames_used = static_cast<std::int64_t>(rng() % 1000);
    for (auto& mq : c.quality.markers) {
      mq.frames_missing = static_cast<std::int64_t>(rng() % 10);
      if (rng() % 8) mq.rms_motion_mm = u(rng) / 7.0;
    }
    // Optional markers (RBAK, pelvis) never seen are left out of the file and read back
    // as missing in every frame.
    for (auto m : {core::Marker::RBAK, core::Marker::LASI, core::Marker::RASI, core::Marker::SACR,
                   core::Marker::LPSI, core::Marker::RPSI}) {
      auto& mq = c.quality.markers[static_cast<std::size_t>(m)];
      if (!mq.rms_motion_mm) mq.frames_missing = c.quality.frames_used;
    }
    if (rng() % 2) c.quality.head_offset_spread_rad = u(rng) / 1000.0;
    if (rng() % 2) {
      c.quality.warnings.push_back({core::CalibrationWarningCode::HeadMotion, "head \"moved\""});
      c.quality.warnings.push_back({core::CalibrationWarningCode::MarkerMissing, "RFIN ..."});
    }
    c.config.head_offset.mode = static_cast<core::HeadOffsetPolicy::Mode>(rng() % 3);
    if (c.config.head_offset.mode == core::HeadOffsetPolicy::Mode::Given) {
      c.config.head_offset.given_rad = u(rng) / 100.0 - 1.0;
    }
    c.config.progression = static_cast<core::ProgressionPolicy>(rng() % 7);
    c.head_offset_rad = u(rng) / 300.0 - 0.3;
    if (rng() % 5 == 0) c.head_offset_rad.reset();  // not computed (no head frame): null
    c.head_offset_applied = rng() % 2;
    if (rng() % 4) c.facing = static_cast<core::Axis>(rng() % 4);
    c.frames_used = static_cast<std::int64_t>(rng() % 120000);
    for (auto& shape : c.cluster_shapes) {
      if (rng() % 3 == 0) continue;  // a cluster never complete in the static: null
      // Corners of a box about a random centre (no three on a line), awkward decimals.
      const core::Vec3 centre(u(rng) * 3.0 - 150, u(rng) * 7.1, u(rng) * 13.3 + 1e-3);
      shape = core::ClusterShape{centre, centre + core::Vec3(u(rng) / 3 + 20, 0.1, 0),
                                 centre + core::Vec3(0, u(rng) / 7 + 20, 0.2),
                                 centre + core::Vec3(0.3, 0, u(rng) / 9 + 20)};
    }

    const std::string text = encode_calibration_state("S-01", c);
    std::string subject;
    auto back = decode_calibration_state(text, &subject);
    ASSERT_TRUE(back.ok()) << back.status().message() << " in " << text;
    EXPECT_EQ(subject, "S-01");
    EXPECT_EQ(back->config.measurements.mm, c.config.measurements.mm);
    EXPECT_EQ(back->config.head_offset.mode, c.config.head_offset.mode);
    EXPECT_EQ(back->config.head_offset.given_rad, c.config.head_offset.given_rad);
    EXPECT_EQ(back->config.progression, c.config.progression);
    EXPECT_EQ(back->head_offset_rad, c.head_offset_rad);
    EXPECT_EQ(back->head_offset_applied, c.head_offset_applied);
    EXPECT_EQ(back->facing, c.facing);
    EXPECT_EQ(back->frames_used, c.frames_used);
    EXPECT_EQ(back->config.limits, c.config.limits);
    EXPECT_EQ(back->quality, c.quality);
    for (std::size_t k = 0; k < core::kRigidClusters; ++k) {
      ASSERT_EQ(back->cluster_shapes[k].has_value(), c.cluster_shapes[k].has_value());
      if (c.cluster_shapes[k]) {
        EXPECT_TRUE(*back->cluster_shapes[k] == *c.cluster_shapes[k]) << text;
      }
    }
  }
}

// The gap filler's reference shapes (core/gaps.hpp) in the state file: written with every
// lock, absent from older files (which load without them), refused when damaged or when
// the pipeline would refuse them.
TEST(CalibrationState, ClusterShapesOptionalInOldFilesAndRefusedWhenDamaged) {
  core::Calibration c;
  c.cluster_shapes[0] = core::ClusterShape{core::Vec3(100, 50, 1600), core::Vec3(100, -50, 1600),
                                           core::Vec3(-80, 60, 1590), core::Vec3(-80, -60, 1590)};
  const std::string good = encode_calibration_state("S01", c);
  EXPECT_NE(good.find(R"("cluster_shapes":{"head":{"LFHD":[100,50,1600],"RFHD":[100,-50,1600],)"
                      R"("LBHD":[-80,60,1590],"RBHD":[-80,-60,1590]},"thorax":null})"),
            std::string::npos)
      << good;
  ASSERT_TRUE(decode_calibration_state(good).ok());

  // A file written before the shapes were kept.
  std::string old = good;
  const auto at = old.find(",\"cluster_shapes\":");
  ASSERT_NE(at, std::string::npos);
  old.erase(at, old.find("\"thorax\":null}", at) + std::string("\"thorax\":null}").size() - at);
  ASSERT_EQ(old.find("cluster_shapes"), std::string::npos) << old;
  auto back = decode_calibration_state(old);
  ASSERT_TRUE(back.ok()) << back.status().message() << " in " << old;
  EXPECT_FALSE(back->cluster_shapes[0] || back->cluster_shapes[1]);
  EXPECT_TRUE(core::Pipeline().import_calibration(*back).ok());

  auto replace = [&](const std::string& from, const std::string& to) {
    std::string s = good;
    s.replace(s.find(from), from.size(), to);
    return decode_calibration_state(s);
  };
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"\"thorax\":null", "\"trunk\":null"},                     // unknown cluster
           {",\"thorax\":null", ""},                                  // missing cluster
           {",\"thorax\":null", ",\"thorax\":null,\"arm\":null"},     // extra key
           {"\"LFHD\":[100,50,1600]", "\"LFHD\":[100,50]"},           // not [x,y,z]
           {"\"LFHD\":[100,50,1600]", "\"C7\":[100,50,1600]"},        // another cluster's marker
           {"\"LFHD\":[100,50,1600]", "\"LFHD\":[100,\"50\",1600]"},  // not a number
           {"\"LFHD\":[100,50,1600]", "\"LFHD\":[100,50,1e400]"},     // not finite
           {"\"LFHD\":[100,50,1600]", "\"LFHD\":[100,50,2e6]"},       // beyond 1e6 mm
           {"\"LFHD\":[100,50,1600]", "\"LFHD\":[100,-50,1600]"},     // two markers at one point
           {"\"thorax\":null", "\"thorax\":[1,2]"},                   // not an object
       }) {
    auto r = replace(from, to);
    EXPECT_FALSE(r.ok()) << from << " -> " << to;
    if (!r.ok()) {
      EXPECT_EQ(r.status().code(), core::StatusCode::Corruption) << to;
    }
  }
}

TEST(CalibrationState, StateFilesWithoutQualityOrLimitsStillLoad) {
  core::Calibration c;
  c.frames_used = 12;
  std::string text = encode_calibration_state("S01", c);
  const auto cut = text.find(",\"limits\":");
  ASSERT_NE(cut, std::string::npos);
  text = text.substr(0, cut) + "}";
  auto back = decode_calibration_state(text);
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_FALSE(back->config.limits.any());
  EXPECT_EQ(back->quality.frames_used, 12);
  EXPECT_TRUE(back->quality.warnings.empty());
}

TEST(CalibrationState, KeepsTheInputConventionWhenGivenAndNoneOtherwise) {
  core::Calibration c;
  for (const auto& in : {core::InputConvention{core::UpAxis::Y, core::Units::Metres},
                         core::InputConvention{core::UpAxis::Z, core::Units::Millimetres}}) {
    std::optional<core::InputConvention> back_in;
    auto back =
        decode_calibration_state(encode_calibration_state("S01", c, &in), nullptr, &back_in);
    ASSERT_TRUE(back.ok()) << back.status().message();
    ASSERT_TRUE(back_in.has_value());
    EXPECT_EQ(back_in->up, in.up);
    EXPECT_EQ(back_in->units, in.units);
  }
  std::optional<core::InputConvention> none = core::InputConvention{};
  ASSERT_TRUE(decode_calibration_state(encode_calibration_state("S01", c), nullptr, &none).ok());
  EXPECT_FALSE(none.has_value());
  auto bad = decode_calibration_state(
      R"({"v":1,"type":"calibration_state","subject":"S01","measurements":{},"head_offset_policy":"off",)"
      R"("progression_policy":"auto","head_offset_rad":0,"head_offset_applied":false,"facing":null,)"
      R"("frames_used":1,"input":{"up_axis":"X","units":"mm"}})");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), core::StatusCode::Corruption);
}

TEST(CalibrationState, RejectsDamagedFiles) {
  core::Calibration c;
  c.facing = core::Axis::PosX;
  const std::string good = encode_calibration_state("S01", c);
  ASSERT_TRUE(decode_calibration_state(good).ok());
  for (std::size_t cut : {std::size_t{0}, good.size() / 2, good.size() - 1}) {
    auto r = decode_calibration_state(good.substr(0, cut));
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("calibration state"), std::string::npos);
  }
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string s = good;
    s.replace(s.find(from), from.size(), to);
    return decode_calibration_state(s);
  };
  EXPECT_FALSE(replace("\"facing\":\"+X\"", "\"facing\":\"up\"").ok());
  EXPECT_FALSE(replace("\"frames_used\":0", "\"frames_used\":0.5").ok());
  EXPECT_FALSE(replace("\"subject\":\"S01\"", "\"subject\":\"S 01\"").ok());
  EXPECT_FALSE(replace("\"LShoulderOffset\"", "\"LKneeWidth\"").ok());
  EXPECT_FALSE(replace("\"progression_policy\":\"auto\"", "\"progression_policy\":\"north\"").ok());
  EXPECT_FALSE(replace("\"type\":\"calibration_state\"", "\"type\":\"calibration\"").ok());
  EXPECT_FALSE(replace("\"v\":1", "\"v\":2").ok());
}

// Found by fuzz_state (docs/fuzzing.md): a state file the decoder accepted and the pipeline
// then refused at restart (head_offset_rad -5.394 with head_offset_applied false).
TEST(CalibrationState, RefusesWhatThePipelineWouldNotImport) {
  const std::string fuzzed =
      R"({"v":1,"type":"calibration_state","subject":"S01","measurements":{"LShoulderOffset":50},)"
      R"("head_offset_policy":"off","progression_policy":"auto","head_offset_rad":-5.39423459441631775,)"
      R"("head_offset_applied":false,"facing":"-X","frames_used":20})";
  auto r = decode_calibration_state(fuzzed);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), core::StatusCode::Corruption);
  EXPECT_NE(r.status().message().find("head offset is not a finite angle in [-pi, pi]"),
            std::string::npos)
      << r.status().message();
  core::Calibration c;
  const std::string good = encode_calibration_state("S01", c);
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string s = good;
    s.replace(s.find(from), from.size(), to);
    return decode_calibration_state(s);
  };
  ASSERT_TRUE(decode_calibration_state(good).ok());
  EXPECT_FALSE(replace("\"frames_used\":0", "\"frames_used\":-1").ok());
  EXPECT_FALSE(replace("\"head_offset_rad\":null", "\"head_offset_rad\":3.2").ok());
  EXPECT_FALSE(replace("\"LShoulderOffset\":null", "\"LShoulderOffset\":-1").ok());
  auto edge = replace("\"head_offset_rad\":null", "\"head_offset_rad\":-3.14");
  ASSERT_TRUE(edge.ok()) << edge.status().message();
  EXPECT_TRUE(core::Pipeline().import_calibration(*edge).ok());
}

// ---------------------------------------------------------------- subject update

TEST(SubjectUpdate, AcceptsBothSpellingsPoliciesAndConventions) {
  auto u = decode_subject_update(
      R"({"LShoulderOffset":50,"RightShoulderOffset":51.5,"LElbowWidth":0,"MarkerDiameter":16,
          "HeadOffsetPolicy":"auto","ProgressionPolicy":"-Y","up_axis":"Y","units":"m"})");
  ASSERT_TRUE(u.ok()) << u.status().message();
  core::SubjectConfig cfg;
  cfg.measurements.set(core::Measure::LElbowWidth, 80);
  cfg.measurements.set(core::Measure::RWristWidth, 60);
  u->apply(cfg);
  EXPECT_EQ(cfg.measurements.get(core::Measure::LShoulderOffset), 50);
  EXPECT_EQ(cfg.measurements.get(core::Measure::RShoulderOffset), 51.5);
  EXPECT_EQ(cfg.measurements.get(core::Measure::LElbowWidth), 0.0);  // a zero is a value
  EXPECT_EQ(cfg.measurements.get(core::Measure::RWristWidth), 60);   // untouched
  EXPECT_EQ(cfg.measurements.marker_diameter(), 16);
  EXPECT_EQ(cfg.head_offset.mode, core::HeadOffsetPolicy::Mode::Auto);
  EXPECT_EQ(cfg.progression, core::ProgressionPolicy::NegY);
  core::InputConvention conv;
  u->apply(conv);
  EXPECT_EQ(conv.up, core::UpAxis::Y);
  EXPECT_EQ(conv.units, core::Units::Metres);
}

TEST(SubjectUpdate, NullClearsAMeasurementAndLimitsReplaceTheSubjects) {
  auto u = decode_subject_update(
      R"({"LElbowWidth":null,"CalibrationLimits":{"min_frames":20,"max_head_motion_mm":15}})");
  ASSERT_TRUE(u.ok()) << u.status().message();
  core::SubjectConfig cfg;
  cfg.measurements.set(core::Measure::LElbowWidth, 80);
  cfg.limits.max_arm_motion_mm = 30;
  u->apply(cfg);
  EXPECT_FALSE(cfg.measurements.has(core::Measure::LElbowWidth));
  EXPECT_EQ(cfg.limits.min_frames, 20);
  EXPECT_EQ(cfg.limits.max_head_motion_mm, 15.0);
  EXPECT_FALSE(cfg.limits.max_arm_motion_mm);  // replaced as a whole
  auto off = decode_subject_update(R"({"CalibrationLimits":null})");
  ASSERT_TRUE(off.ok());
  off->apply(cfg);
  EXPECT_FALSE(cfg.limits.any());
  for (const char* bad :
       {R"({"CalibrationLimits":{"min_frames":0}})", R"({"CalibrationLimits":{"min_frames":2.5}})",
        R"({"CalibrationLimits":{"max_head_motion_mm":-1}})",
        R"({"CalibrationLimits":{"max_leg_motion_mm":1}})", R"({"CalibrationLimits":5})"}) {
    auto r = decode_subject_update(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.status().message().find("CalibrationLimits"), std::string::npos)
        << r.status().message();
  }
}

TEST(SubjectUpdate, HeadOffsetPolicyMayBeANumberOrNumericText) {
  for (const char* body : {R"({"HeadOffsetPolicy":0.2906})", R"({"HeadOffsetPolicy":"0.2906"})"}) {
    auto u = decode_subject_update(body);
    ASSERT_TRUE(u.ok()) << u.status().message();
    ASSERT_TRUE(u->head_offset.has_value());
    EXPECT_EQ(u->head_offset->mode, core::HeadOffsetPolicy::Mode::Given);
    EXPECT_EQ(u->head_offset->given_rad, 0.2906);
  }
}

TEST(SubjectUpdate, EncodedUpdatesDecodeToTheSameUpdate) {
  SubjectUpdate u;
  u.measurements[static_cast<std::size_t>(core::Measure::LShoulderOffset)] = 50.5;
  u.measurements[static_cast<std::size_t>(core::Measure::MarkerDiameter)] = 16;
  u.head_offset = core::HeadOffsetPolicy{core::HeadOffsetPolicy::Mode::Given, 0.25};
  u.progression = core::ProgressionPolicy::NegY;
  u.up_axis = core::UpAxis::Y;
  u.units = core::Units::Metres;
  std::string body;
  encode_subject_update(u, body);
  auto back = decode_subject_update(body);
  ASSERT_TRUE(back.ok()) << back.status().message() << ": " << body;
  EXPECT_EQ(back->measurements, u.measurements) << body;
  ASSERT_TRUE(back->head_offset);
  EXPECT_EQ(back->head_offset->mode, core::HeadOffsetPolicy::Mode::Given);
  EXPECT_EQ(back->head_offset->given_rad, 0.25);
  EXPECT_EQ(back->progression, u.progression);
  EXPECT_EQ(back->up_axis, u.up_axis);
  EXPECT_EQ(back->units, u.units);
  std::string empty;
  encode_subject_update(SubjectUpdate{}, empty);
  EXPECT_EQ(empty, "{}");
}

TEST(SubjectUpdate, EmptyBodyChangesNothing) {
  auto u = decode_subject_update("{}");
  ASSERT_TRUE(u.ok());
  core::SubjectConfig cfg;
  cfg.measurements.set(core::Measure::LHandThickness, 30);
  u->apply(cfg);
  EXPECT_EQ(cfg.measurements.get(core::Measure::LHandThickness), 30);
  EXPECT_EQ(cfg.progression, core::ProgressionPolicy::Auto);
}

TEST(SubjectUpdate, RejectsBadBodiesWithTheKeyNamed) {
  struct Case {
    const char* body;
    const char* fragment;
  };
  for (const Case& c : {
           Case{"nope", "not valid JSON"},
           Case{"[50]", "not a JSON object"},
           Case{R"({"LKneeWidth":120})", "unknown key \"LKneeWidth\""},
           Case{R"({"LShoulderOffset":"50"})", "\"LShoulderOffset\" must be a number"},
           Case{R"({"LShoulderOffset":-1})", "\"LShoulderOffset\" must be finite and >= 0"},
           Case{R"({"RightElbowWidth":true})", "\"RightElbowWidth\" must be a number"},
           Case{R"({"HeadOffsetPolicy":"sometimes"})", "\"HeadOffsetPolicy\" must be"},
           // What the calibration loader refuses at restart, the API refuses first.
           Case{R"({"HeadOffsetPolicy":4.0})", "in [-pi, pi]"},
           Case{R"({"HeadOffsetPolicy":-3.2})", "in [-pi, pi]"},
           Case{R"({"HeadOffsetPolicy":1e300})", "in [-pi, pi]"},
           Case{R"({"HeadOffsetPolicy":"4.0"})", "in [-pi, pi]"},
           Case{R"({"ProgressionPolicy":"north"})", "\"ProgressionPolicy\" must be one of"},
           Case{R"({"up_axis":"X"})", "\"up_axis\" must be"},
           Case{R"({"units":"cm"})", "\"units\" must be"},
           Case{R"({"v":2,"LShoulderOffset":50})", "supported: 1"},
       }) {
    auto u = decode_subject_update(c.body);
    ASSERT_FALSE(u.ok()) << c.body;
    EXPECT_NE(u.status().message().find(c.fragment), std::string::npos)
        << c.body << ": " << u.status().message();
  }
}

}  // namespace
}  // namespace pigstream::protocol
