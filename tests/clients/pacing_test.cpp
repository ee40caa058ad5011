#include "pigstream/clients/pacing.hpp"

#include <gtest/gtest.h>

#include <chrono>

using namespace std::chrono;
using pigstream::clients::Backoff;
using pigstream::clients::Pacer;

TEST(Pacer, SleepsUntilSourceTimeOverSpeed) {
  Pacer pacer(2.0);  // twice real time
  const auto start = steady_clock::now();
  pacer.wait(10.0);  // anchors
  pacer.wait(10.2);  // due 100 ms after the anchor
  const auto elapsed = duration<double>(steady_clock::now() - start).count();
  EXPECT_GE(elapsed, 0.099);
  EXPECT_LT(elapsed, 0.5);  // generous: a loaded machine oversleeps
}

TEST(Pacer, MaxSpeedNeverSleeps) {
  Pacer pacer(0.0);
  const auto start = steady_clock::now();
  for (int i = 0; i < 1000; ++i) pacer.wait(i * 1.0);
  EXPECT_LT(duration<double>(steady_clock::now() - start).count(), 0.5);
}

TEST(Pacer, DueTimesDoNotAccumulateErrors) {
  Pacer pacer(1.0);
  pacer.wait(0.0);
  const auto d1 = pacer.due(1.0), d2 = pacer.due(2.0);
  EXPECT_NEAR(duration<double>(d2 - d1).count(), 1.0, 1e-6);
}

TEST(Pacer, RebaseAnchorsTheNextFrameAtNow) {
  Pacer pacer(1.0);
  pacer.wait(0.0);
  pacer.rebase();
  const auto start = steady_clock::now();
  pacer.wait(100.0);  // would be 100 s late-due without the rebase; anchors instead
  EXPECT_LT(duration<double>(steady_clock::now() - start).count(), 0.5);
}

TEST(Backoff, DoublesUpToTheMaximumAndResets) {
  Backoff b(milliseconds(100), milliseconds(500));
  EXPECT_EQ(b.next(), milliseconds(100));
  EXPECT_EQ(b.next(), milliseconds(200));
  EXPECT_EQ(b.next(), milliseconds(400));
  EXPECT_EQ(b.next(), milliseconds(500));
  EXPECT_EQ(b.next(), milliseconds(500));
  EXPECT_EQ(b.attempts(), 5);
  b.reset();
  EXPECT_EQ(b.next(), milliseconds(100));
}
