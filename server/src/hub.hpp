// The server's shared state: subjects (each a core::Pipeline on its own strand), the
// subscriptions, the metrics and the --state-dir files.
//
// Threads: ingest() runs on any I/O thread (decode there), then posts the frame to the
// subject's strand, which runs the pipeline, encodes the kinematics frame once and hands
// the shared bytes to each subscriber's queue (SubscriberSession::enqueue never blocks).
// Everything marked "strand only" is touched only on that subject's strand; the maps
// are guarded by one mutex that is never held while processing or writing.
#pragma once

#include "asio.hpp"
#include "metrics.hpp"
#include "session.hpp"

#include "pigstream/core/model.hpp"
#include "pigstream/core/pipeline.hpp"
#include "pigstream/protocol/messages.hpp"

#include <atomic>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace pigstream::server {

struct HubOptions {
  std::size_t max_subjects = 64;
  core::InputConvention input;                 // default input convention (--up-axis, --units)
  std::filesystem::path state_dir;             // empty: calibrations are not persisted
  core::CalibrationLimits calibration_limits;  // new subjects' lock limits (--lock-*)
};

// One subscriber's choice (immutable after creation except `cancelled`).
struct Subscription {
  std::shared_ptr<SubscriberSession> session;
  protocol::SubscribeRequest req;
  bool default_parts = true;           // parts == all: shares the common encoding
  Clock::duration min_interval{0};     // from max_rate_hz
  std::atomic<bool> cancelled{false};  // replaced by a later subscribe message

  bool active() const { return !cancelled.load(std::memory_order_relaxed) && !session->closed(); }
  bool wants(std::string_view subject) const;
};

class Subject {
 public:
  Subject(std::string subject_name, Strand strand_executor);

  const std::string name;
  const Strand strand;

  // ---- strand only
  core::Pipeline pipeline;
  std::optional<core::InputConvention> input;  // per-subject override of the default
  struct Entry {
    std::shared_ptr<Subscription> sub;
    Clock::time_point next_due{};
  };
  std::vector<Entry> entries;
  core::Kinematics k;
  std::vector<std::pair<const protocol::PartsFilter*, Message>> variants;  // per frame
  std::size_t last_encoded_size = 2048;

  // ---- any thread
  std::array<std::atomic<std::uint64_t>, kTransportCount> frames_in{};
  std::atomic<std::uint64_t> frames_out{0}, late{0}, lost{0}, invalid{0}, sequences{0};
  std::atomic<std::int64_t> pending{0};  // frames posted to the strand, not yet run
  std::atomic<std::uint8_t> state{0};    // core::State, mirrored after each change
  std::atomic<int> markers_subscribers{0};
  std::atomic<bool> removed{false};

  core::State current_state() const { return static_cast<core::State>(state.load()); }
};

class Hub {
 public:
  Hub(asio::io_context& ioc, HubOptions options, Metrics& metrics);

  Metrics& metrics() { return metrics_; }
  const HubOptions& options() const { return options_; }

  // Any thread. One marker message (a datagram or a line) received at `received`.
  void ingest(std::string_view bytes, Transport transport, Clock::time_point received);
  // Any thread. Counts a message rejected before decoding (e.g. too large) and logs it
  // (rate-limited to one line per second).
  void reject(protocol::ErrorKind kind, std::string_view source, std::string_view message);

  std::shared_ptr<Subject> find(std::string_view name) const;
  // Creates the subject if needed; fails past --max-subjects or on a bad name.
  core::Result<std::shared_ptr<Subject>> get_or_create(std::string_view name, std::string_view why);
  bool remove(std::string_view name);
  std::vector<std::shared_ptr<Subject>> subjects() const;

  // Any thread. Registers a subscription (replacing `previous` if given); the
  // subscriber gets a calibration message for each subject it receives.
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
  // Any thread. Remembers a connection for shutdown and queue-depth metrics.
  void track(const std::shared_ptr<SubscriberSession>& session);

  // ---- strand of `s`
  Message calibration_message(Subject& s) const;
  void announce_calibration(Subject& s);
  void mirror_state(Subject& s);
  // Writes the locked calibration to --state-dir atomically (temp file + rename).
  core::Status persist(Subject& s);
  void forget_state(std::string_view name);

  // Start-up, before the threads run: loads every locked calibration in --state-dir.
  void load_state();
  // Any thread: flush and close every subscriber session.
  void shutdown_sessions();

  void render_metrics(std::string& out) const;

 private:
  void process(const std::shared_ptr<Subject>& s, core::MarkerFrame& frame,
               Clock::time_point received, const Message& raw);
  void add_entry(Subject& s, const std::shared_ptr<Subscription>& sub, bool send_calibration);
  std::filesystem::path state_file(std::string_view name) const;
  void log_rejected(std::string_view source, std::string_view message);

  asio::io_context& ioc_;
  const HubOptions options_;
  Metrics& metrics_;

  mutable std::mutex mu_;  // guards the three containers below
  std::map<std::string, std::shared_ptr<Subject>, std::less<>> subjects_;
  std::vector<std::shared_ptr<Subscription>> subscriptions_;
  std::vector<std::weak_ptr<SubscriberSession>> sessions_;

  std::atomic<std::int64_t> last_reject_log_ns_{0};
  std::atomic<std::uint64_t> suppressed_rejects_{0};
};

bool same_parts(const protocol::PartsFilter& a, const protocol::PartsFilter& b);

}  // namespace pigstream::server
