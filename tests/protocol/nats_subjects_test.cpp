#include "pigstream/protocol/nats_subjects.hpp"
#include "pigstream/core/model.hpp"
#include "pigstream/protocol/messages.hpp"

#include <gtest/gtest.h>

#include <string>

namespace pigstream::protocol {
namespace {

TEST(NatsToken, KeepsLettersDigitsAndDashes) { EXPECT_EQ(nats_token("S01-a"), "S01-a"); }

TEST(NatsToken, EscapesDotsAndUnderscores) {
  EXPECT_EQ(nats_token("S.01"), "S_2E01");
  EXPECT_EQ(nats_token("a_b"), "a_5Fb");
}

TEST(NatsToken, HasNoCharacterNatsReservesInATokenForAnyByte) {
  std::string all;
  for (int b = 1; b < 256; ++b) all.push_back(static_cast<char>(b));
  const std::string t = nats_token(all);
  for (char c : t) {
    EXPECT_NE(c, '.');
    EXPECT_NE(c, '*');
    EXPECT_NE(c, '>');
    EXPECT_GT(static_cast<unsigned char>(c), ' ');
    EXPECT_LT(static_cast<unsigned char>(c), 0x7F);
  }
  EXPECT_EQ(subject_from_token(t), all);
}

TEST(NatsToken, RoundTripsEveryValidSubjectNameShape) {
  for (const char* n : {"S01", "a.b.c", "_", "__x__", "-.-", "Z9_.q-"}) {
    ASSERT_TRUE(valid_subject_name(n)) << n;
    EXPECT_EQ(subject_from_token(nats_token(n)), std::string(n)) << n;
  }
}

TEST(NatsToken, RefusesTokensItNeverWrites) {
  EXPECT_FALSE(subject_from_token(""));
  EXPECT_FALSE(subject_from_token("a.b"));
  EXPECT_FALSE(subject_from_token("a_2"));   // truncated escape
  EXPECT_FALSE(subject_from_token("a_2e"));  // lower-case hex
  EXPECT_FALSE(subject_from_token("a_41"));  // 'A' is never escaped: not canonical
  EXPECT_FALSE(subject_from_token("a*"));
}

TEST(NatsSubject, NamesEachStreamAndParsesBack) {
  EXPECT_EQ(nats_subject("S.1", NatsStream::Kinematics), "pigstream.S_2E1.kinematics");
  EXPECT_EQ(nats_subject("S1", NatsStream::Calibration), "pigstream.S1.calibration");
  EXPECT_EQ(nats_subject("S1", NatsStream::Markers), "pigstream.S1.markers");
  EXPECT_EQ(nats_subject("S1", NatsStream::Targets), "pigstream.S1.targets");
  for (NatsStream k : {NatsStream::Markers, NatsStream::Kinematics, NatsStream::Calibration,
                       NatsStream::Targets}) {
    auto r = parse_nats_subject(nats_subject("a_b.c", k));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->subject_name, "a_b.c");
    EXPECT_EQ(r->stream, k);
  }
}

TEST(NatsSubject, RefusesOtherSubjects) {
  EXPECT_FALSE(parse_nats_subject("pigstream.S1"));
  EXPECT_FALSE(parse_nats_subject("pigstream.S1.bones"));
  EXPECT_FALSE(parse_nats_subject("other.S1.markers"));
  EXPECT_FALSE(parse_nats_subject("pigstream.S.1.markers"));
  EXPECT_FALSE(parse_nats_subject("pigstream..markers"));
}

TEST(MessageHead, ReadsTypeAndSubjectOfEncodedMessages) {
  std::string out;
  core::Kinematics k;
  encode_kinematics("S.01", k, 5, PartsFilter{}, out);
  auto h = message_head(out);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->type, "kinematics");
  EXPECT_EQ(h->subject, "S.01");
  out.clear();
  encode_no_calibration("S_2", core::SubjectConfig{}, std::nullopt, out);
  h = message_head(out);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->type, "calibration");
  EXPECT_EQ(h->subject, "S_2");
}

TEST(MessageHead, NoHeadForDroppedNoticesOrOtherText) {
  std::string out;
  encode_dropped(3, 4, out);
  EXPECT_FALSE(message_head(out));
  EXPECT_FALSE(message_head("{\"v\":1,\"type\":\"kinematics\""));
  EXPECT_FALSE(message_head(""));
}

}  // namespace
}  // namespace pigstream::protocol
