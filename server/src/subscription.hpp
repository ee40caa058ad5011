// One subscriber's choice of subjects and parts, shared by the Hub's registry and the
// subjects it is attached to. Immutable after creation except `cancelled` (atomic).
#pragma once

#include "asio.hpp"
#include "session.hpp"

#include "pigstream/protocol/messages.hpp"

#include <atomic>
#include <memory>
#include <string_view>

namespace pigstream::server {

struct Subscription {
  std::shared_ptr<SubscriberSession> session;
  protocol::SubscribeRequest req;
  bool default_parts = true;           // parts == all: shares the common encoding
  Clock::duration min_interval{0};     // from max_rate_hz
  std::atomic<bool> cancelled{false};  // replaced by a later subscribe message

  bool active() const { return !cancelled.load(std::memory_order_relaxed) && !session->closed(); }
  // Queues `msg` on the session unless this subscription has been cancelled by then
  // (SubscriberSession::cancel_then_enqueue orders the two). Thread-safe.
  void send(Message msg, Clock::time_point received = {}) const {
    session->enqueue(std::move(msg), received, &cancelled);
  }
  bool wants(std::string_view subject) const;
};

// The default parts (all kinematics, no bones): the one encoding most subscribers share.
inline const protocol::PartsFilter kAllParts{};

}  // namespace pigstream::server
