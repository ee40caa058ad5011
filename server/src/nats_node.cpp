#include "nats_node.hpp"

#include "pigstream/protocol/nats_subjects.hpp"
#include "pigstream/protocol/targets.hpp"

#include <nats/nats.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include <unistd.h>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <set>
#include <thread>

namespace pigstream::server {

namespace {

constexpr const char* kLeaseBucket = "pigstream_leases";
constexpr const char* kCalibrationBucket = "pigstream_calibrations";
constexpr const char* kBiofeedbackBucket = "pigstream_biofeedback";
constexpr const char* kRecordStream = "PIGSTREAM";

std::string text(natsStatus s) { return natsStatus_GetText(s); }

// The lease value: who serves the subject and in which state (for the site directory).
std::string lease_value(std::string_view id, core::State state) {
  return nlohmann::json{{"server", id}, {"state", core::name(state)}}.dump();
}

struct LeaseValue {
  std::string server;
  core::State state = core::State::Uncalibrated;
};

std::optional<LeaseValue> parse_lease(std::string_view bytes) {
  const auto j = nlohmann::json::parse(bytes, nullptr, false);
  if (!j.is_object() || !j.contains("server") || !j["server"].is_string()) return std::nullopt;
  LeaseValue v;
  v.server = j["server"].get<std::string>();
  if (j.contains("state") && j["state"].is_string()) {
    const auto s = j["state"].get<std::string>();
    for (auto st : {core::State::Uncalibrated, core::State::Calibrating, core::State::Tracking}) {
      if (s == core::name(st)) v.state = st;
    }
  }
  return v;
}

}  // namespace

// ------------------------------------------------------------------ implementation

struct NatsNode::Impl final : SiteGate {
  Impl(const Options::Nats& o, std::string default_id, Hub& h, Ingest& i, asio::io_context& ctx,
       NatsSiteStore& cal, NatsSiteStore& bio)
      : options(o),
        id(o.id.empty() ? std::move(default_id) : o.id),
        hub(h),
        ingest(i),
        metrics(h.metrics()),
        session_context(ctx),
        calibration_store(cal),
        biofeedback_store(bio),
        lease_ttl(std::chrono::milliseconds(o.lease_ttl_ms)) {}

  const Options::Nats options;
  const std::string id;
  Hub& hub;
  Ingest& ingest;
  Metrics& metrics;
  asio::io_context& session_context;
  NatsSiteStore& calibration_store;
  NatsSiteStore& biofeedback_store;
  const std::chrono::milliseconds lease_ttl;

  natsOptions* opts = nullptr;
  natsConnection* nc = nullptr;
  natsSubscription* markers_sub = nullptr;
  std::shared_ptr<SubscriberSession> session;
  std::shared_ptr<Subscription> subscription;

  // ---- publisher (any thread pushes, the publisher thread pops)
  struct Outgoing {
    Message msg;
    protocol::NatsStream stream;
    std::string subject;  // Markers only (republished UDP/TCP frames)
  };
  std::mutex pub_mu;
  std::condition_variable pub_cv;
  std::deque<Outgoing> pub_queue;
  bool stopping = false;  // guarded by pub_mu (publisher) and work_mu (worker)
  std::thread publisher;

  // ---- site (the worker thread; the NATS callback thread asks for claims)
  std::mutex work_mu;
  std::condition_variable work_cv;
  std::set<std::string> claims_wanted;                    // guarded by work_mu
  std::map<std::string, Clock::time_point> last_attempt;  // worker only
  mutable std::mutex owned_mu;
  std::map<std::string, std::uint64_t, std::less<>> owned;  // subject -> lease revision
  std::vector<protocol::SubjectSummary> directory;          // guarded by owned_mu
  jsCtx* js = nullptr;                                      // worker only (after setup)
  kvStore* leases = nullptr;
  kvStore* calibrations = nullptr;
  kvStore* biofeedback = nullptr;
  std::thread worker;
  std::atomic<std::int64_t> last_error_log_ns{0};
  std::atomic<bool> site_ready{false};  // the buckets are there (setup() done)
  std::map<std::string, std::string, std::less<>> held_elsewhere;  // guarded by owned_mu
  struct PendingFrame {  // a UDP/TCP frame kept while its subject's lease is claimed
    std::string bytes;
    Transport transport;
    Clock::time_point received;
  };
  std::map<std::string, std::vector<PendingFrame>, std::less<>> pending_frames;  // owned_mu
  std::size_t pending_total = 0;  // frames in pending_frames; guarded by owned_mu
  std::atomic<std::int64_t> last_refusal_log_ns{0};
  std::atomic<std::uint64_t> suppressed_refusals{0};

  bool connected() const { return nc && natsConnection_Status(nc) == NATS_CONN_STATUS_CONNECTED; }

  void log_error(const std::string& what) {
    const std::int64_t now = Clock::now().time_since_epoch().count();
    std::int64_t last = last_error_log_ns.load();
    if (now - last >= 1'000'000'000 && last_error_log_ns.compare_exchange_strong(last, now)) {
      spdlog::warn("nats: {}", what);
    } else {
      spdlog::debug("nats: {}", what);
    }
  }

  // ---- publish
  void push(Message msg, protocol::NatsStream stream, std::string subject = {}) {
    bool wake = false;
    {
      std::lock_guard lock(pub_mu);
      if (pub_queue.size() >= options.queue_length) {
        metrics.nats_dropped_queue_full.fetch_add(1, std::memory_order_relaxed);
        return;
      }
      wake = pub_queue.empty();
      pub_queue.push_back({std::move(msg), stream, std::move(subject)});
    }
    if (wake) pub_cv.notify_one();
  }

  void run_publisher() {
    std::deque<Outgoing> batch;
    // Per NatsStream: subject -> NATS subject.
    std::map<std::string, std::string, std::less<>> names[4];
    for (;;) {
      {
        std::unique_lock lock(pub_mu);
        pub_cv.wait(lock, [&] { return stopping || !pub_queue.empty(); });
        if (stopping && pub_queue.empty()) return;
        batch.swap(pub_queue);
      }
      for (auto& o : batch) {
        // Frames during an outage are dropped, not buffered for a late burst.
        if (!connected()) {
          metrics.nats_dropped_disconnected.fetch_add(1, std::memory_order_relaxed);
          continue;
        }
        std::string_view subject = o.subject;
        if (o.stream != protocol::NatsStream::Markers) {
          const auto head = protocol::message_head(*o.msg);
          if (!head) continue;
          subject = head->subject;
        }
        auto& cache = names[static_cast<int>(o.stream)];
        auto it = cache.find(subject);
        if (it == cache.end()) {
          it = cache.emplace(std::string(subject), protocol::nats_subject(subject, o.stream)).first;
        }
        const natsStatus s = o.stream == protocol::NatsStream::Markers
                                 ? publish_republished(it->second, *o.msg)
                                 : natsConnection_Publish(nc, it->second.c_str(), o.msg->data(),
                                                          static_cast<int>(o.msg->size()));
        if (s == NATS_OK) {
          metrics.nats_published.fetch_add(1, std::memory_order_relaxed);
        } else {
          metrics.nats_dropped_error.fetch_add(1, std::memory_order_relaxed);
          log_error("publish failed: " + text(s));
        }
      }
      batch.clear();
    }
  }

  // A UDP/TCP marker frame on pigstream.<token>.markers, marked with our id so that no
  // server (this one included) ingests it again.
  natsStatus publish_republished(const std::string& nats_subject, const std::string& bytes) {
    natsMsg* m = nullptr;
    natsStatus s = natsMsg_Create(&m, nats_subject.c_str(), nullptr, bytes.data(),
                                  static_cast<int>(bytes.size()));
    if (s == NATS_OK) s = natsMsgHeader_Set(m, protocol::kNatsOriginHeader, id.c_str());
    if (s == NATS_OK) s = natsConnection_PublishMsg(nc, m);
    natsMsg_Destroy(m);
    return s;
  }

  // ---- UDP/TCP frames (SiteGate; the listeners' I/O threads, and the worker's flush)
  // A subject fed over UDP/TCP takes the site lease like a NATS-fed one. Until its claim
  // completes its frames are kept (at most kMaxPendingFrames), then processed in order when
  // the claim succeeds, refused when another server holds the lease.
  static constexpr std::size_t kMaxPendingFrames = 4096;  // all subjects together
  static thread_local bool flushing;  // the worker, handing kept frames to Ingest

  bool admit(std::string_view subject, std::string_view bytes, Transport transport,
             Clock::time_point received) override {
    if (flushing) return true;
    std::string holder;
    {
      std::lock_guard lock(owned_mu);
      auto pending = pending_frames.find(subject);
      if (pending == pending_frames.end() && owned.find(subject) != owned.end()) return true;
      // No site to ask (NATS down, or JetStream not ready yet): served locally as without
      // --nats; the lease is claimed once the site answers.
      const bool site = site_ready.load(std::memory_order_acquire) && connected();
      if (!site && pending == pending_frames.end()) {
        want_claim(std::string(subject));
        return true;
      }
      if (auto it = held_elsewhere.find(subject); it != held_elsewhere.end()) {
        holder = it->second;
      } else {
        if (pending == pending_frames.end())
          pending = pending_frames.emplace(std::string(subject), std::vector<PendingFrame>{}).first;
        if (pending_total < kMaxPendingFrames) {
          ++pending_total;
          pending->second.push_back({std::string(bytes), transport, received});
          want_claim(std::string(subject));
          return false;
        }
      }
    }
    want_claim(std::string(subject));
    refused(subject, transport, 1, holder);
    return false;
  }

  // Counts `n` refused UDP/TCP frames; one log line a second at most.
  void refused(std::string_view subject, Transport transport, std::uint64_t n,
               const std::string& holder) {
    metrics.nats_local_frames_refused.fetch_add(n, std::memory_order_relaxed);
    const std::int64_t now = Clock::now().time_since_epoch().count();
    std::int64_t last = last_refusal_log_ns.load();
    if (now - last >= 1'000'000'000 && last_refusal_log_ns.compare_exchange_strong(last, now)) {
      const std::uint64_t more = suppressed_refusals.exchange(0);
      spdlog::warn(
          "nats: subject {}: {} {} frame(s) refused: {} ({} more refused in the last second, "
          "pigstream_nats_local_frames_refused_total)",
          subject, n, name(transport),
          holder.empty() ? "its lease claim is pending" : "its lease is held by " + holder, more);
    } else {
      suppressed_refusals.fetch_add(n, std::memory_order_relaxed);
    }
  }

  // After a claim attempt (worker): the kept frames go to the pipeline in order (lease
  // ours) or are refused (another server's). Frames arriving meanwhile join the queue, so
  // the order holds until the queue is gone.
  void settle_pending(const std::string& subject) {
    for (;;) {
      std::vector<PendingFrame> frames;
      std::string holder;
      bool ours = false;
      {
        std::lock_guard lock(owned_mu);
        auto it = pending_frames.find(subject);
        if (it == pending_frames.end()) return;
        ours = owned.find(subject) != owned.end();
        if (auto h = held_elsewhere.find(subject); h != held_elsewhere.end()) holder = h->second;
        if (!ours && holder.empty()) return;  // claim not decided: keep them
        if (it->second.empty()) {
          pending_frames.erase(it);
          return;
        }
        frames.swap(it->second);
        pending_total -= frames.size();
      }
      if (!ours) {
        refused(subject, frames.front().transport, frames.size(), holder);
        continue;
      }
      flushing = true;  // admit() lets these through
      for (auto& f : frames) ingest.message(f.bytes, f.transport, f.received);
      flushing = false;
    }
  }

  void accepted(std::string_view subject, std::string_view bytes) override {
    push(std::make_shared<const std::string>(bytes), protocol::NatsStream::Markers,
         std::string(subject));
  }

  // ---- ingest (libnats's delivery thread)
  static void on_markers(natsConnection*, natsSubscription*, natsMsg* m, void* closure) {
    auto* self = static_cast<Impl*>(closure);
    const auto received = Clock::now();
    const auto route = protocol::parse_nats_subject(natsMsg_GetSubject(m));
    const char* origin = nullptr;
    if (natsMsgHeader_Get(m, protocol::kNatsOriginHeader, &origin) == NATS_OK) {
      // A frame some server received over UDP/TCP and processed already: recording only.
    } else if (!route || route->stream != protocol::NatsStream::Markers) {
      self->ingest.reject(protocol::ErrorKind::BadSubject, "nats",
                          std::string("bad NATS subject ") + natsMsg_GetSubject(m));
    } else if (!self->owns(route->subject_name)) {
      self->metrics.nats_frames_not_owned.fetch_add(1, std::memory_order_relaxed);
      self->want_claim(route->subject_name);
    } else {
      self->ingest.message(
          std::string_view(natsMsg_GetData(m), static_cast<std::size_t>(natsMsg_GetDataLength(m))),
          Transport::Nats, received, route->subject_name);
    }
    natsMsg_Destroy(m);
  }

  bool owns(std::string_view subject) const {
    std::lock_guard lock(owned_mu);
    return owned.find(subject) != owned.end();
  }

  void want_claim(const std::string& subject) {
    std::lock_guard lock(work_mu);
    claims_wanted.insert(subject);
  }

  // ---- site (worker thread)
  bool setup() {
    if (js) return true;
    if (!connected()) return false;
    jsOptions jo;
    jsOptions_Init(&jo);
    jo.Wait = 2000;
    jsCtx* ctx = nullptr;
    if (natsStatus s = natsConnection_JetStream(&ctx, nc, &jo); s != NATS_OK) {
      log_error("JetStream: " + text(s));
      return false;
    }
    auto bucket = [&](const char* name, std::int64_t ttl_ms, kvStore** out) {
      kvConfig cfg;
      kvConfig_Init(&cfg);
      cfg.Bucket = name;
      cfg.History = 1;
      cfg.TTL = ttl_ms * 1'000'000;  // nanoseconds (JetStream MaxAge)
      natsStatus s = js_CreateKeyValue(out, ctx, &cfg);
      std::string why;
      if (s != NATS_OK) {
        why = nats_GetLastError(nullptr);
        s = js_KeyValue(out, ctx, name);  // made by another server with other options
      }
      if (s != NATS_OK) log_error(std::string("key-value bucket ") + name + ": " + why);
      return s == NATS_OK;
    };
    if (!bucket(kLeaseBucket, lease_ttl.count(), &leases) ||
        !bucket(kCalibrationBucket, 0, &calibrations) ||
        !bucket(kBiofeedbackBucket, 0, &biofeedback)) {
      for (kvStore** kv : {&leases, &calibrations, &biofeedback}) {
        if (*kv) kvStore_Destroy(*kv);
        *kv = nullptr;
      }
      jsCtx_Destroy(ctx);
      return false;
    }
    if (options.record) setup_record(ctx);
    js = ctx;
    site_ready.store(true, std::memory_order_release);
    spdlog::info("nats: JetStream ready (buckets {}, {}, {}; lease ttl {} ms{})", kLeaseBucket,
                 kCalibrationBucket, kBiofeedbackBucket, lease_ttl.count(),
                 options.record ? ", recording" : "");
    return true;
  }

  void setup_record(jsCtx* ctx) {
    // One subject filter (a consumer's filter must be a subset of one of them): every
    // pigstream.<token>.<markers|kinematics|calibration>.
    const char* subjects[] = {"pigstream.*.*"};
    jsStreamConfig sc;
    jsStreamConfig_Init(&sc);
    sc.Name = kRecordStream;
    sc.Subjects = subjects;
    sc.SubjectsLen = 1;
    sc.Storage = js_FileStorage;
    if (options.record_max_age_s > 0)
      sc.MaxAge = static_cast<std::int64_t>(options.record_max_age_s) * 1'000'000'000;
    if (options.record_max_bytes > 0)
      sc.MaxBytes = static_cast<std::int64_t>(options.record_max_bytes);
    jsErrCode jerr = static_cast<jsErrCode>(0);
    jsStreamInfo* si = nullptr;
    natsStatus s = js_AddStream(&si, ctx, &sc, nullptr, &jerr);
    if (s != NATS_OK) s = js_UpdateStream(&si, ctx, &sc, nullptr, &jerr);
    if (si) jsStreamInfo_Destroy(si);
    if (s != NATS_OK) {
      spdlog::error("nats: recording stream {}: {} ({})", kRecordStream, text(s),
                    static_cast<int>(jerr));
    }
  }

  // Claims `subject`: a new lease, or our own from a previous run (same id).
  std::optional<std::uint64_t> claim(const std::string& subject, core::State state) {
    const std::string key = protocol::nats_token(subject);
    const std::string value = lease_value(id, state);
    std::uint64_t rev = 0;
    if (kvStore_Create(&rev, leases, key.c_str(), value.data(), static_cast<int>(value.size())) ==
        NATS_OK) {
      return rev;
    }
    kvEntry* e = nullptr;
    if (kvStore_Get(&e, leases, key.c_str()) != NATS_OK) return std::nullopt;
    const auto held = parse_lease(std::string_view(static_cast<const char*>(kvEntry_Value(e)),
                                                   static_cast<std::size_t>(kvEntry_ValueLen(e))));
    const std::uint64_t last = kvEntry_Revision(e);
    kvEntry_Destroy(e);
    if (!held || held->server != id) {
      if (held) {
        std::lock_guard lock(owned_mu);
        held_elsewhere[subject] = held->server;
      }
      return std::nullopt;
    }
    if (kvStore_Update(&rev, leases, key.c_str(), value.data(), static_cast<int>(value.size()),
                       last) == NATS_OK) {
      return rev;
    }
    return std::nullopt;
  }

  void take_over(const std::string& subject) {
    auto s = hub.find(subject);
    const core::State state = s ? s->state() : core::State::Uncalibrated;
    const auto rev = claim(subject, state);
    if (!rev) return;
    // The site's calibration and biofeedback settings first, so the first frame we process
    // runs calibrated, with the targets the previous server evaluated.
    const std::string key = protocol::nats_token(subject);
    std::optional<core::Calibration> cal;
    std::optional<core::InputConvention> input;
    if (auto bytes = value_of(calibrations, key)) {
      auto decoded = protocol::decode_calibration_state(*bytes, nullptr, &input);
      if (decoded.ok()) {
        cal = std::move(*decoded);
      } else {
        spdlog::error("nats: subject {}: calibration in {} ignored: {}", subject,
                      kCalibrationBucket, decoded.status().message());
      }
    }
    std::optional<protocol::BiofeedbackState> feedback;
    if (auto bytes = value_of(biofeedback, key)) {
      auto decoded = protocol::decode_biofeedback_state(*bytes);
      if (decoded.ok()) {
        feedback = std::move(*decoded);
      } else {
        spdlog::error("nats: subject {}: biofeedback settings in {} ignored: {}", subject,
                      kBiofeedbackBucket, decoded.status().message());
      }
    }
    auto restore = [cal, input, feedback](Subject& subj) {
      if (cal) {
        if (auto st = subj.restore(*cal, input); !st.ok()) {
          spdlog::error("subject {}: site calibration refused: {}", subj.name(), st.message());
        }
      }
      if (feedback) {
        if (auto st = subj.restore_biofeedback(*feedback); !st.ok()) {
          spdlog::error("subject {}: site biofeedback settings refused: {}", subj.name(),
                        st.message());
        }
      }
    };
    if (s) {
      asio::post(s->strand(), [s, restore] { restore(*s); });
    } else {
      auto created = hub.get_or_create(subject, "nats lease", restore);
      if (!created.ok()) {
        spdlog::warn("nats: subject {}: {}", subject, created.status().message());
        release(subject, *rev);
        std::lock_guard lock(owned_mu);  // its kept frames: refused like the rest (limit)
        if (auto it = pending_frames.find(subject); it != pending_frames.end()) {
          metrics.dropped_limit.fetch_add(it->second.size(), std::memory_order_relaxed);
          pending_total -= it->second.size();
          pending_frames.erase(it);
        }
        return;
      }
    }
    {
      std::lock_guard lock(owned_mu);
      owned[subject] = *rev;
      held_elsewhere.erase(subject);
      metrics.nats_leases.store(static_cast<std::int64_t>(owned.size()));
    }
    spdlog::info("nats: subject {}: lease taken by {} ({}, {})", subject, id,
                 cal ? "calibration from the site" : "no calibration on the site",
                 feedback ? std::to_string(feedback->targets.size()) + " target(s) from the site"
                          : "no biofeedback settings on the site");
  }

  // The value under `key` in `bucket`; nullopt when there is none (or NATS did not answer).
  static std::optional<std::string> value_of(kvStore* bucket, const std::string& key) {
    kvEntry* e = nullptr;
    if (kvStore_Get(&e, bucket, key.c_str()) != NATS_OK) return std::nullopt;
    std::string bytes(static_cast<const char*>(kvEntry_Value(e)),
                      static_cast<std::size_t>(kvEntry_ValueLen(e)));
    kvEntry_Destroy(e);
    return bytes;
  }

  void release(const std::string& subject, std::uint64_t rev) {
    const std::string key = protocol::nats_token(subject);
    kvEntry* e = nullptr;
    if (kvStore_Get(&e, leases, key.c_str()) == NATS_OK) {
      const bool ours = kvEntry_Revision(e) == rev;
      kvEntry_Destroy(e);
      if (ours) kvStore_Delete(leases, key.c_str());
    }
  }

  void renew() {
    std::map<std::string, std::uint64_t, std::less<>> mine;
    {
      std::lock_guard lock(owned_mu);
      mine = owned;
    }
    for (auto& [subject, rev] : mine) {
      auto s = hub.find(subject);
      const std::string value = lease_value(id, s ? s->state() : core::State::Uncalibrated);
      const std::string key = protocol::nats_token(subject);
      std::uint64_t next = 0;
      natsStatus st = kvStore_Update(&next, leases, key.c_str(), value.data(),
                                     static_cast<int>(value.size()), rev);
      if (st != NATS_OK && connected() && st != NATS_TIMEOUT) {
        // Expired (e.g. after an outage) or taken: take it again if still free.
        if (auto again = claim(subject, s ? s->state() : core::State::Uncalibrated)) {
          next = *again;
          st = NATS_OK;
        } else {
          std::lock_guard lock(owned_mu);
          owned.erase(subject);
          metrics.nats_leases.store(static_cast<std::int64_t>(owned.size()));
          spdlog::warn("nats: subject {}: lease lost (another server serves it now)", subject);
          continue;
        }
      }
      if (st == NATS_OK) {
        std::lock_guard lock(owned_mu);
        if (auto it = owned.find(subject); it != owned.end()) it->second = next;
      } else {
        log_error("lease renewal of " + subject + ": " + text(st));
      }
    }
  }

  void refresh_directory() {
    std::vector<protocol::SubjectSummary> site;
    kvKeysList keys;
    if (kvStore_Keys(&keys, leases, nullptr) == NATS_OK) {
      for (int i = 0; i < keys.Count; ++i) {
        kvEntry* e = nullptr;
        if (kvStore_Get(&e, leases, keys.Keys[i]) != NATS_OK) continue;
        auto held = parse_lease(std::string_view(static_cast<const char*>(kvEntry_Value(e)),
                                                 static_cast<std::size_t>(kvEntry_ValueLen(e))));
        auto name = protocol::subject_from_token(keys.Keys[i]);
        kvEntry_Destroy(e);
        if (held && name) site.push_back({std::move(*name), held->state, std::move(held->server)});
      }
      kvKeysList_Destroy(&keys);
    }
    std::lock_guard lock(owned_mu);
    directory = std::move(site);
  }

  // The stores' queued changes, written to their buckets (worker; stop()).
  void write_pending() {
    write_pending(calibration_store, calibrations, kCalibrationBucket, "calibration");
    write_pending(biofeedback_store, biofeedback, kBiofeedbackBucket, "biofeedback settings");
  }
  static void write_pending(NatsSiteStore& store, kvStore* bucket, const char* bucket_name,
                            const char* what) {
    for (auto& [subject, bytes] : store.take_pending()) {
      const std::string key = protocol::nats_token(subject);
      natsStatus s = NATS_OK;
      if (bytes) {
        std::uint64_t rev = 0;
        s = kvStore_Put(&rev, bucket, key.c_str(), bytes->data(), static_cast<int>(bytes->size()));
      } else {
        s = kvStore_Delete(bucket, key.c_str());
      }
      if (s != NATS_OK) {
        spdlog::error("nats: subject {}: {} not written to {}: {}", subject, what, bucket_name,
                      text(s));
      }
    }
  }

  void run_worker() {
    const auto tick = std::chrono::milliseconds(50);
    const auto renew_every = lease_ttl / 3;
    const auto retry_claim = std::max<Clock::duration>(lease_ttl / 10, tick);
    Clock::time_point next_renew{};
    for (;;) {
      std::set<std::string> wanted;
      {
        std::unique_lock lock(work_mu);
        work_cv.wait_for(lock, tick, [&] { return stopping; });
        if (stopping) return;
        wanted.swap(claims_wanted);
      }
      {
        std::lock_guard lock(owned_mu);  // kept frames whose claim is not decided yet
        for (const auto& [subject, frames] : pending_frames) wanted.insert(subject);
      }
      if (!setup()) continue;
      const auto now = Clock::now();
      write_pending();
      for (const auto& subject : wanted) {
        if (owns(subject)) continue;
        auto& last = last_attempt[subject];
        if (now - last < retry_claim) continue;
        last = now;
        take_over(subject);
      }
      for (const auto& subject : wanted) settle_pending(subject);
      if (now >= next_renew) {
        next_renew = now + renew_every;
        renew();
        refresh_directory();
      }
    }
  }

  std::vector<protocol::SubjectSummary> site_directory() const {
    std::lock_guard lock(owned_mu);
    return directory;
  }

  // ---- connection events (libnats's threads)
  static void on_connected(natsConnection*, void* closure) {
    auto* self = static_cast<Impl*>(closure);
    self->metrics.nats_connected.store(1);
    spdlog::info("nats: connected to {}", self->options.url);
  }
  static void on_disconnected(natsConnection*, void* closure) {
    auto* self = static_cast<Impl*>(closure);
    self->metrics.nats_connected.store(0);
    spdlog::warn("nats: disconnected from {}, reconnecting", self->options.url);
  }
};

thread_local bool NatsNode::Impl::flushing = false;

// ------------------------------------------------------------------ the publishing session

namespace {

// The subscriber whose "socket" is the NATS publisher queue: writes complete at once.
class NatsSession final : public SubscriberSession {
 public:
  NatsSession(Strand strand, Metrics& metrics, std::size_t queue, std::string peer,
              std::function<void(Message, protocol::NatsStream)> push)
      : SubscriberSession(std::move(strand), metrics, Transport::Nats,
                          SessionLimits{queue, std::chrono::hours(24)}, std::move(peer)),
        push_(std::move(push)) {}

 protected:
  void do_write(const std::vector<Message>& batch) override {
    for (const Message& m : batch) {
      const auto head = protocol::message_head(*m);
      if (!head) continue;  // {"type":"dropped"} notices: counted in /metrics already
      if (head->type == "kinematics") {
        push_(m, protocol::NatsStream::Kinematics);
      } else if (head->type == "calibration") {
        push_(m, protocol::NatsStream::Calibration);
      } else if (head->type == "targets") {
        push_(m, protocol::NatsStream::Targets);
      }
    }
    asio::post(strand_, [self = shared_from_this(), this] { write_done({}); });
  }
  std::size_t max_batch() const override { return 256; }
  void do_close(bool) override {}

 private:
  std::function<void(Message, protocol::NatsStream)> push_;
};

}  // namespace

// ------------------------------------------------------------------ NatsNode

NatsNode::NatsNode(const Options::Nats& options, std::string default_id, Hub& hub, Ingest& ingest,
                   asio::io_context& session_context, NatsSiteStore& calibrations,
                   NatsSiteStore& biofeedback)
    : impl_(std::make_unique<Impl>(options, std::move(default_id), hub, ingest, session_context,
                                   calibrations, biofeedback)) {}

NatsNode::~NatsNode() { stop(); }

core::Status NatsNode::start() {
  Impl& m = *impl_;
  natsStatus s = natsOptions_Create(&m.opts);
  if (s == NATS_OK) s = natsOptions_SetURL(m.opts, m.options.url.c_str());
  if (s == NATS_OK) s = natsOptions_SetName(m.opts, ("pigstream-server " + m.id).c_str());
  if (s == NATS_OK) s = natsOptions_SetMaxReconnect(m.opts, -1);
  if (s == NATS_OK) s = natsOptions_SetReconnectWait(m.opts, 250);
  if (s == NATS_OK) s = natsOptions_SetTimeout(m.opts, 2000);
  if (s == NATS_OK) s = natsOptions_SetPingInterval(m.opts, 1000);
  if (s == NATS_OK) s = natsOptions_SetRetryOnFailedConnect(m.opts, true, &Impl::on_connected, &m);
  if (s == NATS_OK) s = natsOptions_SetReconnectedCB(m.opts, &Impl::on_connected, &m);
  if (s == NATS_OK) s = natsOptions_SetDisconnectedCB(m.opts, &Impl::on_disconnected, &m);
  if (s != NATS_OK) return core::Status::Error("--nats: " + text(s));
  s = natsConnection_Connect(&m.nc, m.opts);
  if (s == NATS_OK) {
    m.metrics.nats_connected.store(1);
    spdlog::info("nats: connected to {} as {}", m.options.url, m.id);
  } else if (s == NATS_NOT_YET_CONNECTED) {
    spdlog::warn("nats: {} not reachable yet, connecting in the background", m.options.url);
  } else {
    return core::Status::Error("--nats " + m.options.url + ": " + text(s));
  }
  s = natsConnection_Subscribe(&m.markers_sub, m.nc, "pigstream.*.markers", &Impl::on_markers, &m);
  if (s != NATS_OK) return core::Status::Error("--nats: subscribe: " + text(s));
  natsSubscription_SetPendingLimits(m.markers_sub, 1 << 16, 64 << 20);

  m.publisher = std::thread([&m] { m.run_publisher(); });
  m.worker = std::thread([&m] { m.run_worker(); });
  m.session = std::make_shared<NatsSession>(
      asio::make_strand(m.session_context.get_executor()), m.metrics, m.options.queue_length,
      m.options.url, [&m](Message msg, protocol::NatsStream st) { m.push(std::move(msg), st); });
  m.subscription = m.hub.subscribe(m.session, protocol::SubscribeRequest{}, nullptr);
  m.hub.set_site_directory([&m] { return m.site_directory(); });
  m.ingest.set_site_gate(&m);
  return core::Status::Ok();
}

void NatsNode::stop() {
  Impl& m = *impl_;
  if (m.subscription) {
    m.subscription->cancelled.store(true);
    m.subscription.reset();
  }
  if (m.session) m.session->shutdown();
  {
    std::lock_guard a(m.work_mu);
    std::lock_guard b(m.pub_mu);
    m.stopping = true;
  }
  m.work_cv.notify_all();
  m.pub_cv.notify_all();
  if (m.worker.joinable()) m.worker.join();
  if (m.publisher.joinable()) m.publisher.join();
  if (m.markers_sub) {
    natsSubscription_Unsubscribe(m.markers_sub);
    natsSubscription_Destroy(m.markers_sub);
    m.markers_sub = nullptr;
  }
  if (m.leases) {
    // Let another server take our subjects at once instead of after the TTL.
    if (m.connected()) {
      m.write_pending();
      std::lock_guard lock(m.owned_mu);
      for (auto& [subject, rev] : m.owned) m.release(subject, rev);
      m.owned.clear();
    }
    kvStore_Destroy(m.leases);
    m.leases = nullptr;
  }
  for (kvStore** kv : {&m.calibrations, &m.biofeedback}) {
    if (*kv) kvStore_Destroy(*kv);
    *kv = nullptr;
  }
  if (m.js) jsCtx_Destroy(m.js);
  m.js = nullptr;
  if (m.nc) {
    natsConnection_Close(m.nc);
    natsConnection_Destroy(m.nc);
    m.nc = nullptr;
  }
  if (m.opts) {
    natsOptions_Destroy(m.opts);
    m.opts = nullptr;
    nats_Close();  // libnats's threads and memory (one NatsNode per process)
  }
  m.metrics.nats_connected.store(0);
}

}  // namespace pigstream::server
