// The server's NATS side (--nats, docs/scaling.md), in three parts sharing one connection:
//  - publish: a subscription attached to every subject (like a TCP subscriber's) whose
//    session hands each kinematics and calibration message to a bounded queue; one
//    publisher thread sends them to pigstream.<token>.{kinematics,calibration}. A full
//    queue or a lost connection drops messages (counted), never the pipeline's time;
//  - ingest: pigstream.*.markers goes through Ingest like UDP/TCP, for the subjects whose
//    lease this server holds (messages with the Pigstream-Origin header are never ingested);
//  - the SiteGate for UDP/TCP frames: their subjects take the lease too (frames kept while
//    it is claimed, refused when another server holds it), and each accepted frame is
//    republished to pigstream.<token>.markers with Pigstream-Origin: <id>;
//  - site: a worker thread claims and renews subject leases (key-value bucket
//    "pigstream_leases", TTL --nats-lease-ttl-ms), writes locked calibrations to
//    "pigstream_calibrations" and biofeedback settings (targets, smoothing, gaps) to
//    "pigstream_biofeedback" (the NatsSiteStores' queues), restores both when it takes a
//    subject (before its first frame) and keeps the site directory for GET /api/subjects. With
//    --nats-record, the JetStream stream PIGSTREAM keeps pigstream.*.markers and
//    pigstream.*.kinematics.
// libnats reconnects by itself. Construct and start() before the server's threads run;
// stop() (or the destructor) before the Hub goes. Thread-safe otherwise.
#pragma once

#include "asio.hpp"
#include "hub.hpp"
#include "ingest.hpp"
#include "nats_store.hpp"

#include "pigstream/server/server.hpp"

#include <memory>

namespace pigstream::server {

class NatsNode {
 public:
  NatsNode(const Options::Nats& options, std::string default_id, Hub& hub, Ingest& ingest,
           asio::io_context& session_context, NatsSiteStore& calibrations,
           NatsSiteStore& biofeedback);
  ~NatsNode();
  NatsNode(const NatsNode&) = delete;
  NatsNode& operator=(const NatsNode&) = delete;

  // Connects (or keeps retrying in the background when NATS is not up yet: not an error),
  // creates the buckets, subscribes and starts the threads. An error only for bad options.
  core::Status start();
  // Releases this server's leases (so another takes them at once), stops the threads.
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pigstream::server
