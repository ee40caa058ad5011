// The targets codec (protocol/targets.hpp): the API bodies and their errors, the targets
// message, the biofeedback state file, the frame notes of a kinematics message.
#include "pigstream/protocol/targets.hpp"
#include "pigstream/protocol/messages.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace pigstream::protocol {
namespace {

using json = nlohmann::json;

TEST(TargetsBody, DecodesTargetsAndNamesTheFieldOfAnError) {
  auto t = decode_targets_body(
      R"({"targets":[{"name":"elbow","output":"LElbowAngles.x","low":80,"high":100,"hold_s":2},)"
      R"({"name":"reach","output":"LWJC.thorax.x","low":250,"high":350,"hold_s":null}]})");
  ASSERT_TRUE(t.ok()) << t.status().message();
  ASSERT_EQ(t->size(), 2u);
  EXPECT_EQ((*t)[0].hold_s, 2);
  EXPECT_FALSE((*t)[1].hold_s);
  EXPECT_EQ((*t)[1].output.kind, core::TargetOutput::Kind::JointInThorax);
  const std::pair<const char*, const char*> kBad[] = {
      {R"({"targets":{}})", "must be an array"},
      {R"({"targets":[],"extra":1})", "unknown key \"extra\""},
      {R"({"v":2,"targets":[]})", "unsupported protocol version"},
      {R"([{"name":"a","output":"LKneeAngles.x","low":0,"high":1}])", "unknown output"},
      {R"([{"name":"a","output":"LElbowAngles.x","low":0,"high":1e999}])", "number overflow"},
      {R"([{"name":"a","output":"LElbowAngles.x","low":null,"high":1}])", "target 'a': \"low\""},
  };
  for (const auto& [body, why] : kBad) {
    auto r = decode_targets_body(body);
    ASSERT_FALSE(r.ok()) << body;
    EXPECT_EQ(r.status().code(), core::StatusCode::InvalidArgument);
    EXPECT_NE(r.status().message().find(why), std::string::npos)
        << body << " -> " << r.status().message();
  }
}

TEST(TargetBody, ThePathNamesTheTarget) {
  auto t = decode_target_body(R"({"output":"LElbowAngles.x","low":0,"high":1})", "elbow");
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(t->name, "elbow");
  auto other =
      decode_target_body(R"({"name":"x","output":"LElbowAngles.x","low":0,"high":1})", "elbow");
  ASSERT_FALSE(other.ok());
  EXPECT_NE(other.status().message().find("differs"), std::string::npos);
  EXPECT_FALSE(decode_target_body(R"({"output":"LElbowAngles.x","low":0,"high":1})").ok())
      << "without a path, the name is required";
}

TEST(BiofeedbackState, RoundTripsTargetsSmoothingAndGaps) {
  BiofeedbackState st;
  st.targets.push_back({"elbow", *core::target_output_from_name("LElbowAngles.x"), 80.5, 100, 2});
  st.targets.push_back({"reach", *core::target_output_from_name("RWJC.thorax.y"), -1, 1, {}});
  st.smoothing = {true, 8};
  st.gaps = {true, 0.05};
  const std::string bytes = encode_biofeedback_state("S01", st);
  std::string subject;
  auto back = decode_biofeedback_state(bytes, &subject);
  ASSERT_TRUE(back.ok()) << back.status().message() << "\n" << bytes;
  EXPECT_EQ(subject, "S01");
  EXPECT_EQ(back->targets, st.targets);
  EXPECT_EQ(back->smoothing, st.smoothing);
  EXPECT_NEAR(back->gaps.max_gap_s, 0.05, 1e-15);
  EXPECT_TRUE(back->gaps.enabled);
  EXPECT_EQ(json::parse(bytes)["type"], "biofeedback_state");
  EXPECT_EQ(decode_biofeedback_state(R"({"type":"targets","subject":"S01","targets":[]})")
                .status()
                .code(),
            core::StatusCode::Corruption);
}

TEST(FrameNotes, FeedbackIsNullWhereTheOutputIsNullAndAbsentPiecesAreNotWritten) {
  std::vector<core::Target> targets{
      {"a", *core::target_output_from_name("LElbowAngles.x"), 0, 10, 1},
      {"b", *core::target_output_from_name("RElbowAngles.x"), 0, 10, {}}};
  core::TargetVerdict in;
  in.valid = true;
  in.value = 5;
  in.in_band = true;
  in.held_s = 1.25;
  in.hold_met = true;
  in.left = 3;
  std::vector<core::TargetVerdict> verdicts{in, core::TargetVerdict{}};
  FrameNotes notes;
  EXPECT_FALSE(notes.any());
  notes.targets = &targets;
  notes.verdicts = &verdicts;
  std::string out = "{";
  append_frame_notes(notes, out);
  out.erase(1, 1);  // the leading comma
  out.push_back('}');
  const json j = json::parse(out);
  EXPECT_EQ(
      j["feedback"]["a"],
      json::parse(
          R"({"in_band":true,"distance":0,"held_s":1.25,"value":5,"hold_met":true,"left":3})"));
  EXPECT_EQ(j["feedback"]["b"],
            json::parse(R"({"in_band":null,"distance":null,"held_s":null,"value":null,"left":0})"));
  EXPECT_FALSE(j.contains("smoothed"));
  EXPECT_FALSE(j.contains("filled"));
}

TEST(Subscribe, RawIsAnOptionEchoedWhenSet) {
  SubscribeRequest req;
  ASSERT_TRUE(decode_subscribe(R"({"type":"subscribe","raw":true})", req).ok());
  EXPECT_TRUE(req.raw);
  std::string echo;
  encode_subscribed(req, echo);
  EXPECT_NE(echo.find("\"raw\":true"), std::string::npos);
  ASSERT_TRUE(decode_subscribe(R"({"type":"subscribe"})", req).ok());
  EXPECT_FALSE(req.raw);
  echo.clear();
  encode_subscribed(req, echo);
  EXPECT_EQ(echo.find("raw"), std::string::npos) << "unchanged for others";
  EXPECT_FALSE(decode_subscribe(R"({"type":"subscribe","raw":1})", req).ok());
}

}  // namespace
}  // namespace pigstream::protocol
