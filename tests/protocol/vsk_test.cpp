#include "pigstream/protocol/vsk.hpp"

#include "refdata.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <random>
#include <sstream>

namespace pigstream::protocol {
namespace {

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

constexpr const char* kSmallVsk = R"(<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<!-- a comment with <Parameter NAME="LeftShoulderOffset" VALUE="999"/> inside -->
<KinematicModel MODEL="PlugInGait" VERSION="2.5">
  <Parameters>
    <StaticParameter NAME="LeftShoulderOffset" PRIOR="50" VALUE="45.5"/>
    <StaticParameter NAME="RightShoulderOffset" VALUE='44' PRIOR="50"/>
    <StaticParameter NAME="LELBy" EXPRESSION="LeftElbowWidth/2" HIDDEN="1"/>
    <StaticParameter NAME="HeadOffset" VALUE="0.290628731250763"/>
    <Parameter NAME="MarkerDiameter" VALUE="16" SD="0"/>
    <Parameter NAME="Note&amp;Stuff" VALUE="1e3"/>
    <Parameter NAME="Text" VALUE="abc"/>
  </Parameters>
</KinematicModel>
)";

TEST(VskReader, ReadsStaticAndPlainParametersWithBothQuoteStyles) {
  auto v = parse_vsk(kSmallVsk);
  ASSERT_TRUE(v.ok()) << v.status().message();
  EXPECT_EQ(v->measurements.get(core::Measure::LShoulderOffset), 45.5);
  EXPECT_EQ(v->measurements.get(core::Measure::RShoulderOffset), 44.0);
  EXPECT_EQ(v->measurements.marker_diameter(), 16.0);
  ASSERT_TRUE(v->head_offset_rad.has_value());
  EXPECT_EQ(*v->head_offset_rad, 0.290628731250763);
  EXPECT_EQ(v->parameters.at("Note&Stuff"), 1000.0);
}

TEST(VskReader, CommentsAndParametersWithoutNumericValueAreIgnored) {
  auto v = parse_vsk(kSmallVsk);
  ASSERT_TRUE(v.ok()) << v.status().message();
  EXPECT_EQ(v->parameters.count("LELBy"), 0u);
  EXPECT_EQ(v->parameters.count("Text"), 0u);
  EXPECT_NE(v->measurements.get(core::Measure::LShoulderOffset), 999.0);
  EXPECT_EQ(v->measurements.first_missing(), core::Measure::LElbowWidth);
}

TEST(VskReader, AZeroValueIsAMeasurement) {
  auto v = parse_vsk(R"(<KinematicModel><Parameters>
    <StaticParameter NAME="LeftWristWidth" VALUE="0"/>
    <Parameter NAME="RightWristWidth" VALUE="0.0"/>
  </Parameters></KinematicModel>)");
  ASSERT_TRUE(v.ok()) << v.status().message();
  EXPECT_TRUE(v->measurements.has(core::Measure::LWristWidth));
  EXPECT_EQ(v->measurements.get(core::Measure::LWristWidth), 0.0);
  EXPECT_EQ(v->measurements.get(core::Measure::RWristWidth), 0.0);
  EXPECT_FALSE(v->measurements.has(core::Measure::LElbowWidth));
}

TEST(VskReader, RejectsNonXml) {
  for (const char* bad : {"", "hello", "{\"LShoulderOffset\":50}", "\x01\x02\x03"}) {
    auto v = parse_vsk(bad);
    ASSERT_FALSE(v.ok()) << bad;
    EXPECT_NE(v.status().message().find("not"), std::string::npos) << v.status().message();
  }
}

TEST(VskReader, RejectsXmlThatIsNotAKinematicModel) {
  auto v = parse_vsk("<?xml version=\"1.0\"?><html><body/></html>");
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.status().message().find("KinematicModel"), std::string::npos);
}

TEST(VskReader, RejectsUnterminatedTagAndBadAttributes) {
  auto v = parse_vsk("<KinematicModel><Parameter NAME=\"A\" VALUE=\"1\"");
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.status().message().find("unterminated tag"), std::string::npos)
      << v.status().message();
  auto w = parse_vsk("<KinematicModel><Parameter NAME=A VALUE=\"1\"/></KinematicModel>");
  ASSERT_FALSE(w.ok());
  EXPECT_NE(w.status().message().find("unquoted"), std::string::npos) << w.status().message();
  auto x = parse_vsk("<KinematicModel></KinematicModel>");
  ASSERT_FALSE(x.ok());
  EXPECT_NE(x.status().message().find("no <Parameter>"), std::string::npos);
}

TEST(VskReader, RandomMutationsNeverCrashAndFailCleanly) {
  std::mt19937 rng(4242);
  const std::string good = kSmallVsk;
  int parsed = 0, rejected = 0;
  for (int i = 0; i < 5000; ++i) {
    std::string s = good;
    const int edits = 1 + static_cast<int>(rng() % 6);
    for (int k = 0; k < edits && !s.empty(); ++k) {
      const std::size_t at = rng() % s.size();
      if (rng() % 2) {
        s[at] = "<>\"'=/!?-& \nA0"[rng() % 14];
      } else {
        s.erase(at, 1 + rng() % 16);
      }
    }
    auto v = parse_vsk(s);
    if (v.ok()) {
      ++parsed;
    } else {
      ++rejected;
      EXPECT_FALSE(v.status().message().empty());
    }
  }
  EXPECT_GT(parsed, 0);
  EXPECT_GT(rejected, 0);
}

TEST(VskReader, TruncatedNexusVskFailsOrKeepsOnlyCompleteEntries) {
  PIGSTREAM_REQUIRE_REFDATA(path, "cadop-pyCGM/Test_Files/Test.vsk");
  const std::string text = read_text(path);
  for (std::size_t cut = 0; cut < text.size(); cut += 997) {
    auto v = parse_vsk(std::string_view(text).substr(0, cut));
    if (v.ok()) {
      for (const auto& [name, value] : v->parameters) {
        EXPECT_NE(text.find("NAME=\"" + name + "\""), std::string::npos) << name;
      }
    } else {
      EXPECT_FALSE(v.status().message().empty());
    }
  }
}

struct VskExpect {
  const char* file;
  double shoulder[2], elbow[2], wrist[2], hand[2];
  double head_offset;
};

class VskRefdata : public ::testing::TestWithParam<VskExpect> {};

TEST_P(VskRefdata, NexusVskMeasurementsAreRead) {
  const VskExpect e = GetParam();
  PIGSTREAM_REQUIRE_REFDATA(path, e.file);
  auto v = parse_vsk(read_text(path));
  ASSERT_TRUE(v.ok()) << v.status().message();
  using M = core::Measure;
  const auto& m = v->measurements;
  EXPECT_EQ(m.get(M::LShoulderOffset), e.shoulder[0]);
  EXPECT_EQ(m.get(M::RShoulderOffset), e.shoulder[1]);
  EXPECT_EQ(m.get(M::LElbowWidth), e.elbow[0]);
  EXPECT_EQ(m.get(M::RElbowWidth), e.elbow[1]);
  EXPECT_EQ(m.get(M::LWristWidth), e.wrist[0]);
  EXPECT_EQ(m.get(M::RWristWidth), e.wrist[1]);
  EXPECT_EQ(m.get(M::LHandThickness), e.hand[0]);
  EXPECT_EQ(m.get(M::RHandThickness), e.hand[1]);
  EXPECT_EQ(m.marker_diameter(), 14.0);  // no VSK here has one
  ASSERT_TRUE(v->head_offset_rad.has_value());
  EXPECT_EQ(*v->head_offset_rad, e.head_offset);
}

INSTANTIATE_TEST_SUITE_P(
    Nexus, VskRefdata,
    ::testing::Values(
        VskExpect{"cadop-pyCGM/Test_Files/Test.vsk", {50, 50}, {96, 92}, {61, 65}, {30, 30}, 0.0},
        VskExpect{"cadop-pyCGM/ROM/Sample_SM.vsk", {40, 40}, {74, 74}, {55, 55}, {34, 34}, 0.0},
        VskExpect{"cadop-pyCGM/Sample_2/RoboSM.vsk",
                  {40, 40},
                  {80, 80},
                  {60, 60},
                  {17, 17},
                  0.290628731250763},
        VskExpect{"cadop-pyCGM/59993_Frame/59993_Frame_SM.vsk",
                  {50, 50},
                  {80, 80},
                  {40, 40},
                  {30, 30},
                  0.0}));

}  // namespace
}  // namespace pigstream::protocol
