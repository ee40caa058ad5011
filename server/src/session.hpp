// A subscriber connection's outgoing side, common to TCP and WebSocket subscribers.
// enqueue() is thread-safe and never blocks on the socket: it takes a small mutex only to
// push into a bounded ring; when the ring is full the OLDEST queued message is dropped and
// counted, and the subscriber is told {"type":"dropped",...} before its next message.
// Writes run on the session's strand, one in flight; a session whose write has made no
// progress for the stall timeout is disconnected. A message for an idle session (nothing
// queued, no write in flight) is first offered to the socket by the enqueuing thread
// itself (non-blocking, under the ring mutex, so it cannot overlap a strand write or a
// close: closing marks the session closed, then takes that mutex); only what the socket
// does not take goes to the strand, ahead of anything queued after it. While the enqueuing
// thread holds a WriteBatch, messages for an idle session wait in its ring instead, and the
// batch's end offers them to the socket in one write. Owned by shared_ptr (the strand's
// handlers keep it alive); the transport subclasses implement the socket side.
#pragma once

#include "asio.hpp"
#include "metrics.hpp"

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace pigstream::server {

using Message = std::shared_ptr<const std::string>;
struct Subscription;  // hub.hpp

struct SessionLimits {
  std::size_t queue_length = 1024;
  std::chrono::milliseconds stall_timeout{5000};
};

// Storage for the one "start writing" handler a session has outstanding at a time, so that
// handing a frame to an idle subscriber allocates nothing (Asio takes handler memory
// through the handler's associated allocator). Falls back to the heap if ever busy.
class HandlerMemory {
 public:
  void* allocate(std::size_t n) {
    bool expected = false;
    if (n <= sizeof storage_ && in_use_.compare_exchange_strong(expected, true)) return storage_;
    return ::operator new(n);
  }
  void deallocate(void* p) {
    if (p == storage_) {
      in_use_.store(false);
    } else {
      ::operator delete(p);
    }
  }

 private:
  alignas(std::max_align_t) unsigned char storage_[512];
  std::atomic<bool> in_use_{false};
};

template <class T>
class HandlerAllocator {
 public:
  using value_type = T;
  explicit HandlerAllocator(HandlerMemory& m) : memory_(&m) {}
  template <class U>
  HandlerAllocator(const HandlerAllocator<U>& other) noexcept : memory_(other.memory_) {}
  T* allocate(std::size_t n) const { return static_cast<T*>(memory_->allocate(sizeof(T) * n)); }
  void deallocate(T* p, std::size_t) const { memory_->deallocate(p); }
  bool operator==(const HandlerAllocator& o) const noexcept { return memory_ == o.memory_; }
  bool operator!=(const HandlerAllocator& o) const noexcept { return memory_ != o.memory_; }

 private:
  template <class>
  friend class HandlerAllocator;
  HandlerMemory* memory_;
};

// A backlog's writes, batched: while one lives on a thread, what that thread enqueues for an
// idle session with direct writes (TCP) waits in the session's ring, and when the outermost
// one ends each such session gets everything at once in one non-blocking write (what the
// socket does not take goes to the strand as usual). n frames then cost each subscriber one
// system call, not n. Held messages never wait for more than one write's worth (32) nor
// fill the ring: then they are written at once. Lives on the stack of the thread that
// enqueues (Ingest's listeners, for a burst of frames), is destroyed on it, and runs no
// I/O handler in between; the destructor makes the writes (system calls, posts).
class WriteBatch {
 public:
  WriteBatch();
  ~WriteBatch();
  WriteBatch(const WriteBatch&) = delete;
  WriteBatch& operator=(const WriteBatch&) = delete;
};

class SubscriberSession : public std::enable_shared_from_this<SubscriberSession> {
 public:
  SubscriberSession(Strand strand, Metrics& metrics, Transport transport, SessionLimits limits,
                    std::string peer);
  virtual ~SubscriberSession();
  SubscriberSession(const SubscriberSession&) = delete;
  SubscriberSession& operator=(const SubscriberSession&) = delete;

  // Thread-safe. Queues one message (a complete JSON object, no newline). `received`:
  // when the marker frame behind it arrived (for pigstream_delivery_latency_seconds);
  // default for messages that do not come from a frame.
  // `unless` (a subscription's `cancelled`): the message is dropped when it is set, as read
  // under the ring mutex (see cancel_then_enqueue).
  void enqueue(Message msg, Clock::time_point received = {},
               const std::atomic<bool>* unless = nullptr);
  // Thread-safe. Sets `cancelled` and queues `msg`, both under the ring mutex: a message
  // enqueued `unless` that flag is ahead of `msg` or never queued (a subscribe answer is
  // followed by nothing of the subscription it replaces).
  void cancel_then_enqueue(std::atomic<bool>& cancelled, Message msg);
  // Thread-safe. Flushes what is queued, then closes (WebSocket: a close frame).
  void shutdown();
  bool closed() const { return closed_.load(std::memory_order_acquire); }
  Transport transport() const { return transport_; }
  const std::string& peer() const { return peer_; }
  std::size_t queue_depth() const;
  std::uint64_t dropped_total() const;
  std::uint64_t id() const { return id_; }
  // Counts the session in pigstream_subscribers from now until it closes (Hub::attach
  // calls it once its subscription is registered, so the gauge means "receiving").
  void count_connected();
  // Strand only, before the session closes: `release` receives its subscription when it
  // closes (Hub::release detaches it from every subject, so that idle subjects do not
  // keep a closed session alive).
  void on_close(std::function<void(std::shared_ptr<Subscription>)> release) {
    release_ = std::move(release);
  }

 protected:
  // Strand only. Writes the messages in order (at most max_batch()); must call
  // write_done(ec) on the strand when done. The batch stays valid until then.
  virtual void do_write(const std::vector<Message>& batch) = 0;
  // How many queued messages one do_write may take (TCP: many, one writev).
  virtual std::size_t max_batch() const { return 1; }
  // Any thread, called with the ring mutex held and only while no write is in flight and
  // nothing is queued ahead of msgs: one non-blocking attempt to write msgs[0..n) with their
  // framing at once. Returns the bytes the socket took, a prefix of those messages (message
  // i with its framing is framed_size(*msgs[i]) bytes), or -1 when it took none or the
  // transport has no direct write (the strand then writes them as usual).
  virtual std::ptrdiff_t try_write_now(const std::string* const* /*msgs*/, std::size_t /*n*/) {
    return -1;
  }
  virtual std::size_t framed_size(const std::string& msg) const { return msg.size(); }
  // Whether try_write_now can write at all (WriteBatch holds only such sessions back).
  virtual bool direct_writes() const { return false; }
  // Strand only, for do_write: bytes of batch[0] (with its framing) a direct write already
  // sent; 0 unless a direct write was cut short by a full socket buffer.
  std::size_t first_offset() const { return batch_offset_; }
  // Strand only. Closes the transport; graceful: orderly close (flushed), else abort.
  virtual void do_close(bool graceful) = 0;
  // Strand only.
  void write_done(const boost::system::error_code& ec);
  // Strand only. Starts the stall watchdog; subclasses call it once running.
  void start_watchdog();
  // Strand only: marks the session closed (subject pipelines forget it) and counts it.
  void mark_closed();
  Strand strand_;
  // Strand only: what this subscriber receives (it points back at the session: released
  // by mark_closed() to break the cycle).
  std::shared_ptr<Subscription> subscription_;

 private:
  friend class WriteBatch;
  void queue(Message msg, Clock::time_point received, const std::atomic<bool>* unless,
             std::atomic<bool>* cancel);
  void write_next();
  void on_watchdog();
  // Any thread, at the end of the WriteBatch that held this session's messages back.
  void flush_batched();
  // Ring mutex held, no write in flight: offers the first queued messages (up to 32; none
  // when partial_ holds one) to try_write_now and pops what it took; a message cut short
  // moves to partial_. True when nothing is left (ring empty, no partial_).
  bool write_queued_now();

  struct Kick {  // the "start writing" handler, allocated in kick_memory_
    std::shared_ptr<SubscriberSession> self;
    using allocator_type = HandlerAllocator<Kick>;
    allocator_type get_allocator() const noexcept { return allocator_type(self->kick_memory_); }
    void operator()() const { self->write_next(); }
  };
  HandlerMemory kick_memory_;

  Metrics& metrics_;
  const Transport transport_;
  const SessionLimits limits_;
  const std::string peer_;
  const std::uint64_t id_;

  mutable std::mutex mu_;  // guards the ring and the counters below
  struct Slot {
    Message msg;
    Clock::time_point received{};
  };
  std::vector<Slot> ring_;
  Slot partial_;                    // a direct write cut short: written first, never dropped
  std::size_t partial_offset_ = 0;  // bytes of partial_ already sent
  std::size_t head_ = 0, size_ = 0;
  bool writing_ = false;
  bool batched_ = false;  // registered with a WriteBatch (its end flushes unless writing_)
  bool closing_ = false;
  std::uint64_t pending_dropped_ = 0, dropped_total_ = 0;
  Clock::time_point last_progress_{};

  std::vector<Message> batch_;    // strand only: the messages being written
  std::size_t batch_offset_ = 0;  // strand only: see first_offset()
  StrandTimer watchdog_;
  std::atomic<bool> closed_{false};
  std::atomic<bool> counted_{false};
  std::function<void(std::shared_ptr<Subscription>)> release_;  // strand only
};

}  // namespace pigstream::server
