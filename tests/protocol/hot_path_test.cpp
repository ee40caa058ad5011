// The per-frame codecs allocate nothing once the caller's buffers are warm: counted with a
// replaced global operator new (this test binary only).
#include "pigstream/protocol/messages.hpp"
#include "pigstream/protocol/targets.hpp"

#include "samples.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

namespace {
std::atomic<std::size_t> g_allocations{0};
}  // namespace

// Replacing the global operator new/delete with malloc/free is the standard's intent; GCC's
// mismatched-new-delete check sees the inlined pair and warns, wrongly.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace pigstream::protocol {
namespace {

TEST(HotPath, EncodeKinematicsAllocatesNothingIntoAWarmBuffer) {
  const core::Kinematics k = testing::full_kinematics();
  std::string out;
  encode_kinematics("S01", k, 42, PartsFilter{}, out);  // warm up: sizes the buffer
  const std::size_t before = g_allocations.load();
  for (int i = 0; i < 100; ++i) {
    out.clear();
    encode_kinematics("S01", k, 42, PartsFilter{}, out);
  }
  EXPECT_EQ(g_allocations.load() - before, 0u);
  EXPECT_GT(out.size(), 1500u);  // a full frame was written
}

TEST(HotPath, DecodeMarkersAllocatesNothingIntoAWarmMessage) {
  core::MarkerFrame f;
  f.frame = 695;
  f.time = 5.79;
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    f.set(static_cast<core::Marker>(i), core::Vec3(902.2787475585938, -188.78268432617188, 1e3));
  }
  std::string datagram;
  encode_markers("Subject_01", f, datagram);
  MarkerMessage msg;
  ASSERT_TRUE(decode_markers(datagram, msg).ok());  // warm up: subject capacity
  const std::size_t before = g_allocations.load();
  for (int i = 0; i < 100; ++i) {
    ASSERT_TRUE(decode_markers(datagram, msg).ok());
  }
  EXPECT_EQ(g_allocations.load() - before, 0u);
  EXPECT_EQ(msg.frame.present.count(), core::kMarkerCount);
}

TEST(HotPath, FeedbackIsEvaluatedAndEncodedWithoutAllocating) {
  const core::Kinematics k = testing::full_kinematics();
  core::TargetEvaluator ev;
  std::vector<core::Target> targets;
  for (const char* output : {"LElbowAngles.x", "RShoulderAngles.y", "LWJC.thorax.z"}) {
    targets.push_back(
        {std::string("t_") + output, *core::target_output_from_name(output), -10, 10, 0.5});
  }
  ev.set(targets);
  std::vector<core::TargetVerdict> verdicts;
  FrameNotes notes;
  notes.targets = &ev.targets();
  notes.verdicts = &verdicts;
  notes.smoothed = true;
  notes.filled.set(static_cast<std::size_t>(core::Marker::C7));
  std::string out;
  ev.evaluate(k, 0.0, verdicts);
  encode_kinematics("S01", k, 42, PartsFilter{}, out, &notes);  // warm up
  const std::size_t before = g_allocations.load();
  for (int i = 1; i <= 100; ++i) {
    ev.evaluate(k, i * 0.01, verdicts);
    out.clear();
    encode_kinematics("S01", k, 42, PartsFilter{}, out, &notes);
  }
  EXPECT_EQ(g_allocations.load() - before, 0u);
  EXPECT_NE(out.find("\"feedback\":{\"t_LElbowAngles.x\":{"), std::string::npos) << out;
  EXPECT_NE(out.find("\"filled\":{\"markers\":[\"C7\"]"), std::string::npos);
}

TEST(HotPath, CountingAllocatorSeesAllocations) {
  // The counter works: an oversize error message allocates.
  MarkerMessage msg;
  const std::string big(kMaxMessageBytes + 1, ' ');
  const std::size_t before = g_allocations.load();
  EXPECT_FALSE(decode_markers(big, msg).ok());
  EXPECT_GT(g_allocations.load() - before, 0u);
}

}  // namespace
}  // namespace pigstream::protocol
