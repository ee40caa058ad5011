// NATS integration (docs/scaling.md): a real `nats-server -js` on a free loopback port,
// real pigstream-server processes with --nats, and libnats in the test as the bridge that
// publishes marker frames and as the tap that reads what the servers publish.
#include "harness.hpp"
#include "nats_fixture.hpp"
#include "programs.hpp"
#include "refdata.hpp"

#include "pigstream/clients/synthetic.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pigstream/protocol/nats_subjects.hpp"
#include "synthetic_band.hpp"

#include <gtest/gtest.h>
#include <nats/nats.h>
#include <nlohmann/json.hpp>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

namespace {

using namespace std::chrono_literals;
using pigstream::testing::eventually;
using pigstream::testing::free_port;
using pigstream::testing::http_get;
using pigstream::testing::http_request;
using pigstream::testing::LineClient;
using pigstream::testing::metric;
using pigstream::testing::NatsServer;
using pigstream::testing::ServerProcess;
using pigstream::testing::UdpSender;
namespace fs = std::filesystem;
namespace core = pigstream::core;
namespace protocol = pigstream::protocol;
namespace clients = pigstream::clients;
using json = nlohmann::json;

constexpr int kPaceUs = 2000;  // 500 frames/s: loopback UDP under ASan keeps up

// The test's own NATS connection (reconnects forever): publishes, and keeps every message
// received on `subject` (wildcards allowed) in arrival order.
class Tap {
 public:
  Tap(const std::string& url, const std::string& subject) {
    natsOptions* o = nullptr;
    natsOptions_Create(&o);
    natsOptions_SetURL(o, url.c_str());
    natsOptions_SetMaxReconnect(o, -1);
    natsOptions_SetReconnectWait(o, 100);
    natsOptions_SetRetryOnFailedConnect(o, true, nullptr, nullptr);
    ok_ = natsConnection_Connect(&nc_, o) == NATS_OK;
    natsOptions_Destroy(o);
    if (ok_ && !subject.empty()) {
      ok_ = natsConnection_Subscribe(&sub_, nc_, subject.c_str(), &Tap::on_msg, this) == NATS_OK;
      natsSubscription_SetPendingLimits(sub_, -1, -1);
      natsConnection_Flush(nc_);
    }
  }
  ~Tap() {
    if (sub_) natsSubscription_Destroy(sub_);
    if (nc_) {
      natsConnection_Close(nc_);
      natsConnection_Destroy(nc_);
    }
  }
  bool ok() const { return ok_; }
  bool publish(const std::string& subject, const std::string& data) {
    return natsConnection_Publish(nc_, subject.c_str(), data.data(),
                                  static_cast<int>(data.size())) == NATS_OK;
  }
  void flush() { natsConnection_FlushTimeout(nc_, 2000); }
  // The value under `key` in the key-value bucket `bucket`; nullopt when there is none.
  std::optional<std::string> kv_get(const std::string& bucket, const std::string& key) {
    jsCtx* js = nullptr;
    kvStore* kv = nullptr;
    kvEntry* e = nullptr;
    std::optional<std::string> out;
    if (natsConnection_JetStream(&js, nc_, nullptr) == NATS_OK &&
        js_KeyValue(&kv, js, bucket.c_str()) == NATS_OK &&
        kvStore_Get(&e, kv, key.c_str()) == NATS_OK) {
      out.emplace(static_cast<const char*>(kvEntry_Value(e)),
                  static_cast<std::size_t>(kvEntry_ValueLen(e)));
    }
    if (e) kvEntry_Destroy(e);
    if (kv) kvStore_Destroy(kv);
    if (js) jsCtx_Destroy(js);
    return out;
  }
  struct Msg {
    std::string subject, data;
    std::chrono::steady_clock::time_point at;
  };
  std::vector<Msg> messages(const std::string& subject = {}) const {
    std::lock_guard lock(mu_);
    std::vector<Msg> out;
    for (const auto& m : msgs_) {
      if (subject.empty() || m.subject == subject) out.push_back(m);
    }
    return out;
  }

 private:
  static void on_msg(natsConnection*, natsSubscription*, natsMsg* m, void* closure) {
    auto* self = static_cast<Tap*>(closure);
    {
      std::lock_guard lock(self->mu_);
      self->msgs_.push_back(
          {natsMsg_GetSubject(m),
           std::string(natsMsg_GetData(m), static_cast<std::size_t>(natsMsg_GetDataLength(m))),
           std::chrono::steady_clock::now()});
    }
    natsMsg_Destroy(m);
  }
  natsConnection* nc_ = nullptr;
  natsSubscription* sub_ = nullptr;
  bool ok_ = false;
  mutable std::mutex mu_;
  std::vector<Msg> msgs_;
};

// The synthetic subject with a short static and trial.
const clients::SyntheticSubject& synthetic() {
  static const clients::SyntheticSubject s([] {
    clients::SyntheticOptions o;
    o.static_seconds = 0.5;
    o.trial_seconds = 3;
    return o;
  }());
  return s;
}

// Marker messages: the static frames then the trial frames, renumbered 1..N.
std::vector<std::string> take_messages(const std::string& subject, std::size_t* statics) {
  const auto& s = synthetic();
  std::vector<std::string> out;
  std::int64_t n = 0;
  for (std::size_t i = 0; i < s.static_frame_count(); ++i) {
    core::MarkerFrame f = s.markers(s.static_pose(i));
    f.frame = ++n;
    f.time = static_cast<double>(n) / 100.0;
    protocol::encode_markers(subject, f, out.emplace_back());
  }
  *statics = out.size();
  for (std::size_t i = 0; i < s.trial_frame_count(); ++i) {
    core::MarkerFrame f = s.markers(s.trial_pose(i));
    f.frame = ++n;
    f.time = static_cast<double>(n) / 100.0;
    protocol::encode_markers(subject, f, out.emplace_back());
  }
  return out;
}

std::unique_ptr<ServerProcess> start_server(const NatsServer& nats,
                                            std::vector<std::string> args = {}) {
  args.insert(args.begin(), {"--nats", nats.url(), "--nats-lease-ttl-ms", "1000"});
  std::string error;
  auto s = ServerProcess::start(args, &error);
  EXPECT_TRUE(s) << error;
  if (s) {
    EXPECT_TRUE(eventually([&] { return s->log().find("JetStream ready") != std::string::npos; }))
        << s->log();
  }
  return s;
}

std::string strip_latency(const std::string& line) {
  auto j = json::parse(line, nullptr, false);
  if (j.is_object()) j.erase("latency_us");
  return j.dump();
}

std::int64_t frame_of(const std::string& kinematics) {
  const auto j = json::parse(kinematics, nullptr, false);
  return j.is_object() && j.contains("frame") && j["frame"].is_number_integer()
             ? j["frame"].get<std::int64_t>()
             : -1;
}

json subjects_of(const ServerProcess& s) {
  return json::parse(http_get(s.ports().http, "/api/subjects").body, nullptr, false);
}

// "server" of `subject` in a GET /api/subjects answer ("" when absent).
std::string served_by(const json& list, const std::string& subject) {
  if (!list.is_object() || !list["subjects"].is_array()) return {};
  for (const auto& s : list["subjects"]) {
    if (s["name"] == subject && s.contains("server")) return s["server"].get<std::string>();
  }
  return {};
}

std::string state_of(const json& list, const std::string& subject) {
  if (!list.is_object() || !list["subjects"].is_array()) return {};
  for (const auto& s : list["subjects"]) {
    if (s["name"] == subject) return s["state"].get<std::string>();
  }
  return {};
}

double nats_metric(const ServerProcess& s, const std::string& series) {
  return metric(s.ports().http, series).value_or(-1);
}

// A TCP subscriber of every subject, registered with `s`'s hub when this returns (a connect
// completes in the kernel before the server has accepted it; frames sent before then miss it).
std::unique_ptr<LineClient> tcp_subscriber(const ServerProcess& s) {
  auto tcp = LineClient::connect(s.ports().subscribe_tcp);
  if (!tcp) return tcp;
  EXPECT_TRUE(
      eventually([&] { return nats_metric(s, "pigstream_subscribers{transport=\"tcp\"}") >= 1; }));
  return tcp;
}

#define REQUIRE_NATS(var) \
  NatsServer var;         \
  ASSERT_TRUE(var.start()) << "nats-server did not start"

// ------------------------------------------------------------------ publish

TEST(NatsPublish, KinematicsAndCalibrationsOnNatsAreTheTcpStreamsBytes) {
  REQUIRE_NATS(nats);
  auto server = start_server(nats);
  ASSERT_TRUE(server);
  // A subject name with '.' and '_': published under its escaped token.
  const std::string subject = "S.1_a";
  const std::string base = "pigstream." + protocol::nats_token(subject);
  Tap tap(nats.url(), base + ".*");
  ASSERT_TRUE(tap.ok());
  auto tcp = tcp_subscriber(*server);
  ASSERT_TRUE(tcp);

  std::size_t statics = 0;
  const auto frames = take_messages(subject, &statics);
  UdpSender udp(server->ports().ingest_udp);
  const std::string api = "/api/subjects/" + subject;
  ASSERT_EQ(http_request(server->ports().http, "POST", api + "/calibration/start").status, 200);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (i == statics) {
      ASSERT_TRUE(eventually([&] {
        return json::parse(http_get(server->ports().http, api).body, nullptr,
                           false)["counters"]["frames_processed"] == statics;
      }));
      ASSERT_EQ(
          http_request(server->ports().http, "POST", api + "/calibration/lock", R"({"force":true})")
              .status,
          200);
    }
    ASSERT_TRUE(udp.send(frames[i]));
    pigstream::testing::sleep_for_us(kPaceUs);
  }
  std::vector<std::string> tcp_kin, tcp_cal;
  while (auto line = tcp->read_line(3s)) {
    const auto head = protocol::message_head(*line);
    if (!head || head->subject != subject) continue;
    if (head->type == "kinematics") tcp_kin.push_back(*line);
    if (head->type == "calibration") tcp_cal.push_back(*line);
    if (head->type == "kinematics" && frame_of(*line) == static_cast<std::int64_t>(frames.size()))
      break;
  }
  ASSERT_EQ(tcp_kin.size(), frames.size());
  ASSERT_TRUE(eventually([&] {
    return tap.messages(base + ".kinematics").size() == frames.size();
  })) << tap.messages(base + ".kinematics").size();
  std::vector<std::string> nats_kin, nats_cal;
  for (const auto& m : tap.messages(base + ".kinematics")) nats_kin.push_back(m.data);
  for (const auto& m : tap.messages(base + ".calibration")) nats_cal.push_back(m.data);
  EXPECT_EQ(nats_kin, tcp_kin);
  // The TCP subscriber connected before the subject existed: it saw every calibration
  // message (uncalibrated, calibrating, locked), as NATS did.
  EXPECT_GE(tcp_cal.size(), 2u);
  EXPECT_EQ(nats_cal, tcp_cal);
  EXPECT_EQ(nats_metric(*server, "pigstream_nats_dropped_total{reason=\"queue_full\"}"), 0);
}

// ------------------------------------------------------------------ ingest

TEST(NatsIngest, ABridgePublishingIntoNatsGetsTheKinematicsOfOneUsingUdp) {
  REQUIRE_NATS(nats);
  auto server = start_server(nats);
  ASSERT_TRUE(server);
  Tap tap(nats.url(), "pigstream.*.kinematics");
  ASSERT_TRUE(tap.ok());
  std::size_t statics = 0;
  const auto via_udp = take_messages("U", &statics);
  const auto via_nats = take_messages("N", &statics);
  UdpSender udp(server->ports().ingest_udp);
  const auto http = server->ports().http;
  // The first NATS frame makes the server claim N's lease; frames before it are not its.
  ASSERT_TRUE(tap.publish("pigstream.N.markers", via_nats[0]));
  ASSERT_TRUE(eventually([&] { return served_by(subjects_of(*server), "N") != ""; }));
  for (const std::string s : {"U", "N"}) {
    ASSERT_EQ(http_request(http, "POST", "/api/subjects/" + s + "/calibration/start").status, 200);
  }
  for (std::size_t i = 0; i < via_udp.size(); ++i) {
    if (i == statics) {
      for (const std::string s : {"U", "N"}) {
        ASSERT_TRUE(eventually([&] {
          return json::parse(http_get(http, "/api/subjects/" + s).body, nullptr,
                             false)["counters"]["frames_processed"] == statics - 1;
        }));
        ASSERT_EQ(http_request(http, "POST", "/api/subjects/" + s + "/calibration/lock",
                               R"({"force":true})")
                      .status,
                  200);
      }
    }
    if (i == 0) continue;  // N's frame 1 claimed the lease (not processed): U skips it too
    ASSERT_TRUE(udp.send(via_udp[i]));
    ASSERT_TRUE(tap.publish("pigstream.N.markers", via_nats[i]));
    pigstream::testing::sleep_for_us(kPaceUs);
  }
  ASSERT_TRUE(eventually([&] {
    return tap.messages("pigstream.N.kinematics").size() == via_nats.size() - 1 &&
           tap.messages("pigstream.U.kinematics").size() == via_udp.size() - 1;
  })) << tap.messages("pigstream.N.kinematics").size()
      << " " << tap.messages("pigstream.U.kinematics").size();
  const auto n = tap.messages("pigstream.N.kinematics");
  const auto u = tap.messages("pigstream.U.kinematics");
  ASSERT_EQ(n.size(), u.size());
  for (std::size_t i = 0; i < n.size(); ++i) {
    std::string un = strip_latency(u[i].data);
    const auto at = un.find("\"subject\":\"U\"");
    ASSERT_NE(at, std::string::npos);
    un.replace(at, 13, "\"subject\":\"N\"");
    ASSERT_EQ(strip_latency(n[i].data), un) << "frame " << i + 1;
  }
  EXPECT_EQ(nats_metric(*server, "pigstream_frames_in_total{subject=\"N\",transport=\"nats\"}"),
            static_cast<double>(via_nats.size() - 1));
}

// ------------------------------------------------------------------ several servers

// The server of `a`/`b` that serves `subject` by both servers' GET /api/subjects ("" when
// they do not agree within the wait).
std::string agreed_owner(const ServerProcess& a, const ServerProcess& b,
                         const std::string& subject) {
  std::string owner;
  const bool agreed = eventually([&] {
    owner = served_by(subjects_of(a), subject);
    return !owner.empty() && owner == served_by(subjects_of(b), subject);
  });
  EXPECT_TRUE(agreed) << subjects_of(a).dump() << subjects_of(b).dump();
  return agreed ? owner : std::string();
}

// Calibrates `subject` on `owner` (the synthetic subject's measurements, the static frames
// 1..statics-1 published on NATS: frame 0 claimed the lease) and locks it; returns the locked
// calibration message `tap` saw on NATS ("" on failure).
std::string calibrate_over_nats(Tap& tap, const ServerProcess& owner, const std::string& subject,
                                const std::vector<std::string>& frames, std::size_t statics) {
  const std::string api = "/api/subjects/" + subject;
  const std::string markers = "pigstream." + subject + ".markers";
  std::string measurements;  // the synthetic subject's, so that every output is computed
  protocol::encode_measurements(clients::SyntheticOptions::default_measurements(), measurements);
  const auto put = http_request(owner.ports().http, "PUT", api + "/measurements", measurements);
  EXPECT_EQ(put.status, 200) << measurements << " -> " << put.body;
  EXPECT_EQ(http_request(owner.ports().http, "POST", api + "/calibration/start").status, 200);
  for (std::size_t i = 1; i < statics; ++i) {
    EXPECT_TRUE(tap.publish(markers, frames[i]));
    pigstream::testing::sleep_for_us(kPaceUs);
  }
  EXPECT_TRUE(eventually([&] {
    return json::parse(http_get(owner.ports().http, api).body, nullptr,
                       false)["counters"]["frames_processed"] == statics - 1;
  }));
  EXPECT_EQ(http_request(owner.ports().http, "POST", api + "/calibration/lock", R"({"force":true})")
                .status,
            200);
  std::string locked;
  EXPECT_TRUE(eventually([&] {
    for (const auto& m : tap.messages("pigstream." + subject + ".calibration")) {
      if (m.data.find("\"locked\":true") != std::string::npos) locked = m.data;
    }
    return !locked.empty();
  }));
  return locked;
}

// Publishes the trial (frames[statics..]) for `subject` at 100 frames/s, SIGKILLs `owner`
// before frame index `kill_at` and waits until the last frame's kinematics is on NATS;
// returns when `owner` was killed (nullopt on failure).
std::optional<std::chrono::steady_clock::time_point> trial_with_sigkill(
    Tap& tap, ServerProcess& owner, const ServerProcess& taker, const std::string& subject,
    const std::vector<std::string>& frames, std::size_t statics, std::size_t kill_at) {
  std::optional<std::chrono::steady_clock::time_point> killed;
  for (std::size_t i = statics; i < frames.size(); ++i) {
    if (i == kill_at) {
      if (!owner.stop(SIGKILL).has_value()) return std::nullopt;
      killed = std::chrono::steady_clock::now();
    }
    if (!tap.publish("pigstream." + subject + ".markers", frames[i])) return std::nullopt;
    pigstream::testing::sleep_for_ms(10);
  }
  tap.flush();
  const bool all = eventually([&] {
    const auto k = tap.messages("pigstream." + subject + ".kinematics");
    return !k.empty() && frame_of(k.back().data) == static_cast<std::int64_t>(frames.size());
  });
  EXPECT_TRUE(all) << taker.log();
  return all ? killed : std::nullopt;
}

TEST(NatsSite, EachSubjectHasOneServerAndAfterSigkillTheOtherTakesItOverCalibrated) {
  REQUIRE_NATS(nats);
  auto a = start_server(nats, {"--nats-id", "A"});
  auto b = start_server(nats, {"--nats-id", "B"});
  ASSERT_TRUE(a && b);
  Tap tap(nats.url(), "pigstream.*.>");
  ASSERT_TRUE(tap.ok());
  std::size_t statics = 0;
  const auto frames = take_messages("S1", &statics);
  const auto other = take_messages("S2", &statics);
  ASSERT_TRUE(tap.publish("pigstream.S1.markers", frames[0]));
  ASSERT_TRUE(tap.publish("pigstream.S2.markers", other[0]));
  // Both servers agree on who serves each subject.
  const std::string owner1 = agreed_owner(*a, *b, "S1"), owner2 = agreed_owner(*a, *b, "S2");
  for (const auto& o : {owner1, owner2}) ASSERT_TRUE(o == "A" || o == "B") << o;
  ServerProcess& owner = owner1 == "A" ? *a : *b;
  ServerProcess& taker = owner1 == "A" ? *b : *a;
  const std::string taker_id = owner1 == "A" ? "B" : "A";

  // Calibrate S1 on its owner through NATS frames.
  const std::string locked_calibration = calibrate_over_nats(tap, owner, "S1", frames, statics);
  ASSERT_FALSE(locked_calibration.empty());
  // Only the owner processed S1's frames (frame 1 claimed the lease); the other has none.
  const std::string in = "pigstream_frames_in_total{subject=\"S1\",transport=\"nats\"}";
  EXPECT_EQ(nats_metric(owner, in), static_cast<double>(statics - 1));
  EXPECT_LE(nats_metric(taker, in), 0);
  // The site's calibration bucket is written.
  ASSERT_TRUE(eventually([&] { return tap.kv_get("pigstream_calibrations", "S1").has_value(); }));

  // The trial at 100 frames/s; SIGKILL the owner a second in.
  const std::size_t kill_at = statics + 100;
  const auto killed = trial_with_sigkill(tap, owner, taker, "S1", frames, statics, kill_at);
  ASSERT_TRUE(killed);
  const auto after = subjects_of(taker);
  EXPECT_EQ(served_by(after, "S1"), taker_id);
  EXPECT_EQ(state_of(after, "S1"), "tracking");  // resumed calibrated
  // The taker announced the same locked calibration the owner had.
  std::string announced;
  for (const auto& m : tap.messages("pigstream.S1.calibration")) {
    if (m.at > *killed && announced.empty()) announced = m.data;
  }
  EXPECT_EQ(announced, locked_calibration);

  // Frames lost only during the takeover: one gap in the kinematics frame numbers.
  std::vector<std::int64_t> got;
  std::chrono::steady_clock::time_point first_after{};
  for (const auto& m : tap.messages("pigstream.S1.kinematics")) {
    const auto f = frame_of(m.data);
    if (f > static_cast<std::int64_t>(kill_at) && first_after == decltype(first_after){})
      first_after = m.at;
    got.push_back(f);
  }
  std::size_t gaps = 0;
  std::int64_t lost = 0;
  for (std::size_t i = 1; i < got.size(); ++i) {
    ASSERT_GT(got[i], got[i - 1]);
    if (got[i] != got[i - 1] + 1) {
      ++gaps;
      lost += got[i] - got[i - 1] - 1;
    }
  }
  EXPECT_LE(gaps, 1u);
  const double takeover_s = std::chrono::duration<double>(first_after - *killed).count();
  std::printf("takeover: %.2f s after SIGKILL, %lld frames lost (lease ttl 1000 ms)\n", takeover_s,
              static_cast<long long>(lost));
  EXPECT_LT(takeover_s, 5.0);
  // The taker counted the frames it was not serving yet.
  EXPECT_GE(nats_metric(taker, "pigstream_nats_frames_not_owned_total"), static_cast<double>(lost));
}

TEST(NatsSite, TargetsSetOnTheServerOfASubjectComeBackWithItOnTheServerThatTakesItOver) {
  REQUIRE_NATS(nats);
  auto a = start_server(nats, {"--nats-id", "A"});
  auto b = start_server(nats, {"--nats-id", "B"});
  ASSERT_TRUE(a && b);
  Tap tap(nats.url(), "pigstream.T.>");
  ASSERT_TRUE(tap.ok());
  std::size_t statics = 0;
  const auto frames = take_messages("T", &statics);
  ASSERT_TRUE(tap.publish("pigstream.T.markers", frames[0]));
  const std::string owner_id = agreed_owner(*a, *b, "T");
  ASSERT_TRUE(owner_id == "A" || owner_id == "B") << owner_id;
  ServerProcess& owner = owner_id == "A" ? *a : *b;
  ServerProcess& taker = owner_id == "A" ? *b : *a;
  ASSERT_FALSE(calibrate_over_nats(tap, owner, "T", frames, statics).empty());

  // A band around the middle of the trial's left elbow flexion, and smoothing on, set
  // through the owner's control API.
  const auto& syn = synthetic();
  const auto band = pigstream::testing::middle_third_of_left_elbow_flexion(syn);
  const double low = band.low, high = band.high;
  const json body = {
      {"targets",
       {{{"name", "elbow"}, {"output", "LElbowAngles.x"}, {"low", low}, {"high", high}}}}};
  const auto http = owner.ports().http;
  ASSERT_EQ(http_request(http, "PUT", "/api/subjects/T/targets", body.dump()).status, 200);
  ASSERT_EQ(
      http_request(http, "PUT", "/api/subjects/T/smoothing", R"({"enabled":true,"cutoff_hz":8})")
          .status,
      200);
  // Announced on NATS, and written to the site's bucket (not blocking the API's answer).
  std::string targets;
  ASSERT_TRUE(eventually([&] {
    const auto t = tap.messages("pigstream.T.targets");
    if (!t.empty()) targets = t.back().data;
    return targets.find("\"elbow\"") != std::string::npos;
  }));
  ASSERT_TRUE(eventually([&] {
    const auto v = tap.kv_get("pigstream_biofeedback", "T");
    return v && v->find("\"elbow\"") != std::string::npos &&
           v->find("\"enabled\":true") != std::string::npos;
  })) << tap.kv_get("pigstream_biofeedback", "T").value_or("(none)");

  // The trial at 100 frames/s; SIGKILL the owner a second in.
  const std::size_t kill_at = statics + 100;
  const auto killed = trial_with_sigkill(tap, owner, taker, "T", frames, statics, kill_at);
  ASSERT_TRUE(killed);
  EXPECT_EQ(served_by(subjects_of(taker), "T"), owner_id == "A" ? "B" : "A");

  // The taker announced the owner's targets, byte for byte, before its first frame.
  std::string announced;
  for (const auto& m : tap.messages("pigstream.T.targets")) {
    if (m.at > *killed && announced.empty()) announced = m.data;
  }
  EXPECT_EQ(announced, targets);
  // Its frames carry the same targets' verdicts, computed on the smoothed markers.
  std::size_t after = 0, in = 0, out = 0;
  for (const auto& m : tap.messages("pigstream.T.kinematics")) {
    if (m.at <= *killed || frame_of(m.data) <= static_cast<std::int64_t>(kill_at)) continue;
    const auto j = json::parse(m.data);
    ++after;
    ASSERT_TRUE(j.contains("feedback")) << m.data;
    EXPECT_EQ(j.value("smoothed", false), true) << m.data;
    const json& fb = j["feedback"]["elbow"];
    const json& angle = j["angles"]["LElbowAngles"];
    ASSERT_FALSE(angle.is_null()) << m.data;
    const double x = angle[0].get<double>();
    const bool inside = x >= low && x <= high;
    EXPECT_EQ(fb["in_band"].get<bool>(), inside) << x;
    (inside ? in : out) += 1;
  }
  EXPECT_GT(after, 0u);
  EXPECT_GT(in + out, 0u);
  EXPECT_EQ(taker.log().find("no biofeedback settings on the site"), std::string::npos)
      << taker.log();
}

// ------------------------------------------------------------------ NATS outage

TEST(NatsOutage, KillingNatsLosesOnlyTheOutagesFramesOnNatsAndNeverStallsLocalSubscribers) {
  REQUIRE_NATS(nats);
  auto server = start_server(nats);
  ASSERT_TRUE(server);
  auto tcp = tcp_subscriber(*server);
  ASSERT_TRUE(tcp);
  std::size_t statics = 0;
  const auto frames = take_messages("O", &statics);
  UdpSender udp(server->ports().ingest_udp);
  std::unique_ptr<Tap> tap = std::make_unique<Tap>(nats.url(), "pigstream.O.kinematics");
  ASSERT_TRUE(tap->ok());
  std::mutex mu;
  std::vector<std::string> tcp_lines;  // guarded by mu
  std::atomic<bool> reading{true};
  std::thread reader([&] {
    while (reading.load()) {
      if (auto l = tcp->read_line(200ms)) {
        const auto head = protocol::message_head(*l);
        std::lock_guard lock(mu);
        if (head && head->type == "kinematics") tcp_lines.push_back(*l);
      }
    }
  });
  const std::size_t down_at = 100, up_at = 200;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (i == down_at) nats.kill();
    if (i == up_at) {
      ASSERT_TRUE(nats.restart());
    }
    ASSERT_TRUE(udp.send(frames[i]));
    pigstream::testing::sleep_for_ms(5);
  }
  // Local subscribers got every frame, in order.
  EXPECT_TRUE(eventually(
      [&] {
        std::lock_guard lock(mu);
        return tcp_lines.size() == frames.size();
      },
      10s));
  reading = false;
  reader.join();
  ASSERT_EQ(tcp_lines.size(), frames.size());
  for (std::size_t i = 0; i < tcp_lines.size(); ++i)
    ASSERT_EQ(frame_of(tcp_lines[i]), static_cast<std::int64_t>(i + 1));

  // The server reconnected by itself and counted what it could not publish.
  EXPECT_TRUE(eventually([&] { return nats_metric(*server, "pigstream_nats_connected") == 1; }));
  EXPECT_GT(nats_metric(*server, "pigstream_nats_dropped_total{reason=\"disconnected\"}") +
                nats_metric(*server, "pigstream_nats_dropped_total{reason=\"error\"}"),
            0);
  // NATS got the frames before the outage and after it, with one gap (the outage).
  const auto got = tap->messages();
  ASSERT_FALSE(got.empty());
  std::size_t gaps = 0;
  std::int64_t lost = 0;
  for (std::size_t i = 1; i < got.size(); ++i) {
    const auto f0 = frame_of(got[i - 1].data), f1 = frame_of(got[i].data);
    ASSERT_GT(f1, f0);
    if (f1 != f0 + 1) {
      ++gaps;
      lost += f1 - f0 - 1;
    }
  }
  EXPECT_EQ(frame_of(got.front().data), 1);
  EXPECT_EQ(frame_of(got.back().data), static_cast<std::int64_t>(frames.size()));
  EXPECT_EQ(gaps, 1u);
  std::printf("nats outage: %zu frames down (%.1f s), %lld frames lost on NATS\n", up_at - down_at,
              static_cast<double>(up_at - down_at) * 0.005, static_cast<long long>(lost));
  EXPECT_LE(lost, static_cast<std::int64_t>(frames.size() - 50));
}

// ------------------------------------------------------------------ JetStream recording

// Replays `subject`'s marker frames recorded on JetStream (`from`: --from, 0 none) into a
// server without NATS and expects its kinematics to be `original` (latency aside).
void expect_replay_gives(const NatsServer& nats, const std::string& subject, int from,
                         const std::vector<std::string>& original, const fs::path& dir) {
  std::string error;
  auto b = ServerProcess::start({}, &error);
  ASSERT_TRUE(b) << error;
  auto tcp = tcp_subscriber(*b);
  ASSERT_TRUE(tcp);
  std::vector<std::string> args = {
      nats.url() + "/" + subject, "--speed", "4", "--no-control", "--ports-file", b->ports_file()};
  if (from > 0) args.insert(args.end(), {"--from", std::to_string(from)});
  ASSERT_EQ(pigstream::testing::run_program(pigstream::testing::bin_dir() / "pigstream-replay",
                                            args, dir, "replay", 60s, &error),
            0)
      << error;
  std::vector<std::string> replayed;
  while (replayed.size() < original.size()) {
    auto line = tcp->read_line(5s);
    if (!line) break;
    const auto head = protocol::message_head(*line);
    if (head && head->type == "kinematics") replayed.push_back(*line);
  }
  ASSERT_EQ(replayed.size(), original.size());
  for (std::size_t i = 0; i < original.size(); ++i)
    ASSERT_EQ(strip_latency(replayed[i]), strip_latency(original[i])) << "message " << i;
}

TEST(NatsRecording, ARecordingReplayedThroughAServerGivesTheOriginalKinematics) {
  REQUIRE_NATS(nats);
  auto a = start_server(nats, {"--nats-record", "on", "--nats-record-max-age-s", "600"});
  ASSERT_TRUE(a);
  Tap tap(nats.url(), "pigstream.R.kinematics");
  ASSERT_TRUE(tap.ok());
  std::size_t statics = 0;
  auto frames = take_messages("R", &statics);
  frames.resize(statics + 150);
  // Frame 1 claims the lease (recorded, not processed): the replay starts at frame 2.
  ASSERT_TRUE(tap.publish("pigstream.R.markers", frames[0]));
  ASSERT_TRUE(eventually([&] { return !served_by(subjects_of(*a), "R").empty(); }));
  for (std::size_t i = 1; i < frames.size(); ++i) {
    ASSERT_TRUE(tap.publish("pigstream.R.markers", frames[i]));
    pigstream::testing::sleep_for_us(kPaceUs);
  }
  ASSERT_TRUE(eventually([&] { return tap.messages().size() == frames.size() - 1; }));

  // The original run's kinematics, read back from the recording.
  const fs::path dir = pigstream::testing::fresh_dir("nats-recording");
  const fs::path bin = pigstream::testing::bin_dir();
  std::string err;
  ASSERT_EQ(pigstream::testing::run_program(
                bin / "pigstream-record",
                {"--nats", nats.url(), "--subject", "R", "--from-start", "--frames",
                 std::to_string(frames.size() - 1), "--out", (dir / "original.jsonl").string()},
                dir, "record", 60s, &err),
            0)
      << err;
  const auto original = pigstream::testing::lines_of_type(
      pigstream::testing::read_lines(dir / "original.jsonl"), "kinematics");
  ASSERT_EQ(original.size(), frames.size() - 1);

  // Replayed from JetStream into a server without NATS.
  expect_replay_gives(nats, "R", 2, original, dir);
  fs::remove_all(dir);
}

// ------------------------------------------------------------------ UDP-fed subjects on the site

// Sends frames [from, to) of `frames` over UDP, paced.
void send_udp(UdpSender& udp, const std::vector<std::string>& frames, std::size_t from,
              std::size_t to) {
  for (std::size_t i = from; i < to; ++i) {
    ASSERT_TRUE(udp.send(frames[i]));
    pigstream::testing::sleep_for_us(kPaceUs);
  }
}

TEST(NatsRecording, AUdpFedSubjectRecordedOnJetStreamReplaysThroughNatsWithTheSameKinematics) {
  REQUIRE_NATS(nats);
  auto a = start_server(nats, {"--nats-record", "on", "--nats-record-max-age-s", "600"});
  ASSERT_TRUE(a);
  Tap tap(nats.url(), "pigstream.V.kinematics");
  ASSERT_TRUE(tap.ok());
  std::size_t statics = 0;
  auto frames = take_messages("V", &statics);
  frames.resize(statics + 150);
  UdpSender udp(a->ports().ingest_udp);
  // The first frames make the server claim V's lease; they are kept until it has it.
  send_udp(udp, frames, 0, frames.size());
  ASSERT_TRUE(eventually([&] { return tap.messages().size() == frames.size(); }))
      << tap.messages().size();

  // The original run's kinematics, read back from the recording.
  const fs::path dir = pigstream::testing::fresh_dir("nats-udp-recording");
  const fs::path bin = pigstream::testing::bin_dir();
  std::string err;
  ASSERT_EQ(pigstream::testing::run_program(
                bin / "pigstream-record",
                {"--nats", nats.url(), "--subject", "V", "--from-start", "--frames",
                 std::to_string(frames.size()), "--out", (dir / "original.jsonl").string()},
                dir, "record", 60s, &err),
            0)
      << err;
  const auto original = pigstream::testing::lines_of_type(
      pigstream::testing::read_lines(dir / "original.jsonl"), "kinematics");
  ASSERT_EQ(original.size(), frames.size());
  EXPECT_EQ(nats_metric(*a, "pigstream_nats_local_frames_refused_total"), 0);

  // The UDP frames' markers, replayed from JetStream into a second server.
  expect_replay_gives(nats, "V", 0, original, dir);
  fs::remove_all(dir);
}

TEST(NatsSite, AUdpFedSubjectIsLeasedItsRepublishedMarkersAreNotProcessedByAnotherServer) {
  REQUIRE_NATS(nats);
  auto a = start_server(nats);
  auto b = start_server(nats);
  ASSERT_TRUE(a && b);
  Tap markers(nats.url(), "pigstream.W.markers");
  Tap kinematics(nats.url(), "pigstream.W.kinematics");
  ASSERT_TRUE(markers.ok() && kinematics.ok());
  std::size_t statics = 0;
  auto frames = take_messages("W", &statics);
  frames.resize(statics + 100);
  UdpSender to_a(a->ports().ingest_udp);
  ASSERT_TRUE(to_a.send(frames[0]));  // kept until the lease is claimed, then processed
  std::string holder;
  ASSERT_TRUE(eventually([&] {
    holder = served_by(subjects_of(*a), "W");
    return !holder.empty();
  }));
  // The lease is the site's: the other server lists it with its holder.
  ASSERT_TRUE(eventually([&] { return served_by(subjects_of(*b), "W") == holder; }));
  EXPECT_EQ(nats_metric(*a, "pigstream_nats_leases"), 1);
  EXPECT_EQ(nats_metric(*b, "pigstream_nats_leases"), 0);

  send_udp(to_a, frames, 1, frames.size());
  ASSERT_TRUE(eventually([&] { return kinematics.messages().size() == frames.size(); }))
      << kinematics.messages().size();
  // Every accepted frame went to NATS as received; the other server ignored them all.
  ASSERT_TRUE(eventually([&] { return markers.messages().size() == frames.size(); }));
  const auto republished = markers.messages();
  for (std::size_t i = 0; i < republished.size(); ++i)
    ASSERT_EQ(republished[i].data, frames[i]) << "frame " << i + 1;
  EXPECT_EQ(nats_metric(*b, "pigstream_frames_in_total{subject=\"W\",transport=\"nats\"}"), -1);
  EXPECT_EQ(nats_metric(*b, "pigstream_nats_frames_not_owned_total"), 0);
  EXPECT_EQ(nats_metric(*b, "pigstream_nats_leases"), 0);
  EXPECT_EQ(nats_metric(*a, "pigstream_frames_in_total{subject=\"W\",transport=\"udp\"}"),
            static_cast<double>(frames.size()));
  EXPECT_EQ(nats_metric(*a, "pigstream_frames_in_total{subject=\"W\",transport=\"nats\"}"), 0);
  EXPECT_EQ(nats_metric(*a, "pigstream_nats_local_frames_refused_total"), 0);

  // A bridge sending the same subject to the other server over UDP is refused there, counted
  // and logged, while the lease holder goes on.
  UdpSender to_b(b->ports().ingest_udp);
  for (std::size_t i = 0; i < 20; ++i) {
    ASSERT_TRUE(to_b.send(frames[statics + i]));
    pigstream::testing::sleep_for_us(kPaceUs);
  }
  EXPECT_TRUE(eventually([&] {
    return nats_metric(*b, "pigstream_nats_local_frames_refused_total") == 20;
  })) << nats_metric(*b, "pigstream_nats_local_frames_refused_total");
  EXPECT_EQ(nats_metric(*b, "pigstream_frames_in_total{subject=\"W\",transport=\"udp\"}"), -1);
  EXPECT_NE(b->log().find("its lease is held by " + holder), std::string::npos) << b->log();
  EXPECT_EQ(served_by(subjects_of(*b), "W"), holder);
  EXPECT_EQ(markers.messages().size(), frames.size());  // nothing from the refused ones
}

}  // namespace
