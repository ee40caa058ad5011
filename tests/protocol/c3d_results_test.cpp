// The results C3D layout (protocol/c3d_results.hpp): labels in Nexus's order and naming,
// type groups, PROCESSING, the subject prefix, one frame's points, and which points of a
// source file count as markers.
#include "pigstream/protocol/c3d_results.hpp"

#include "pigstream/core/nexus.hpp"

#include <gtest/gtest.h>

namespace pigstream::protocol {
namespace {

ResultsC3dSpec spec() {
  ResultsC3dSpec s;
  s.subject = "S01";
  s.marker_labels = {"LFHD", "C7"};
  s.rate_hz = 200;
  s.first_frame = 10;
  s.measurements.set(core::Measure::LShoulderOffset, 40);
  s.measurements.set(core::Measure::RHandThickness, 17);
  s.head_offset_rad = 0.29;
  s.head_offset_applied = true;
  return s;
}

TEST(ResultsC3d, LabelsAreMarkersThenJointsBonesAndAnglesWithTheSubjectPrefix) {
  const C3dLayout l = results_layout(spec());
  ASSERT_EQ(l.labels.size(), 2u + 6u + 40u + 14u);
  EXPECT_EQ(l.labels[0], "S01:LFHD");
  EXPECT_EQ(l.labels[2], "S01:LSJC");
  EXPECT_EQ(l.labels[8], "S01:HEDO");
  EXPECT_EQ(l.labels[11], "S01:HEDP");
  EXPECT_EQ(l.labels[12], "S01:TRXO");
  EXPECT_EQ(l.labels[47], "S01:RHNP");
  EXPECT_EQ(l.labels[48], "S01:LHeadAngles");
  EXPECT_EQ(l.labels.back(), "S01:RWristAngles");
  EXPECT_TRUE(check_c3d_layout(l).ok());
  EXPECT_EQ(l.subjects, std::vector<std::string>{"S01"});
}

TEST(ResultsC3d, WithoutPrefixTheLabelsAreBareAndTheSubjectStaysInSubjects) {
  ResultsC3dSpec s = spec();
  s.prefix_labels = false;
  const C3dLayout l = results_layout(s);
  EXPECT_EQ(l.labels[0], "LFHD");
  EXPECT_EQ(l.groups[0].labels[0], "LHeadAngles");
  EXPECT_EQ(l.subjects, std::vector<std::string>{"S01"});
}

TEST(ResultsC3d, AnglesAndJointCentresAreTypeGroupsLikeNexus) {
  const C3dLayout l = results_layout(spec());
  ASSERT_EQ(l.groups.size(), 2u);
  EXPECT_EQ(l.groups[0].parameter, "ANGLES");
  EXPECT_EQ(l.groups[0].type, "ANGLE");
  EXPECT_EQ(l.groups[0].units, "deg");
  EXPECT_EQ(l.groups[0].labels.size(), core::kAngleCount);
  EXPECT_EQ(l.groups[1].parameter, "MODELED_MARKERS");
  EXPECT_EQ(l.groups[1].labels.front(), "S01:LSJC");
}

TEST(ResultsC3d, ProcessingHoldsThePresentMeasurementsAndTheHeadOffset) {
  const C3dLayout l = results_layout(spec());
  const std::vector<std::pair<std::string, double>> want = {{"LShoulderOffset", 40},
                                                            {"RHandThickness", 17},
                                                            {"HeadOffset", 0.29},
                                                            {"HeadOffsetApplied", 1}};
  EXPECT_EQ(l.processing, want);
}

TEST(ResultsC3d, PointsWithoutKinematicsAreInvalidAndBonesFollowNexus) {
  std::vector<C3dPoint> out;
  const std::vector<C3dPoint> markers = {{1, 2, 3, true}, {0, 0, 0, false}};
  results_points(markers, nullptr, out);
  ASSERT_EQ(out.size(), 62u);
  EXPECT_TRUE(out[0].valid);
  for (std::size_t i = 1; i < out.size(); ++i) EXPECT_FALSE(out[i].valid) << i;

  core::Kinematics k;
  k.joints[0] = core::Vec3(5, 6, 7);
  k.joint_valid.set(0);
  k.segments[1].origin = core::Vec3(0, 0, 1400);  // thorax
  k.segment_valid.set(1);
  k.angles_deg[13] = core::Vec3(1, 2, 3);
  k.angle_valid.set(13);
  results_points(markers, &k, out);
  EXPECT_TRUE(out[2].valid);
  EXPECT_EQ(out[2].x, 5.0f);
  EXPECT_FALSE(out[3].valid);
  // TRXP = origin + 100 mm along the bone's z, the thorax's z turned: down.
  EXPECT_TRUE(out[12].valid && out[15].valid);
  EXPECT_EQ(out[15].z, static_cast<float>(1400 - core::nexus::kFixedBoneLengthMm));
  EXPECT_FALSE(out[8].valid);  // no head
  EXPECT_TRUE(out.back().valid);
  EXPECT_EQ(out.back().z, 3.0f);
}

TEST(ResultsC3d, MarkerPointsLeaveOutTypeGroupsBonesAndOurOutputs) {
  C3dFile f;
  f.labels = {"T:LFHD", "T:LHipAngles",   "T:PELO", "T:PELA", "T:PELL",  "T:PELP",
              "T:LSJC", "T:CentreOfMass", "T:*12",  "T:LKNO", "T:Force1"};
  for (const auto& l : f.labels) f.names.push_back(l.substr(2));
  f.parameters["POINT"]["ANGLES"] = C3dParameter{-1, {}, {}, {"LHipAngles"}};
  f.parameters["POINT"]["MODELED_MARKERS"] = C3dParameter{-1, {}, {}, {"T:CentreOfMass"}};
  f.parameters["POINT"]["TYPE_GROUPS"] = C3dParameter{-1, {}, {}, {"CUSTOM", "CUSTOM_TYPE"}};
  f.parameters["POINT"]["CUSTOM"] = C3dParameter{-1, {}, {}, {"Force1"}};
  EXPECT_EQ(c3d_marker_points(f), (std::vector<std::size_t>{0, 8, 9}));  // LKNO: no LKNA...
}

}  // namespace
}  // namespace pigstream::protocol
