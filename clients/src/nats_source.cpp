#include "pigstream/clients/nats_source.hpp"

#include "pigstream/protocol/messages.hpp"
#include "pigstream/protocol/nats_subjects.hpp"

#include <nats/nats.h>

#include <algorithm>
#include <cstdlib>

namespace pigstream::clients {

namespace {

std::string text(natsStatus s) { return natsStatus_GetText(s); }

// One connection and one subscription (core NATS or a JetStream ordered push consumer),
// destroyed together.
struct NatsReader {
  natsOptions* opts = nullptr;
  natsConnection* nc = nullptr;
  jsCtx* js = nullptr;
  natsSubscription* sub = nullptr;

  ~NatsReader() {
    if (sub) natsSubscription_Destroy(sub);
    if (js) jsCtx_Destroy(js);
    if (nc) {
      natsConnection_Close(nc);
      natsConnection_Destroy(nc);
    }
    if (opts) natsOptions_Destroy(opts);
  }

  core::Status open(const std::string& url, const std::string& filter, bool from_start) {
    // libnats's threads and memory are released at exit (after every reader is gone).
    static const bool closed_at_exit = std::atexit([] { nats_Close(); }) == 0;
    (void)closed_at_exit;
    natsStatus s = natsOptions_Create(&opts);
    if (s == NATS_OK) s = natsOptions_SetURL(opts, url.c_str());
    if (s == NATS_OK) s = natsOptions_SetMaxReconnect(opts, -1);
    if (s == NATS_OK) s = natsOptions_SetReconnectWait(opts, 250);
    if (s == NATS_OK) s = natsConnection_Connect(&nc, opts);
    if (s != NATS_OK) return core::Status::Error(url + ": " + text(s));
    if (!from_start) {
      s = natsConnection_SubscribeSync(&sub, nc, filter.c_str());
      if (s == NATS_OK) s = natsSubscription_SetPendingLimits(sub, -1, -1);
      return s == NATS_OK ? core::Status::Ok()
                          : core::Status::Error(url + ": subscribe " + filter + ": " + text(s));
    }
    s = natsConnection_JetStream(&js, nc, nullptr);
    if (s != NATS_OK) return core::Status::Error(url + ": JetStream: " + text(s));
    jsSubOptions so;
    jsSubOptions_Init(&so);
    so.Stream = kNatsRecordStream;
    so.Ordered = true;  // no acks, redelivered in order after a reconnect
    so.Config.DeliverPolicy = js_DeliverAll;
    jsErrCode jerr = static_cast<jsErrCode>(0);
    s = js_SubscribeSync(&sub, js, filter.c_str(), nullptr, &so, &jerr);
    if (s != NATS_OK) {
      return core::Status::Error(url + ": stream " + kNatsRecordStream + " (" + filter +
                                 "): " + nats_GetLastError(nullptr));
    }
    return core::Status::Ok();
  }

  // The next message's data; nullopt after `timeout_ms` without one. `pending`: how many
  // more the stream holds (JetStream only).
  core::Result<std::optional<std::string>> next(std::int64_t timeout_ms,
                                                std::uint64_t* pending = nullptr) {
    natsMsg* m = nullptr;
    const natsStatus s = natsSubscription_NextMsg(&m, sub, std::max<std::int64_t>(timeout_ms, 1));
    if (s == NATS_TIMEOUT) return std::optional<std::string>();
    if (s != NATS_OK) return core::Status::Error("nats: " + text(s));
    std::string data(natsMsg_GetData(m), static_cast<std::size_t>(natsMsg_GetDataLength(m)));
    if (pending) {
      jsMsgMetaData* meta = nullptr;
      *pending = 0;
      if (natsMsg_GetMetaData(&meta, m) == NATS_OK) {
        *pending = meta->NumPending;
        jsMsgMetaData_Destroy(meta);
      }
    }
    natsMsg_Destroy(m);
    return std::optional<std::string>(std::move(data));
  }
};

class NatsSubscriber final : public Subscriber {
 public:
  NatsSubscriber(std::unique_ptr<NatsReader> r, bool markers)
      : reader_(std::move(r)), markers_(markers) {}
  core::Status send(std::string_view) override {
    return core::Status::FailedPrecondition("a NATS subscriber takes no subscribe message");
  }
  core::Result<std::optional<std::string>> read(Clock::time_point deadline) override {
    for (;;) {
      const auto ms =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      auto r = reader_->next(ms);
      if (!r.ok() || !*r) return r;
      const auto head = protocol::message_head(**r);
      if (markers_ || !head || head->type != "markers") return r;
      if (Clock::now() >= deadline) return std::optional<std::string>();
    }
  }
  void close() override { reader_.reset(); }

 private:
  std::unique_ptr<NatsReader> reader_;
  bool markers_;
};

}  // namespace

core::Result<NatsSource> parse_nats_source(std::string_view t) {
  constexpr std::string_view kScheme = "nats://";
  const auto bad = [&] {
    return core::Status::InvalidArgument("expected nats://HOST:PORT/SUBJECT, got '" +
                                         std::string(t.substr(0, 200)) + "'");
  };
  if (t.substr(0, kScheme.size()) != kScheme) return bad();
  const auto slash = t.find('/', kScheme.size());
  if (slash == std::string_view::npos || slash == kScheme.size()) return bad();
  NatsSource s{std::string(t.substr(0, slash)), std::string(t.substr(slash + 1))};
  if (!protocol::valid_subject_name(s.subject)) {
    return core::Status::InvalidArgument("subject name '" + s.subject +
                                         "' is not [A-Za-z0-9_.-]{1,64}");
  }
  return s;
}

core::Result<std::unique_ptr<Subscriber>> connect_nats_subscriber(const NatsSource& source,
                                                                  bool markers, bool from_start) {
  auto r = std::make_unique<NatsReader>();
  const std::string filter = "pigstream." + protocol::nats_token(source.subject) + ".*";
  if (auto st = r->open(source.url, filter, from_start); !st.ok()) return st;
  return std::unique_ptr<Subscriber>(std::make_unique<NatsSubscriber>(std::move(r), markers));
}

core::Result<Take> load_nats_take(const NatsSource& source, const protocol::LabelMap& map,
                                  double default_rate_hz) {
  NatsReader r;
  const std::string filter = protocol::nats_subject(source.subject, protocol::NatsStream::Markers);
  if (auto st = r.open(source.url, filter, true); !st.ok()) return st;
  std::string lines;
  std::size_t count = 0;
  for (;;) {
    std::uint64_t pending = 0;
    // An empty stream sends nothing: a short wait tells it apart.
    auto m = r.next(count == 0 ? 2000 : 5000, &pending);
    if (!m.ok()) return m.status();
    if (!*m) break;
    lines += **m;
    lines += '\n';
    ++count;
    if (pending == 0) break;
  }
  if (count == 0) {
    return core::Status::NotFound(source.url + ": stream " + kNatsRecordStream +
                                  " holds no marker frames of '" + source.subject + "'");
  }
  auto take = parse_jsonl_take(source.url + "/" + source.subject, lines, map, default_rate_hz);
  if (take.ok() && take->subject.empty()) take->subject = source.subject;
  return take;
}

}  // namespace pigstream::clients
