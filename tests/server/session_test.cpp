// SubscriberSession's outgoing side without sockets: a transport double that takes a set
// number of bytes per direct write and records every byte in order, driven by a real
// io_context for the strand. What is asserted: the direct write of an idle session, the
// WriteBatch that holds an idle session's messages back and offers them in one write, and
// that nothing is lost, repeated or reordered when a direct write is cut short.
#include "session.hpp"

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <thread>
#include <vector>

namespace {

using pigstream::server::Message;
using pigstream::server::Metrics;
using pigstream::server::SessionLimits;
using pigstream::server::SubscriberSession;
using pigstream::server::Transport;
using pigstream::server::WriteBatch;
namespace asio = boost::asio;

class RecordingSession final : public SubscriberSession {
 public:
  RecordingSession(asio::io_context& ioc, Metrics& metrics, SessionLimits limits = {})
      : SubscriberSession(asio::make_strand(ioc), metrics, Transport::Tcp, limits, "test") {}

  std::string wire;                       // every byte "sent", in order
  std::vector<std::size_t> direct_calls;  // messages offered by each direct write
  int strand_writes = 0;
  std::ptrdiff_t take = -1;  // bytes a direct write takes (-1: all; 0: none)
  bool direct = true;        // false: a transport without direct writes (WebSocket, NATS)

 protected:
  std::size_t max_batch() const override { return 32; }
  std::size_t framed_size(const std::string& m) const override { return m.size() + 1; }
  bool direct_writes() const override { return direct; }
  std::ptrdiff_t try_write_now(const std::string* const* msgs, std::size_t n) override {
    if (!direct) return -1;
    direct_calls.push_back(n);
    std::string all;
    for (std::size_t i = 0; i < n; ++i) all += *msgs[i] + "\n";
    const std::size_t k = take < 0 ? all.size() : std::min(all.size(), std::size_t(take));
    wire += all.substr(0, k);
    return k > 0 ? static_cast<std::ptrdiff_t>(k) : -1;
  }
  void do_write(const std::vector<Message>& batch) override {
    ++strand_writes;
    for (std::size_t i = 0; i < batch.size(); ++i) {
      const std::string line = *batch[i] + "\n";
      wire += line.substr(i == 0 ? first_offset() : 0);
    }
    asio::post(strand_, [this] { write_done({}); });
  }
  void do_close(bool) override {}
};

Message msg(const std::string& s) { return std::make_shared<const std::string>(s); }

class SubscriberSessionQueue : public ::testing::Test {
 protected:
  std::shared_ptr<RecordingSession> make(SessionLimits limits = {}) {
    return std::make_shared<RecordingSession>(ioc, metrics, limits);
  }
  asio::io_context ioc;
  Metrics metrics;
};

TEST_F(SubscriberSessionQueue, AnIdleSessionIsWrittenByTheEnqueuingThreadOneMessageAtATime) {
  auto s = make();
  s->enqueue(msg("a"));
  s->enqueue(msg("bb"));
  EXPECT_EQ(s->wire, "a\nbb\n");  // before the strand ran at all
  EXPECT_EQ(s->direct_calls, (std::vector<std::size_t>{1, 1}));
  ioc.run();
  EXPECT_EQ(s->strand_writes, 0);
}

TEST_F(SubscriberSessionQueue, AWriteBatchHoldsAnIdleSessionsMessagesAndOffersThemInOneWrite) {
  auto s = make();
  {
    WriteBatch batch;
    s->enqueue(msg("f1"));
    {
      WriteBatch nested;  // only the outermost batch writes
      s->enqueue(msg("f2"));
    }
    s->enqueue(msg("f3"));
    EXPECT_EQ(s->wire, "");
    EXPECT_TRUE(s->direct_calls.empty());
    EXPECT_EQ(s->queue_depth(), 3u);
  }
  EXPECT_EQ(s->wire, "f1\nf2\nf3\n");
  EXPECT_EQ(s->direct_calls, (std::vector<std::size_t>{3}));
  EXPECT_EQ(s->queue_depth(), 0u);
  ioc.run();
  EXPECT_EQ(s->strand_writes, 0);
  s->enqueue(msg("f4"));  // after the batch: direct again
  EXPECT_EQ(s->wire, "f1\nf2\nf3\nf4\n");
}

TEST_F(SubscriberSessionQueue, ABatchCutShortByAFullSocketIsFinishedByTheStrandInOrderExactlyOnce) {
  for (std::ptrdiff_t take : {0, 1, 2, 3, 4, 5, 7, 9}) {
    ioc.restart();
    auto s = make();
    s->take = take;
    {
      WriteBatch batch;
      for (const char* m : {"one", "two", "six"}) s->enqueue(msg(m));
    }
    ioc.run();
    EXPECT_EQ(s->wire, "one\ntwo\nsix\n") << "direct write took " << take << " bytes";
    EXPECT_EQ(s->strand_writes, 1) << take;
    EXPECT_EQ(s->queue_depth(), 0u);
  }
}

TEST_F(SubscriberSessionQueue, MessagesFromAnotherThreadDuringABatchKeepTheirOrder) {
  // A session held back by one thread's batch and written to by a thread without one:
  // the second hands everything to the strand; here the strand has written it all before
  // the batch ends, which then finds nothing to write.
  auto s = make();
  {
    WriteBatch batch;
    s->enqueue(msg("held"));
    std::thread other([&] { s->enqueue(msg("other")); });
    other.join();
    ioc.run();
  }
  EXPECT_EQ(s->wire, "held\nother\n");
  EXPECT_TRUE(s->direct_calls.empty());
  EXPECT_EQ(s->strand_writes, 1);
}

TEST_F(SubscriberSessionQueue, ABatchLongerThanTheRingIsWrittenAsItGrowsNotDropped) {
  SessionLimits limits;
  limits.queue_length = 2;
  auto s = make(limits);
  {
    WriteBatch batch;
    for (const char* m : {"m1", "m2", "m3", "m4", "m5"}) s->enqueue(msg(m));
  }
  ioc.run();
  EXPECT_EQ(s->wire, "m1\nm2\nm3\nm4\nm5\n");
  EXPECT_EQ(s->dropped_total(), 0u);
  EXPECT_EQ(s->direct_calls, (std::vector<std::size_t>{2, 2, 1}));
}

TEST_F(SubscriberSessionQueue, ABatchOverAFullSocketDropsTheOldestAndTellsTheSubscriber) {
  SessionLimits limits;
  limits.queue_length = 2;
  auto s = make(limits);
  s->take = 0;  // the socket takes nothing: the ring fills, the strand writes
  {
    WriteBatch batch;
    for (const char* m : {"m1", "m2", "m3"}) s->enqueue(msg(m));
  }
  ioc.run();
  EXPECT_EQ(s->dropped_total(), 1u);
  EXPECT_NE(s->wire.find("\"type\":\"dropped\""), std::string::npos) << s->wire;
  EXPECT_EQ(s->wire.find("m1"), std::string::npos) << s->wire;
  EXPECT_LT(s->wire.find("dropped"), s->wire.find("m2")) << s->wire;
  EXPECT_LT(s->wire.find("m2"), s->wire.find("m3")) << s->wire;
}

TEST_F(SubscriberSessionQueue, ASessionWithoutDirectWritesIsNotHeldByABatch) {
  auto s = make();
  s->direct = false;
  {
    WriteBatch batch;
    s->enqueue(msg("ws"));
    ioc.run();  // its strand was told at once, not at the batch's end
    EXPECT_EQ(s->wire, "ws\n");
  }
  EXPECT_EQ(s->strand_writes, 1);
}

TEST_F(SubscriberSessionQueue, NothingQueuedUnlessAFlagFollowsTheMessageThatSetsIt) {
  auto s = make();
  std::atomic<bool> cancelled{false};
  s->enqueue(msg("old"), {}, &cancelled);
  s->cancel_then_enqueue(cancelled, msg("answer"));
  EXPECT_TRUE(cancelled.load());
  s->enqueue(msg("late"), {}, &cancelled);  // checked under the same mutex: dropped
  s->enqueue(msg("other"));
  ioc.run();
  EXPECT_EQ(s->wire, "old\nanswer\nother\n");
  EXPECT_EQ(s->dropped_total(), 0u);  // not a drop of the ring: never queued
}

TEST_F(SubscriberSessionQueue, ShutdownWritesWhatABatchHeldBackBeforeClosing) {
  auto s = make();
  {
    WriteBatch batch;
    s->enqueue(msg("last"));
    s->shutdown();
    ioc.run();  // the close runs while the batch still holds "last"
    ioc.restart();
  }
  ioc.run();
  EXPECT_EQ(s->wire, "last\n");
  EXPECT_TRUE(s->closed());
}

}  // namespace
