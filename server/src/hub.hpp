// The server's registry: the subjects (each a Subject on its own strand), the
// subscriptions and the subscriber sessions, and the fan-out of subscriptions to subjects
// (a subscription is attached to every subject it wants, now and when one is created).
//
// Threads: every member is callable from any thread; the containers are guarded by one
// mutex that is never held while a subject processes a frame or a session writes.
// Subject commands are posted to the subject's strand, never run under the mutex.
#pragma once

#include "asio.hpp"
#include "metrics.hpp"
#include "session.hpp"
#include "state_store.hpp"
#include "subject.hpp"
#include "subscription.hpp"

#include "pigstream/core/model.hpp"
#include "pigstream/core/status.hpp"
#include "pigstream/protocol/control_api.hpp"
#include "pigstream/protocol/messages.hpp"

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace pigstream::server {

struct HubOptions {
  std::size_t max_subjects = 64;
  core::InputConvention input;                 // default input convention (--up-axis, --units)
  core::CalibrationLimits calibration_limits;  // new subjects' lock limits (--lock-*)
  StateStore* biofeedback_store = nullptr;     // --state-dir's NAME.biofeedback.json (outlives)
  std::size_t max_subscribers = 256;           // TCP + WebSocket (--max-subscribers)
  std::vector<std::string> allowed_subjects;   // --subjects; empty: any valid name
  std::chrono::seconds subject_expiry{0};      // --subject-expiry-s; 0: never
  std::int64_t max_frame_jump = core::Pipeline::kDefaultMaxFrameJump;  // --max-frame-jump
};

class Hub {
 public:
  // `store` and `metrics` outlive the Hub.
  Hub(asio::io_context& ioc, HubOptions options, StateStore& store, Metrics& metrics);

  Metrics& metrics() { return metrics_; }
  const HubOptions& options() const { return options_; }

  std::shared_ptr<Subject> find(std::string_view name) const;
  // Creates the subject if needed. InvalidArgument on a bad name or one not in --subjects,
  // ResourceExhausted past --max-subjects. `init`, when the subject is new, runs on its
  // strand before any subscription is attached (a restored calibration is the first one
  // they see).
  core::Result<std::shared_ptr<Subject>> get_or_create(std::string_view name, std::string_view why,
                                                       std::function<void(Subject&)> init = {});
  // Unregisters the subject and runs Subject::remove on its strand, then `done` there;
  // false (and `done` not called) when unknown.
  bool remove(std::string_view name, std::function<void(const core::Status&)> done = {},
              bool log = true);
  std::vector<std::shared_ptr<Subject>> subjects() const;
  std::vector<std::shared_ptr<SubscriberSession>> sessions() const;  // live ones

  // Registers a subscription (replacing and detaching `previous` if given); the subscriber
  // gets a calibration message for each subject it receives.
  std::shared_ptr<Subscription> subscribe(std::shared_ptr<SubscriberSession> session,
                                          const protocol::SubscribeRequest& req,
                                          const std::shared_ptr<Subscription>& previous);
  // Session strand, once connected: logs it, tracks it and gives it the default
  // subscription (all subjects, all parts) in `current`.
  void attach(const std::shared_ptr<SubscriberSession>& session,
              std::shared_ptr<Subscription>& current);
  // Session strand. One message from a subscriber: a subscribe request replaces
  // `current` and is answered {"type":"subscribed",...}; anything else gets an error.
  void subscriber_message(const std::shared_ptr<SubscriberSession>& session, std::string_view bytes,
                          std::shared_ptr<Subscription>& current);

  // Start-up, before the threads run: restores every calibration in the StateStore. A
  // file whose subject differs from its name is refused (logged), never loaded.
  void load_state();
  // Part of load_state: the biofeedback settings (hub_biofeedback.cpp).
  void load_biofeedback_state();
  // Start-up: removes idle subjects that were never configured (--subject-expiry-s),
  // checked every second until shutdown_sessions().
  void start_expiry();
  // Flushes and closes every subscriber session (and stops the expiry timer).
  void shutdown_sessions();

  // The site's subjects served by other servers and who serves ours (NATS leases,
  // nats_node.cpp) for GET /api/subjects. Set once at start-up, before the threads run;
  // the function is thread-safe. Unset: this server's subjects only.
  using SiteDirectory = std::function<std::vector<protocol::SubjectSummary>()>;
  void set_site_directory(SiteDirectory d) { site_ = std::move(d); }
  const SiteDirectory& site_directory() const { return site_; }

 private:
  void track(const std::shared_ptr<SubscriberSession>& session);
  // A session closed: its subscription ends and is detached from every subject now.
  void release(const std::shared_ptr<Subscription>& sub);
  void expire();

  asio::io_context& ioc_;
  const HubOptions options_;
  StateStore& store_;
  Metrics& metrics_;
  const SubjectEnv env_;
  SiteDirectory site_;

  mutable std::mutex mu_;  // guards the three containers below
  std::map<std::string, std::shared_ptr<Subject>, std::less<>> subjects_;
  std::vector<std::shared_ptr<Subscription>> subscriptions_;
  std::vector<std::weak_ptr<SubscriberSession>> sessions_;
  StrandTimer expiry_timer_;     // on its own strand
  bool expiry_stopped_ = false;  // that strand only
};

}  // namespace pigstream::server
