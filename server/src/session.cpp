#include "session.hpp"

#include "subscription.hpp"  // complete for subscription_.reset()

#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>

namespace pigstream::server {

namespace {
std::atomic<std::uint64_t> g_next_session_id{1};

// The calling thread's WriteBatch: nesting depth and the sessions it holds back.
struct BatchState {
  int depth = 0;
  std::vector<std::shared_ptr<SubscriberSession>> sessions;
};
thread_local BatchState t_batch;

// Messages one direct write may take (more stay queued for the strand).
constexpr std::size_t kMaxDirect = 32;
}  // namespace

WriteBatch::WriteBatch() { ++t_batch.depth; }

WriteBatch::~WriteBatch() {
  if (--t_batch.depth > 0) return;
  // A flush enqueues nothing on this thread, but take the list first all the same.
  std::vector<std::shared_ptr<SubscriberSession>> sessions;
  sessions.swap(t_batch.sessions);
  for (auto& s : sessions) s->flush_batched();
  sessions.clear();
  if (t_batch.sessions.empty()) t_batch.sessions.swap(sessions);  // keep the capacity
}

SubscriberSession::SubscriberSession(Strand strand, Metrics& metrics, Transport transport,
                                     SessionLimits limits, std::string peer)
    : strand_(std::move(strand)),
      metrics_(metrics),
      transport_(transport),
      limits_(limits),
      peer_(std::move(peer)),
      id_(g_next_session_id.fetch_add(1)),
      ring_(std::max<std::size_t>(1, limits.queue_length)),
      watchdog_(strand_) {
  batch_.reserve(64);
  metrics_.subscriber_sessions.fetch_add(1, std::memory_order_relaxed);
  metrics_.connections_total[static_cast<std::size_t>(transport_)].fetch_add(1);
}

void SubscriberSession::count_connected() {
  if (!closed() && !counted_.exchange(true)) {
    metrics_.subscribers[static_cast<std::size_t>(transport_)].fetch_add(1);
  }
}

SubscriberSession::~SubscriberSession() {
  metrics_.subscriber_sessions.fetch_sub(1, std::memory_order_relaxed);
  if (counted_.exchange(false))
    metrics_.subscribers[static_cast<std::size_t>(transport_)].fetch_sub(1);
}

void SubscriberSession::enqueue(Message msg, Clock::time_point received,
                                const std::atomic<bool>* unless) {
  queue(std::move(msg), received, unless, nullptr);
}

void SubscriberSession::cancel_then_enqueue(std::atomic<bool>& cancelled, Message msg) {
  queue(std::move(msg), {}, nullptr, &cancelled);
}

void SubscriberSession::queue(Message msg, Clock::time_point received,
                              const std::atomic<bool>* unless, std::atomic<bool>* cancel) {
  if (closed()) return;
  bool kick = false;
  bool hold = false;  // register with this thread's WriteBatch
  {
    std::lock_guard lock(mu_);
    // Under the ring mutex, so that every message queued `unless` a flag is either ahead of
    // the message that sets it, or not queued at all.
    if (cancel) cancel->store(true, std::memory_order_relaxed);
    if (closing_ || (unless && unless->load(std::memory_order_relaxed))) return;
    // This thread offers the queue to the socket itself when no write is in flight, no drop
    // is to be told first (the strand does that), and nothing is held by another thread's
    // batch (that thread, or the strand, writes it).
    bool batching =
        t_batch.depth > 0 && direct_writes() && !writing_ && pending_dropped_ == 0 && !closed();
    bool direct = batching || (direct_writes() && !writing_ && pending_dropped_ == 0 && !closed() &&
                               size_ == 0 && !partial_.msg);
    // A batch as long as the ring goes out before it would drop: a subscriber that keeps up
    // loses nothing to a batch. A full socket hands the rest to the strand.
    if (batching && size_ == ring_.size() && !write_queued_now()) direct = batching = false;
    if (size_ == ring_.size()) {
      // Full: drop the oldest, never the newest.
      ring_[head_].msg.reset();
      head_ = (head_ + 1) % ring_.size();
      --size_;
      ++pending_dropped_;
      ++dropped_total_;
      metrics_.subscriber_dropped.fetch_add(1, std::memory_order_relaxed);
    }
    ring_[(head_ + size_) % ring_.size()] = Slot{std::move(msg), received};
    ++size_;
    if (writing_) return;  // the write in flight takes it next
    // Not in a batch: written now. In one: held until its end, or written once it is as long
    // as one write takes.
    if (direct && (!batching || size_ >= kMaxDirect) && !write_queued_now()) batching = false;
    if (size_ == 0 && !partial_.msg) {  // all of it written by this thread
      last_progress_ = Clock::now();
      return;
    }
    if (batching) {
      hold = !batched_;
      batched_ = true;
    } else {
      writing_ = true;
      last_progress_ = Clock::now();
      kick = true;
    }
  }
  if (hold) t_batch.sessions.push_back(shared_from_this());
  if (kick) asio::post(strand_, Kick{shared_from_this()});
}

void SubscriberSession::flush_batched() {
  {
    std::lock_guard lock(mu_);
    batched_ = false;
    // Another thread's enqueue may have handed the ring to the strand meanwhile.
    if (writing_ || closed() || (size_ == 0 && !partial_.msg)) return;
    last_progress_ = Clock::now();
    if (pending_dropped_ == 0 && !closing_ && write_queued_now()) return;
    writing_ = true;
  }
  asio::post(strand_, Kick{shared_from_this()});
}

bool SubscriberSession::write_queued_now() {
  const std::size_t n = std::min(size_, kMaxDirect);
  if (n == 0 || partial_.msg) return n == 0 && !partial_.msg;
  std::array<const std::string*, kMaxDirect> msgs;
  for (std::size_t i = 0; i < n; ++i) msgs[i] = ring_[(head_ + i) % ring_.size()].msg.get();
  const std::ptrdiff_t sent = try_write_now(msgs.data(), n);
  if (sent <= 0) return false;
  const auto now = Clock::now();
  auto left = static_cast<std::size_t>(sent);
  for (std::size_t i = 0; i < n && left > 0; ++i) {
    Slot& slot = ring_[head_];
    const std::size_t framed = framed_size(*slot.msg);
    if (left < framed) {  // cut short by a full socket buffer: the strand writes the rest
      partial_ = std::move(slot);
      partial_offset_ = left;
    } else if (slot.received != Clock::time_point{}) {
      metrics_.delivery_latency.observe(now - slot.received);
    }
    slot = Slot{};
    head_ = (head_ + 1) % ring_.size();
    --size_;
    left -= std::min(left, framed);
  }
  return size_ == 0 && !partial_.msg;
}

void SubscriberSession::write_next() {
  if (closed()) return;
  bool close_now = false;
  std::uint64_t dropped = 0, total = 0;
  batch_.clear();
  {
    std::lock_guard lock(mu_);
    if (pending_dropped_ > 0) {
      dropped = pending_dropped_;
      total = dropped_total_;
      pending_dropped_ = 0;
    }
    const auto now = Clock::now();
    batch_offset_ = 0;
    if (partial_.msg) {  // the rest of a direct write goes before everything else
      if (partial_.received != Clock::time_point{})
        metrics_.delivery_latency.observe(now - partial_.received);
      batch_.push_back(std::move(partial_.msg));
      batch_offset_ = partial_offset_;
      partial_ = Slot{};
    }
    const std::size_t room =
        std::max<std::size_t>(max_batch(), batch_.size() + 1) - (dropped > 0 ? 1 : 0);
    while (size_ > 0 && batch_.size() < room) {
      Slot& slot = ring_[head_];
      if (slot.received != Clock::time_point{})
        metrics_.delivery_latency.observe(now - slot.received);
      batch_.push_back(std::move(slot.msg));
      head_ = (head_ + 1) % ring_.size();
      --size_;
    }
    if (batch_.empty() && dropped == 0) {
      writing_ = false;
      close_now = closing_;
      if (!close_now) return;
    }
  }
  if (close_now) {
    mark_closed();
    do_close(true);
    return;
  }
  if (dropped > 0) {
    // Rare (only after drops): tell the subscriber before its next message.
    auto notice = std::make_shared<std::string>();
    protocol::encode_dropped(dropped, total, *notice);
    batch_.insert(batch_.begin() + (batch_offset_ > 0 ? 1 : 0), std::move(notice));
  }
  do_write(batch_);
}

void SubscriberSession::write_done(const boost::system::error_code& ec) {
  if (ec) {
    if (!closed()) {
      spdlog::info("{} subscriber {} #{}: write failed ({}), disconnecting", name(transport_),
                   peer_, id_, ec.message());
      mark_closed();
      do_close(false);
    }
    return;
  }
  {
    std::lock_guard lock(mu_);
    last_progress_ = Clock::now();
  }
  write_next();
}

void SubscriberSession::shutdown() {
  asio::post(strand_, [self = shared_from_this()] {
    if (self->closed()) return;
    bool idle, held;
    {
      std::lock_guard lock(self->mu_);
      self->closing_ = true;
      idle = !self->writing_;
      held = idle && self->size_ > 0;  // held back by a WriteBatch: written, then closed
      if (held) self->writing_ = true;
    }
    if (held) {
      self->write_next();
    } else if (idle) {
      self->mark_closed();
      self->do_close(true);
    }
  });
}

void SubscriberSession::start_watchdog() {
  const auto period = std::max<std::chrono::milliseconds>(
      std::chrono::milliseconds(20),
      std::min<std::chrono::milliseconds>(limits_.stall_timeout / 4,
                                          std::chrono::milliseconds(250)));
  // On a grid of the period, the same for every session with this stall timeout: their
  // watchdogs fall due together and wake the subscriber context once per period, not once
  // per session.
  const auto since_epoch = Clock::now().time_since_epoch();
  watchdog_.expires_at(Clock::time_point((since_epoch / period + 1) * period));
  watchdog_.async_wait([self = shared_from_this()](const boost::system::error_code& ec) {
    if (!ec) self->on_watchdog();
  });
}

void SubscriberSession::on_watchdog() {
  if (closed()) return;
  bool stalled;
  std::size_t depth;
  std::uint64_t dropped;
  {
    std::lock_guard lock(mu_);
    stalled = writing_ && Clock::now() - last_progress_ > limits_.stall_timeout;
    depth = size_;
    dropped = dropped_total_;
  }
  if (stalled) {
    spdlog::warn(
        "{} subscriber {} #{}: no progress for {} ms ({} queued, {} dropped), disconnecting",
        name(transport_), peer_, id_, limits_.stall_timeout.count(), depth, dropped);
    metrics_.subscribers_stalled.fetch_add(1);
    mark_closed();
    do_close(false);
    return;
  }
  start_watchdog();
}

void SubscriberSession::mark_closed() {
  if (closed_.exchange(true)) return;
  if (counted_.exchange(false))
    metrics_.subscribers[static_cast<std::size_t>(transport_)].fetch_sub(1);
  watchdog_.cancel();
  if (release_ && subscription_) release_(std::move(subscription_));
  subscription_.reset();
  release_ = nullptr;
  std::lock_guard lock(mu_);
  for (auto& slot : ring_) slot.msg.reset();
  partial_ = Slot{};
  size_ = 0;
}

std::size_t SubscriberSession::queue_depth() const {
  std::lock_guard lock(mu_);
  return size_;
}

std::uint64_t SubscriberSession::dropped_total() const {
  std::lock_guard lock(mu_);
  return dropped_total_;
}

}  // namespace pigstream::server
