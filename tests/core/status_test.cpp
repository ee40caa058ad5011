// core::Status and core::Result: codes, messages, and misuse caught in every build.
#include "pigstream/core/status.hpp"

#include <gtest/gtest.h>

#include <string>

namespace pigstream::core {
namespace {

TEST(Status, DefaultIsOkWithAnEmptyMessage) {
  const Status s;
  EXPECT_TRUE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::Ok);
  EXPECT_EQ(s.message(), "");
}

TEST(Status, ErrorWithoutACodeIsUnknown) {
  const Status s = Status::Error("it broke");
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::Unknown);
  EXPECT_EQ(s.message(), "it broke");
}

TEST(Status, EachCodedConstructorCarriesItsCodeAndMessage) {
  EXPECT_EQ(Status::InvalidArgument("a").code(), StatusCode::InvalidArgument);
  EXPECT_EQ(Status::NotFound("a").code(), StatusCode::NotFound);
  EXPECT_EQ(Status::FailedPrecondition("a").code(), StatusCode::FailedPrecondition);
  EXPECT_EQ(Status::ResourceExhausted("a").code(), StatusCode::ResourceExhausted);
  EXPECT_EQ(Status::IOError("a").code(), StatusCode::IOError);
  EXPECT_EQ(Status::Corruption("a").code(), StatusCode::Corruption);
  EXPECT_EQ(Status::Internal("a").code(), StatusCode::Internal);
  EXPECT_EQ(Status::Corruption("bad file").message(), "bad file");
  EXPECT_EQ(name(StatusCode::FailedPrecondition), "failed_precondition");
}

TEST(Status, CodedKeepsTheDetailAndWithPrefixKeepsCodeAndDetail) {
  const Status s = Status::Coded(StatusCode::InvalidArgument, "not JSON", 3);
  const Status p = s.with_prefix("state: ");
  EXPECT_EQ(p.code(), StatusCode::InvalidArgument);
  EXPECT_EQ(p.detail(), 3);
  EXPECT_EQ(p.message(), "state: not JSON");
  EXPECT_EQ(Status::Ok().with_prefix("x: ").message(), "");
}

TEST(Result, HoldsAValueOrTheError) {
  Result<int> good = 4;
  ASSERT_TRUE(good.ok());
  EXPECT_EQ(*good, 4);
  Result<std::string> bad = Status::NotFound("nobody");
  EXPECT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::NotFound);
}

TEST(ResultDeathTest, ValueOfAnErrorAborts) {
  Result<int> bad = Status::IOError("disk");
  EXPECT_DEATH((void)bad.value(), "value\\(\\) of an error");
}

TEST(ResultDeathTest, ConstructingFromAnOkStatusAborts) {
  EXPECT_DEATH((void)Result<int>(Status::Ok()), "ok Status");
}

TEST(StatusDeathTest, CodedWithOkAborts) {
  EXPECT_DEATH((void)Status::Coded(StatusCode::Ok, "x"), "Coded\\(Ok");
}

}  // namespace
}  // namespace pigstream::core
