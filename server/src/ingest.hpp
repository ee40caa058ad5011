// The ingest path shared by the UDP and TCP listeners: one marker message in, decoded on
// the receiving I/O thread, counted, and handed to its subject's strand (Subject::ingest):
// run there and then when the listener asks for it and the frame context has one thread
// (set_run_inline), otherwise posted. Bad input is counted by kind and logged at most once
// a second (the rest summed up). Thread-safe: any I/O thread calls it concurrently.
#pragma once

#include "asio.hpp"
#include "hub.hpp"
#include "limits.hpp"
#include "metrics.hpp"

#include "pigstream/protocol/messages.hpp"

#include <atomic>
#include <cstdint>
#include <string_view>

namespace pigstream::server {

// With --nats (NatsNode): the site's say on marker frames from UDP/TCP. Called on the
// listeners' I/O threads, concurrently; the gate counts and logs its refusals itself.
class SiteGate {
 public:
  virtual ~SiteGate() = default;
  // True: process the frame now (this server holds the subject's lease, or there is no site
  // to ask). False: the gate took the frame: kept until its lease claim completes (then
  // handed to Ingest::message again) or refused (another server holds the lease).
  virtual bool admit(std::string_view subject, std::string_view bytes, Transport transport,
                     Clock::time_point received) = 0;
  // An admitted frame, once posted to its subject: `bytes` as received.
  virtual void accepted(std::string_view subject, std::string_view bytes) = 0;
};

class Ingest {
 public:
  explicit Ingest(Hub& hub) : hub_(hub), metrics_(hub.metrics()) {}
  Metrics& metrics() { return metrics_; }

  // How a decoded frame reaches its subject's strand.
  enum class Handoff : std::uint8_t {
    Post,      // queued behind the strand's other work (any thread)
    Dispatch,  // run by the calling thread before message() returns when the strand is idle
               // and inline runs are on (else as Post); only from a frame-context thread
  };
  // One marker message (a datagram or a line) received at `received`. `expected_subject`
  // (NATS: the subject named by the NATS subject) when given must be the message's.
  void message(std::string_view bytes, Transport transport, Clock::time_point received,
               std::string_view expected_subject = {}, Handoff handoff = Handoff::Post);
  // Before the I/O threads run: whether Handoff::Dispatch may run a frame in the calling
  // handler. On only when the frame context has one thread: there the strand's work runs
  // on that thread anyway, so running it inline saves the queue round trip (and the
  // system calls the scheduler makes in between) without taking parallelism from anyone;
  // with more threads a post lets another thread run another subject meanwhile.
  void set_run_inline(bool on) { run_inline_ = on; }
  // Sets the gate for UDP/TCP frames (not owned; outlives the I/O threads). Before they run.
  void set_site_gate(SiteGate* gate) { site_ = gate; }
  // Counts a message rejected before decoding (e.g. too large) and logs it.
  void reject(protocol::ErrorKind kind, std::string_view source, std::string_view message);

 private:
  void log_rejected(std::string_view source, std::string_view message);

  Hub& hub_;
  Metrics& metrics_;
  SiteGate* site_ = nullptr;
  bool run_inline_ = false;
  LogLimiter reject_log_{std::chrono::seconds(1)};  // one rejection line a second
};

}  // namespace pigstream::server
