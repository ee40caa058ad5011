// One label rule (labels.hpp) from every source: a C3D file, a JSON Lines recording and a
// live marker message map the same labels to the same markers.
#include "pigstream/protocol/labels.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/jsonl.hpp"
#include "pigstream/protocol/messages.hpp"

#include "c3d_writer.hpp"

#include <gtest/gtest.h>

#include <string>

namespace pigstream::protocol {
namespace {

TEST(Labels, SubjectPrefixIsStrippedUpToTheLastColon) {
  EXPECT_EQ(strip_subject_prefix("Bob:LFHD"), "LFHD");
  EXPECT_EQ(strip_subject_prefix("a:b:C7"), "C7");
  EXPECT_EQ(strip_subject_prefix("C7"), "C7");
}

TEST(Labels, PigNamesMatchIgnoringAsciiCase) {
  EXPECT_EQ(marker_for_label("LFHD"), core::Marker::LFHD);
  EXPECT_EQ(marker_for_label("lfhd"), core::Marker::LFHD);
  EXPECT_EQ(marker_for_label("Bob:LFhd"), core::Marker::LFHD);
  EXPECT_EQ(marker_for_label("c7"), core::Marker::C7);
  EXPECT_FALSE(marker_for_label("LFHDX").has_value());
  EXPECT_FALSE(marker_for_label("Nose").has_value());
}

TEST(Labels, AMapEntryForTheFullThenTheStrippedLabelWins) {
  LabelMap map;
  map.extra = {{"Bob:Front", "RFHD"}, {"Front", "LFHD"}, {"lfhd", "C7"}};
  EXPECT_EQ(marker_for_label("Bob:Front", map), core::Marker::RFHD);
  EXPECT_EQ(marker_for_label("Ann:Front", map), core::Marker::LFHD);
  EXPECT_EQ(marker_for_label("lfhd", map), core::Marker::C7);
  EXPECT_EQ(marker_for_label("Ann:rfhd", map), core::Marker::RFHD);
}

// The same lower-case, prefixed label from the three sources.
TEST(Labels, TheSameLabelMapsTheSameFromC3dJsonLinesAndLiveMessages) {
  const std::string label = "Bob:lfhd";

  testing::C3dSpec spec;
  spec.labels = {label};
  spec.frames = {{{{1.0f, 2.0f, 3.0f, 1.0f}}}};
  auto c3d = parse_c3d(testing::write_c3d(spec));
  ASSERT_TRUE(c3d.ok()) << c3d.status().message();
  const auto from_c3d = marker_frames(*c3d);
  ASSERT_EQ(from_c3d.size(), 1u);
  EXPECT_TRUE(from_c3d[0].has(core::Marker::LFHD));

  const std::string line = R"({"v":1,"type":"markers","subject":"Bob","frame":1,"markers":{")" +
                           label + R"(":[1,2,3]}})";
  MarkerMessage live;
  ASSERT_TRUE(decode_markers(line, live).ok());
  EXPECT_TRUE(live.frame.has(core::Marker::LFHD));
  EXPECT_EQ(live.unknown_labels, 0u);

  auto jsonl = read_jsonl(line + "\n");
  ASSERT_TRUE(jsonl.ok()) << jsonl.status().message();
  ASSERT_EQ(jsonl->markers.size(), 1u);
  EXPECT_TRUE(jsonl->markers[0].frame.has(core::Marker::LFHD));
}

TEST(Labels, AnExactNameInAC3dWinsOverACaseFoldedOne) {
  testing::C3dSpec spec;
  spec.labels = {"lfhd", "LFHD"};
  spec.frames = {{{{1.0f, 1.0f, 1.0f, 1.0f}}, {{2.0f, 2.0f, 2.0f, 1.0f}}}};
  auto c3d = parse_c3d(testing::write_c3d(spec));
  ASSERT_TRUE(c3d.ok()) << c3d.status().message();
  const auto frames = marker_frames(*c3d);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].at(core::Marker::LFHD).x(), 2.0);
}

}  // namespace
}  // namespace pigstream::protocol
