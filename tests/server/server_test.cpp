// Loopback integration tests of the real pigstream-server binary (issue 4 acceptance):
// replays of Test_Files over UDP and TCP compared frame by frame with core::Pipeline +
// protocol::encode_kinematics in-process, two subjects, restart from --state-dir, slow
// and stalled subscribers, bad input on every port, graceful shutdown.
#include "harness.hpp"
#include "refdata.hpp"

#include "pigstream/clients/subscriber.hpp"
#include "pigstream/core/pipeline.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pigstream/protocol/vsk.hpp"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

namespace {

using namespace std::chrono_literals;
using pigstream::testing::eventually;
using pigstream::testing::http_get;
using pigstream::testing::http_request;
using pigstream::testing::LineClient;
using pigstream::testing::metric;
using pigstream::testing::ServerProcess;
using pigstream::testing::UdpSender;
namespace core = pigstream::core;
namespace protocol = pigstream::protocol;
namespace clients = pigstream::clients;
using json = nlohmann::json;

constexpr int kUdpPaceUs = 200;  // loopback UDP under ASan drops datagrams at full speed

std::unique_ptr<ServerProcess> start_server(const std::vector<std::string>& args = {},
                                            std::filesystem::path dir = {}) {
  std::string error;
  auto s = ServerProcess::start(args, &error, std::move(dir));
  EXPECT_TRUE(s) << error;
  return s;
}

// The line without its `"latency_us":N,` field (the only part that differs run to run).
std::string strip_latency(const std::string& line) {
  static constexpr std::string_view kKey = "\"latency_us\":";
  const auto at = line.find(kKey);
  if (at == std::string::npos) return line;
  auto end = at + kKey.size();
  while (end < line.size() && line[end] >= '0' && line[end] <= '9') ++end;
  if (end < line.size() && line[end] == ',') ++end;
  return line.substr(0, at) + line.substr(end);
}

bool is_type(const std::string& line, std::string_view type) {
  return line.find("\"type\":\"" + std::string(type) + "\"") != std::string::npos;
}

// Reads a subscriber (TCP lines or WebSocket messages) on its own thread.
class Collector {
 public:
  using ReadOne = std::function<std::optional<std::string>(bool& closed)>;
  explicit Collector(ReadOne read) : read_(std::move(read)) {
    thread_ = std::thread([this] {
      while (!stop_) {
        bool closed = false;
        auto m = read_(closed);
        if (m) {
          std::lock_guard lock(mu_);
          lines_.push_back(std::move(*m));
        }
        if (closed) {
          closed_ = true;
          break;
        }
      }
    });
  }
  ~Collector() { stop(); }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  std::vector<std::string> lines() const {
    std::lock_guard lock(mu_);
    return lines_;
  }
  std::vector<std::string> of_type(std::string_view type, std::string_view also = {}) const {
    std::vector<std::string> out;
    for (auto& l : lines()) {
      if (is_type(l, type) && (also.empty() || l.find(also) != std::string::npos)) out.push_back(l);
    }
    return out;
  }
  std::size_t count(std::string_view type, std::string_view also = {}) const {
    std::lock_guard lock(mu_);
    std::size_t n = 0;
    for (auto& l : lines_)
      n += is_type(l, type) && (also.empty() || l.find(also) != std::string::npos);
    return n;
  }
  bool closed() const { return closed_; }

 private:
  ReadOne read_;
  std::atomic<bool> stop_{false}, closed_{false};
  mutable std::mutex mu_;
  std::vector<std::string> lines_;
  std::thread thread_;
};

std::unique_ptr<Collector> tcp_collector(std::uint16_t port,
                                         std::shared_ptr<LineClient>* keep = nullptr) {
  std::shared_ptr<LineClient> c = LineClient::connect(port);
  EXPECT_TRUE(c) << "cannot connect to the subscriber port";
  if (!c) return nullptr;
  if (keep) *keep = c;
  return std::make_unique<Collector>([c](bool& closed) {
    auto l = c->read_line(100ms);
    closed = !l && c->eof();
    return l;
  });
}

std::unique_ptr<Collector> ws_collector(std::uint16_t port,
                                        std::shared_ptr<clients::Subscriber>* keep = nullptr) {
  clients::SubscriberEndpoint e;
  e.port = port;
  e.websocket = true;
  e.path = "/ws";
  auto sub = clients::Subscriber::connect(e, std::chrono::steady_clock::now() + 5s);
  EXPECT_TRUE(sub.ok()) << sub.status().message();
  if (!sub.ok()) return nullptr;
  std::shared_ptr<clients::Subscriber> s = std::move(sub.value());
  if (keep) *keep = s;
  return std::make_unique<Collector>([s](bool& closed) -> std::optional<std::string> {
    auto r = s->read(std::chrono::steady_clock::now() + 100ms);
    if (!r.ok()) {
      closed = true;
      return "closed: " + r.status().message();
    }
    return *r;
  });
}

// Waits until the server counts this many registered subscribers per transport (a
// subscriber receives frames from then on).
void wait_subscribers(const ServerProcess& server, int tcp, int ws) {
  const auto http = server.ports().http;
  ASSERT_TRUE(eventually([&] {
    return metric(http, "pigstream_subscribers{transport=\"tcp\"}") == double(tcp) &&
           metric(http, "pigstream_subscribers{transport=\"ws\"}") == double(ws);
  })) << "subscribers not registered";
}

// ------------------------------------------------------------------ Test_Files

struct TestFiles {
  std::vector<core::MarkerFrame> static_frames, trial_frames;
  core::SubjectConfig config;
};

std::vector<std::uint8_t> bytes_of(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::optional<TestFiles> load_test_files(const std::filesystem::path& stat,
                                         const std::filesystem::path& trial,
                                         const std::filesystem::path& vsk) {
  TestFiles t;
  auto s = protocol::parse_c3d(bytes_of(stat));
  auto m = protocol::parse_c3d(bytes_of(trial));
  const auto vbytes = bytes_of(vsk);
  auto v = protocol::parse_vsk(
      std::string_view(reinterpret_cast<const char*>(vbytes.data()), vbytes.size()));
  EXPECT_TRUE(s.ok() && m.ok() && v.ok());
  if (!s.ok() || !m.ok() || !v.ok()) return std::nullopt;
  t.static_frames = protocol::marker_frames(*s);
  t.trial_frames = protocol::marker_frames(*m);
  t.config.measurements = v->measurements;
  return t;
}

// Declares `t` (const TestFiles&) from refdata's Test_Files, or skips the test.
#define REQUIRE_TEST_FILES(t)                                                        \
  PIGSTREAM_REQUIRE_REFDATA(t##_static, "cadop-pyCGM/Test_Files/Static_trial.c3d");  \
  PIGSTREAM_REQUIRE_REFDATA(t##_trial, "cadop-pyCGM/Test_Files/Movement_trial.c3d"); \
  PIGSTREAM_REQUIRE_REFDATA(t##_vsk, "cadop-pyCGM/Test_Files/Test.vsk");             \
  const auto t##_loaded = load_test_files(t##_static, t##_trial, t##_vsk);           \
  ASSERT_TRUE(t##_loaded);                                                           \
  const TestFiles& t = *t##_loaded

std::string measurements_body(const core::Measurements& m) {
  std::string body = "{";
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    const auto which = static_cast<core::Measure>(i);
    if (!m.has(which)) continue;
    if (body.size() > 1) body.push_back(',');
    body.push_back('"');
    body.append(core::name(which));
    body.append("\":");
    protocol::append_double(*m.get(which), body);
  }
  body.append(R"(,"HeadOffsetPolicy":"off","ProgressionPolicy":"auto"})");
  return body;
}

struct Expected {
  std::vector<std::string> trial_lines;        // kinematics of the trial, no latency_us
  std::vector<std::string> calibration_lines;  // at lock, then at each progression change
};

Expected expected_output(const TestFiles& t, std::string_view subject) {
  Expected e;
  core::Pipeline p(t.config);
  core::Kinematics k;
  p.start_calibration();
  for (const auto& f : t.static_frames) p.process(f, k);
  auto cal = p.lock();
  EXPECT_TRUE(cal.ok()) << cal.status().message();
  if (!cal.ok()) return e;
  std::string line;
  protocol::encode_calibration(subject, *cal, p.progression(), line);
  e.calibration_lines.push_back(line);
  for (const auto& f : t.trial_frames) {
    const core::FrameOutcome o = p.process(f, k);
    if (!o.processed) continue;
    if (o.progression_changed) {
      line.clear();
      protocol::encode_calibration(subject, *p.calibration(), p.progression(), line);
      // The server announces a calibration message only when it differs from the last.
      if (line != e.calibration_lines.back()) e.calibration_lines.push_back(line);
    }
    line.clear();
    protocol::encode_kinematics(subject, k, std::nullopt, protocol::PartsFilter{}, line);
    e.trial_lines.push_back(line);
  }
  return e;
}

enum class Via { Udp, Tcp };

// Sends frames as marker messages (paced), over UDP or one TCP bridge connection.
void send_frames(const ServerProcess& server, Via via, std::string_view subject,
                 const std::vector<core::MarkerFrame>& frames, LineClient* bridge = nullptr) {
  std::unique_ptr<UdpSender> udp;
  std::unique_ptr<LineClient> own;
  if (via == Via::Udp) {
    udp = std::make_unique<UdpSender>(server.ports().ingest_udp);
  } else if (!bridge) {
    own = LineClient::connect(server.ports().ingest_tcp);
    ASSERT_TRUE(own);
    bridge = own.get();
  }
  std::string msg;
  for (const auto& f : frames) {
    msg.clear();
    protocol::encode_markers(subject, f, msg);
    if (udp) {
      ASSERT_TRUE(udp->send(msg));
    } else {
      msg += '\n';
      ASSERT_TRUE(bridge->send(msg));
    }
    pigstream::testing::sleep_for_us(kUdpPaceUs);
  }
}

void put_measurements(std::uint16_t http, std::string_view subject, const core::Measurements& m) {
  const auto r = http_request(
      http, "PUT", "/api/subjects/" + std::string(subject) + "/measurements", measurements_body(m));
  ASSERT_EQ(r.status, 200) << r.body;
}

// Calibrates `subject` on the static trial through the control API: start, stream, lock.
void calibrate(const ServerProcess& server, Via via, std::string_view subject, const TestFiles& t,
               const Collector& watcher, LineClient* bridge = nullptr) {
  const std::uint16_t http = server.ports().http;
  put_measurements(http, subject, t.config.measurements);
  const std::string base = "/api/subjects/" + std::string(subject);
  auto r = http_request(http, "POST", base + "/calibration/start");
  ASSERT_EQ(r.status, 200) << r.body;
  send_frames(server, via, subject, t.static_frames, bridge);
  const std::string subj = "\"subject\":\"" + std::string(subject) + "\"";
  ASSERT_TRUE(eventually([&] {
    return watcher.count("kinematics", subj + ",\"frame\":" +
                                           std::to_string(t.static_frames.back().frame) + ",") > 0;
  })) << "the static trial's last frame never reached the subscriber";
  r = http_request(http, "POST", base + "/calibration/lock", "{}");
  ASSERT_EQ(r.status, 200) << r.body;
}

std::vector<std::string> tracking_frames(const Collector& c, std::string_view subject) {
  std::vector<std::string> out;
  for (auto& l : c.of_type("kinematics", "\"subject\":\"" + std::string(subject) + "\"")) {
    if (l.find("\"state\":\"tracking\"") != std::string::npos) out.push_back(strip_latency(l));
  }
  return out;
}

void expect_same_lines(const std::vector<std::string>& got, const std::vector<std::string>& want,
                       const std::string& who) {
  ASSERT_EQ(got.size(), want.size()) << who << ": frame count";
  std::size_t mismatches = 0;
  for (std::size_t i = 0; i < want.size() && mismatches < 3; ++i) {
    if (got[i] != want[i]) {
      ++mismatches;
      ADD_FAILURE() << who << ": frame " << i << " differs\n got: " << got[i].substr(0, 400)
                    << "\nwant: " << want[i].substr(0, 400);
    }
  }
}

void replay_matches_in_process(Via via) {
  REQUIRE_TEST_FILES(t);
  const Expected want = expected_output(t, "Test");
  ASSERT_EQ(want.trial_lines.size(), t.trial_frames.size());

  auto server = start_server();
  ASSERT_TRUE(server);
  auto tcp = tcp_collector(server->ports().subscribe_tcp);
  auto ws = ws_collector(server->ports().http);
  ASSERT_TRUE(tcp && ws);
  wait_subscribers(*server, 1, 1);
  calibrate(*server, via, "Test", t, *tcp);
  send_frames(*server, via, "Test", t.trial_frames);
  const std::string last = "\"frame\":" + std::to_string(t.trial_frames.back().frame) + ",";
  for (const Collector* c : {tcp.get(), ws.get()}) {
    EXPECT_TRUE(eventually(
        [&] {
          return c->count("kinematics", "\"state\":\"tracking\",") >= want.trial_lines.size();
        },
        20s));
  }
  expect_same_lines(tracking_frames(*tcp, "Test"), want.trial_lines, "tcp subscriber");
  expect_same_lines(tracking_frames(*ws, "Test"), want.trial_lines, "ws subscriber");
  // A calibration message at the lock and at each live progression change, as in-process.
  for (const Collector* c : {tcp.get(), ws.get()}) {
    std::vector<std::string> cals;
    for (auto& l : c->of_type("calibration")) {
      if (l.find("\"locked\":true") != std::string::npos) cals.push_back(l);
    }
    EXPECT_EQ(cals, want.calibration_lines);
  }
  EXPECT_GE(want.calibration_lines.size(), 2u) << "Test_Files should switch to -X live";
  const std::string transport = via == Via::Udp ? "udp" : "tcp";
  EXPECT_EQ(metric(server->ports().http,
                   "pigstream_frames_in_total{subject=\"Test\",transport=\"" + transport + "\"}"),
            static_cast<double>(t.static_frames.size() + t.trial_frames.size()));
  EXPECT_EQ(metric(server->ports().http,
                   "pigstream_frames_dropped_total{subject=\"Test\",reason=\"late\"}"),
            0.0);
  EXPECT_EQ(metric(server->ports().http, "pigstream_subscriber_dropped_total"), 0.0);
  // Every frame's latency was observed by the histogram.
  EXPECT_EQ(metric(server->ports().http, "pigstream_latency_seconds_count"),
            static_cast<double>(t.static_frames.size() + t.trial_frames.size()));
}

TEST(ServerReplay, TestFilesOverUdpMatchesInProcessPipelineOnTcpAndWebSocket) {
  replay_matches_in_process(Via::Udp);
}

TEST(ServerReplay, TestFilesOverTcpMatchesInProcessPipelineOnTcpAndWebSocket) {
  replay_matches_in_process(Via::Tcp);
}

// The issue's acceptance: once the live progression has switched to the trial's axis of
// travel, every frame equals pigstream-process's offline output (which uses the
// whole-trial progression from the first frame).
// Live auto progression starts the walk with the direction its thorax faces (-X, also
// its axis of travel): every live frame equals pigstream-process's whole-trial output.
TEST(ServerReplay, LiveAutoProgressionFramesEqualPigstreamProcessOnEveryFrame) {
  REQUIRE_TEST_FILES(t);
  const auto process = pigstream::testing::bin_dir() / "pigstream-process";
  if (!std::filesystem::exists(process))
    GTEST_SKIP() << "no " << process << " (build pigstream-process)";
  auto server = start_server();
  ASSERT_TRUE(server);
  const auto out = server->dir() / "process.jsonl";
  const std::string cmd = process.string() + " --static '" + t_static.string() + "' --trial '" +
                          t_trial.string() + "' --vsk '" + t_vsk.string() + "' --out '" +
                          out.string() + "' 2>/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::map<std::string, std::string> offline;  // frame key -> line
  {
    std::ifstream in(out);
    std::string line;
    while (std::getline(in, line)) {
      if (!is_type(line, "kinematics")) continue;
      const auto j = json::parse(line);
      offline[std::to_string(j["frame"].get<std::int64_t>())] = line;
    }
  }
  ASSERT_EQ(offline.size(), t.trial_frames.size());
  auto tcp = tcp_collector(server->ports().subscribe_tcp);
  auto ws = ws_collector(server->ports().http);
  ASSERT_TRUE(tcp && ws);
  wait_subscribers(*server, 1, 1);
  calibrate(*server, Via::Udp, "Test", t, *tcp);
  send_frames(*server, Via::Udp, "Test", t.trial_frames);
  for (const Collector* c : {tcp.get(), ws.get()}) {
    ASSERT_TRUE(eventually(
        [&] { return tracking_frames(*c, "Test").size() >= t.trial_frames.size(); }, 20s));
    std::size_t compared = 0;
    for (const auto& line : tracking_frames(*c, "Test")) {
      const auto j = json::parse(line);
      EXPECT_EQ(j["progression"], "-X") << j["frame"];
      ++compared;
      EXPECT_EQ(line, offline[std::to_string(j["frame"].get<std::int64_t>())]) << j["frame"];
    }
    EXPECT_EQ(compared, t.trial_frames.size());
  }
}

TEST(ServerReplay, TwoSubjectsOnSeparateBridgesEachMatchTheirOwnPipeline) {
  REQUIRE_TEST_FILES(t);
  // The second subject: the same take shifted 2 m along Y, with other measurements.
  TestFiles t2 = t;
  for (auto* frames : {&t2.static_frames, &t2.trial_frames}) {
    for (auto& f : *frames) {
      for (auto& p : f.p_lab) p.y() += 2000.0;
    }
  }
  t2.config.measurements.set(core::Measure::LElbowWidth,
                             *t.config.measurements.get(core::Measure::LElbowWidth) + 5);
  const Expected want1 = expected_output(t, "S01");
  const Expected want2 = expected_output(t2, "S02");

  auto server = start_server();
  ASSERT_TRUE(server);
  auto tcp = tcp_collector(server->ports().subscribe_tcp);
  ASSERT_TRUE(tcp);
  wait_subscribers(*server, 1, 0);
  auto bridge1 = LineClient::connect(server->ports().ingest_tcp);
  auto bridge2 = LineClient::connect(server->ports().ingest_tcp);
  ASSERT_TRUE(bridge1 && bridge2);
  calibrate(*server, Via::Tcp, "S01", t, *tcp, bridge1.get());
  calibrate(*server, Via::Tcp, "S02", t2, *tcp, bridge2.get());
  std::thread a([&] { send_frames(*server, Via::Tcp, "S01", t.trial_frames, bridge1.get()); });
  std::thread b([&] { send_frames(*server, Via::Tcp, "S02", t2.trial_frames, bridge2.get()); });
  a.join();
  b.join();
  EXPECT_TRUE(eventually(
      [&] {
        return tracking_frames(*tcp, "S01").size() >= want1.trial_lines.size() &&
               tracking_frames(*tcp, "S02").size() >= want2.trial_lines.size();
      },
      20s));
  expect_same_lines(tracking_frames(*tcp, "S01"), want1.trial_lines, "S01");
  expect_same_lines(tracking_frames(*tcp, "S02"), want2.trial_lines, "S02");
  EXPECT_NE(want1.trial_lines.front(), want2.trial_lines.front());
  const auto list = json::parse(http_get(server->ports().http, "/api/subjects").body);
  EXPECT_EQ(list["subjects"].size(), 2u);
  for (const auto& s : list["subjects"]) EXPECT_EQ(s["state"], "tracking");
  EXPECT_EQ(metric(server->ports().http, "pigstream_ingest_connections"), 2.0);
}

TEST(ServerReplay, RestartBetweenCalibrationAndTrialResumesFromStateDir) {
  REQUIRE_TEST_FILES(t);
  const Expected want = expected_output(t, "S01");
  std::string dir_template =
      (std::filesystem::temp_directory_path() / "pigstream-restart-XXXXXX").string();
  ASSERT_TRUE(::mkdtemp(dir_template.data()));
  const std::filesystem::path dir = dir_template;
  const std::filesystem::path state = dir / "state";
  {
    auto first = start_server({"--state-dir", state.string()}, dir / "first");
    ASSERT_TRUE(first);
    auto tcp = tcp_collector(first->ports().subscribe_tcp);
    ASSERT_TRUE(tcp);
    wait_subscribers(*first, 1, 0);
    calibrate(*first, Via::Udp, "S01", t, *tcp);
    EXPECT_TRUE(std::filesystem::exists(state / "S01.calibration.json"));
    EXPECT_FALSE(std::filesystem::exists(state / "S01.calibration.json.tmp"));
    EXPECT_EQ(first->stop(SIGTERM), 0);
  }
  auto second = start_server({"--state-dir", state.string()}, dir / "second");
  ASSERT_TRUE(second);
  const auto subject = json::parse(http_get(second->ports().http, "/api/subjects/S01").body);
  EXPECT_EQ(subject["state"], "tracking");
  const auto cal = http_get(second->ports().http, "/api/subjects/S01/calibration");
  EXPECT_EQ(cal.status, 200);
  EXPECT_EQ(cal.body, want.calibration_lines.front());
  auto tcp = tcp_collector(second->ports().subscribe_tcp);
  ASSERT_TRUE(tcp);
  // A new subscriber gets the subject's calibration first.
  ASSERT_TRUE(eventually([&] { return tcp->count("calibration") > 0; }));
  EXPECT_EQ(tcp->of_type("calibration").front(), want.calibration_lines.front());
  send_frames(*second, Via::Udp, "S01", t.trial_frames);
  EXPECT_TRUE(eventually(
      [&] { return tracking_frames(*tcp, "S01").size() >= want.trial_lines.size(); }, 20s));
  expect_same_lines(tracking_frames(*tcp, "S01"), want.trial_lines, "after restart");
  // Reset forgets the saved calibration.
  EXPECT_EQ(http_request(second->ports().http, "POST", "/api/subjects/S01/reset").status, 200);
  EXPECT_FALSE(std::filesystem::exists(state / "S01.calibration.json"));
  second.reset();
  std::filesystem::remove_all(dir);
}

// ------------------------------------------------------------------ synthetic frames

// Every PiG marker somewhere plausible; the outputs do not matter here, only the flow.
core::MarkerFrame synthetic_frame(std::int64_t n) {
  core::MarkerFrame f;
  f.frame = n;
  f.time = static_cast<double>(n) / 100.0;
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    f.set(static_cast<core::Marker>(i),
          core::Vec3(100.0 * static_cast<double>(i % 5) + 0.25 * static_cast<double>(n),
                     80.0 * static_cast<double>(i % 3), 1000.0 + 20.0 * static_cast<double>(i)));
  }
  return f;
}

std::string marker_message(std::string_view subject, std::int64_t n) {
  std::string s;
  protocol::encode_markers(subject, synthetic_frame(n), s);
  return s;
}

std::string frame_key(std::string_view subject, std::int64_t n) {
  return "\"subject\":\"" + std::string(subject) + "\",\"frame\":" + std::to_string(n) + ",";
}

TEST(ServerSubscribers, StalledSubscriberLosesOldestFramesIsToldAndDisconnectedWhileOthersGetAll) {
  // A queue of 200 frames (200 ms at 1 kHz) lets the normal subscribers ride out a busy
  // machine; the slow one pauses longer than that but less than the stall timeout.
  auto server = start_server(
      {"--queue-length", "200", "--stall-timeout-ms", "4000", "--subscriber-sndbuf", "4096"});
  ASSERT_TRUE(server);
  const auto& ports = server->ports();
  auto normal = tcp_collector(ports.subscribe_tcp);
  auto normal_ws = ws_collector(ports.http);
  ASSERT_TRUE(normal && normal_ws);
  // `slow` stops reading for a while; `stalled` never reads.
  auto slow = LineClient::connect(ports.subscribe_tcp, 4096);
  auto stalled = LineClient::connect(ports.subscribe_tcp, 4096);
  ASSERT_TRUE(slow && stalled);
  wait_subscribers(*server, 3, 1);

  constexpr int kFrames = 1000;
  UdpSender udp(ports.ingest_udp);
  for (int n = 1; n <= kFrames; ++n) {
    ASSERT_TRUE(udp.send(marker_message("S01", n)));
    pigstream::testing::sleep_for_us(1000);
  }
  ASSERT_TRUE(eventually([&] { return normal->count("kinematics") >= kFrames; }, 20s));
  ASSERT_TRUE(eventually([&] { return normal_ws->count("kinematics") >= kFrames; }, 20s));
  // The normal subscribers missed nothing, in order.
  for (const Collector* c : {normal.get(), normal_ws.get()}) {
    const auto k = c->of_type("kinematics");
    ASSERT_EQ(k.size(), static_cast<std::size_t>(kFrames));
    for (int n = 1; n <= kFrames; ++n) {
      ASSERT_NE(k[n - 1].find(frame_key("S01", n)), std::string::npos) << n;
    }
    EXPECT_EQ(c->count("dropped"), 0u);
  }
  const double dropped = metric(ports.http, "pigstream_subscriber_dropped_total").value_or(0);
  EXPECT_GT(dropped, 0.0);

  // The slow one resumes: it is told how many it lost, and it has the newest frame.
  std::vector<std::string> got;
  while (auto l = slow->read_line(500ms)) got.push_back(*l);
  std::uint64_t reported = 0;
  bool has_last = false;
  for (const auto& l : got) {
    if (is_type(l, "dropped")) {
      const auto j = json::parse(l);
      reported += j["count"].get<std::uint64_t>();
      EXPECT_GE(j["total"].get<std::uint64_t>(), j["count"].get<std::uint64_t>());
    }
    has_last = has_last || l.find(frame_key("S01", kFrames)) != std::string::npos;
  }
  EXPECT_GT(reported, 0u);
  EXPECT_TRUE(has_last) << "the newest frame must never be the one dropped";
  std::size_t slow_kinematics = 0;
  for (const auto& l : got) slow_kinematics += is_type(l, "kinematics");
  EXPECT_EQ(slow_kinematics + reported, static_cast<std::size_t>(kFrames));

  // The stalled one is disconnected after the stall timeout; the others stay.
  EXPECT_TRUE(eventually(
      [&] { return metric(ports.http, "pigstream_subscribers_stalled_total") >= 1.0; }, 10s));
  EXPECT_TRUE(stalled->wait_closed(5s));
  EXPECT_FALSE(normal->closed());
  EXPECT_TRUE(eventually(
      [&] { return metric(ports.http, "pigstream_subscribers{transport=\"tcp\"}") == 2.0; }));
  // Frames still flow to the normal subscriber afterwards.
  ASSERT_TRUE(udp.send(marker_message("S01", kFrames + 1)));
  EXPECT_TRUE(
      eventually([&] { return normal->count("kinematics", frame_key("S01", kFrames + 1)) == 1; }));
}

TEST(ServerSubscribers, SubscribeFiltersSubjectsPartsAndRate) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const auto& ports = server->ports();
  std::shared_ptr<LineClient> raw;
  auto c = tcp_collector(ports.subscribe_tcp, &raw);
  ASSERT_TRUE(c);
  ASSERT_TRUE(raw->send(
      R"({"type":"subscribe","subjects":["S02"],"parts":["joints","markers"],"max_rate_hz":50})"
      "\n"));
  ASSERT_TRUE(eventually([&] { return c->count("subscribed") == 1; }));
  UdpSender udp(ports.ingest_udp);
  const auto first_sent = std::chrono::steady_clock::now();
  for (int n = 1; n <= 200; ++n) {  // 200 frames over >= 1 s for each subject
    ASSERT_TRUE(udp.send(marker_message("S01", n)));
    ASSERT_TRUE(udp.send(marker_message("S02", n)));
    pigstream::testing::sleep_for_us(5000);
  }
  ASSERT_TRUE(eventually([&] { return c->count("markers", frame_key("S02", 200)) == 1; }));
  // The server passes at most one frame per 1/50 s of its own clock, and all of its frames
  // fell between the first send and now (a loaded machine stretches this, never shrinks it).
  const double span_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - first_sent).count();
  pigstream::testing::sleep_for_ms(200);
  EXPECT_EQ(c->count("kinematics", "\"subject\":\"S01\""), 0u);
  EXPECT_EQ(c->count("markers", "\"subject\":\"S01\""), 0u);
  // Raw marker frames: every one, as received.
  const auto markers = c->of_type("markers");
  ASSERT_EQ(markers.size(), 200u);
  EXPECT_EQ(markers.front(), marker_message("S02", 1));
  // Kinematics: decimated to at most 50 Hz of the time the frames took, joints only.
  const auto k = c->of_type("kinematics", "\"subject\":\"S02\"");
  EXPECT_GE(k.size(), 2u);
  EXPECT_LE(static_cast<double>(k.size()), 50.0 * span_s + 1.0) << span_s << " s";
  for (const auto& l : k) {
    EXPECT_NE(l.find("\"joints\""), std::string::npos);
    EXPECT_EQ(l.find("\"angles\""), std::string::npos);
    EXPECT_EQ(l.find("\"segments\""), std::string::npos);
  }
}

TEST(ServerSubscribers, NexusBonesGoOnlyToTheSubscriberThatAskedForThem) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const auto& ports = server->ports();
  std::shared_ptr<LineClient> raw_plain, raw_bones;
  auto plain = tcp_collector(ports.subscribe_tcp, &raw_plain);
  auto bones = tcp_collector(ports.subscribe_tcp, &raw_bones);
  ASSERT_TRUE(plain && bones);
  // The same parts but for nexus_bones: the two must not share one encoding of a frame.
  ASSERT_TRUE(raw_plain->send(R"({"type":"subscribe","parts":["angles"]})"
                              "\n"));
  ASSERT_TRUE(raw_bones->send(R"({"type":"subscribe","parts":["angles","nexus_bones"]})"
                              "\n"));
  ASSERT_TRUE(
      eventually([&] { return plain->count("subscribed") + bones->count("subscribed") == 2; }));
  UdpSender udp(ports.ingest_udp);
  for (int n = 1; n <= 20; ++n) {
    ASSERT_TRUE(udp.send(marker_message("S01", n)));
    pigstream::testing::sleep_for_us(5000);
  }
  ASSERT_TRUE(eventually([&] {
    return plain->count("kinematics", frame_key("S01", 20)) == 1 &&
           bones->count("kinematics", frame_key("S01", 20)) == 1;
  }));
  for (const auto& l : plain->of_type("kinematics")) {
    EXPECT_EQ(l.find("\"nexus_bones\""), std::string::npos) << l;
  }
  const auto with = bones->of_type("kinematics");
  ASSERT_FALSE(with.empty());
  for (const auto& l : with) {
    EXPECT_NE(l.find("\"nexus_bones\":{\"HEDO\""), std::string::npos) << l;
    EXPECT_NE(l.find("\"angles\""), std::string::npos);
    EXPECT_EQ(l.find("\"joints\""), std::string::npos);
  }
}

// Estimated quantile (upper bucket bound) of the latency histogram in /metrics.
double latency_quantile(const std::string& metrics, double q,
                        const std::string& name = "pigstream_latency_seconds") {
  const double total = metric(metrics, name + "_count").value_or(0);
  for (const char* le : {"1e-05", "2e-05", "5e-05", "0.0001", "0.0002", "0.0005", "0.001", "0.002",
                         "0.005", "0.01", "0.02", "0.05", "0.1", "0.25", "0.5", "1"}) {
    const auto n = metric(metrics, name + "_bucket{le=\"" + le + "\"}");
    if (n && *n >= q * total) return std::strtod(le, nullptr);
  }
  return INFINITY;
}

TEST(ServerLoad, KeepsUpAt1kHzWith64SubscribersWithoutDrops) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const auto& ports = server->ports();
  constexpr int kSubscribers = 64;
  constexpr int kFrames = 2000;
  std::vector<std::unique_ptr<LineClient>> subs;
  for (int i = 0; i < kSubscribers; ++i) {
    subs.push_back(LineClient::connect(ports.subscribe_tcp));
    ASSERT_TRUE(subs.back());
  }
  ASSERT_TRUE(eventually([&] {
    return metric(ports.http, "pigstream_subscribers{transport=\"tcp\"}") == double(kSubscribers);
  }));
  // One reader thread per subscriber: counts the kinematics frames, checks their order,
  // and measures send -> receive (both in this process) for the log.
  std::vector<int> received(kSubscribers, 0), out_of_order(kSubscribers, 0);
  std::vector<std::atomic<std::int64_t>> sent_ns(kFrames + 1);
  std::vector<std::vector<std::int64_t>> e2e_ns(kSubscribers);
  const auto now_ns = [] {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
  };
  std::vector<std::thread> readers;
  for (int i = 0; i < kSubscribers; ++i) {
    readers.emplace_back([&, i] {
      while (received[i] < kFrames) {
        auto l = subs[i]->read_line(5s);
        if (!l) return;
        if (!is_type(*l, "kinematics")) continue;
        ++received[i];
        if (l->find(frame_key("S01", received[i])) == std::string::npos) ++out_of_order[i];
        e2e_ns[i].push_back(now_ns() - sent_ns[received[i]].load());
      }
    });
  }
  UdpSender udp(ports.ingest_udp);
  const auto start = std::chrono::steady_clock::now();
  for (int n = 1; n <= kFrames; ++n) {
    const std::string msg = marker_message("S01", n);
    sent_ns[n] = now_ns();
    ASSERT_TRUE(udp.send(msg));
    std::this_thread::sleep_until(start + std::chrono::microseconds(1000 * n));
  }
  for (auto& r : readers) r.join();
  std::vector<std::int64_t> all;
  for (auto& v : e2e_ns) all.insert(all.end(), v.begin(), v.end());
  std::sort(all.begin(), all.end());
  for (int i = 0; i < kSubscribers; ++i) {
    EXPECT_EQ(received[i], kFrames) << "subscriber " << i;
    EXPECT_EQ(out_of_order[i], 0) << "subscriber " << i;
  }
  const std::string text = http_get(ports.http, "/metrics").body;
  EXPECT_EQ(metric(text, "pigstream_subscriber_dropped_total"), 0.0);
  EXPECT_EQ(metric(text, "pigstream_frames_out_total{subject=\"S01\"}"), double(kFrames));
  EXPECT_EQ(metric(text, "pigstream_delivery_latency_seconds_count"),
            double(kFrames) * kSubscribers);
  const double sum = metric(text, "pigstream_latency_seconds_sum").value_or(0);
  std::printf(
      "[ measured ] 1 kHz x %d subscribers: server latency (received -> queued) mean %.1f us, "
      "p50 <= %g us, p99 <= %g us; received -> socket write started p50 <= %g us, p99 <= %g us; "
      "end to end (test sends UDP -> each subscriber reads the line) p50 %.0f us, p99 %.0f us\n",
      kSubscribers, 1e6 * sum / kFrames, 1e6 * latency_quantile(text, 0.5),
      1e6 * latency_quantile(text, 0.99),
      1e6 * latency_quantile(text, 0.5, "pigstream_delivery_latency_seconds"),
      1e6 * latency_quantile(text, 0.99, "pigstream_delivery_latency_seconds"),
      all.empty() ? 0.0 : all[all.size() / 2] / 1e3,
      all.empty() ? 0.0 : all[all.size() * 99 / 100] / 1e3);
}

// A burst of datagrams, sent faster than one read takes them (several per receive, or one
// at a time: the test holds either way), mixing two subjects and datagrams over the limit:
// every frame reaches the subscriber, in order per subject, and each oversize datagram is
// counted once. With --threads 1 the frames run in the handler that read them, with 2 they
// are posted to the subjects' strands.
void burst_arrives_whole_and_in_order(const std::string& threads) {
  auto server = start_server({"--max-message-bytes", "4096", "--threads", threads});
  ASSERT_TRUE(server);
  const auto& ports = server->ports();
  auto sub = tcp_collector(ports.subscribe_tcp);
  ASSERT_TRUE(sub);
  ASSERT_TRUE(eventually(
      [&] { return metric(ports.http, "pigstream_subscribers{transport=\"tcp\"}") == 1.0; }));
  // 51 datagrams, about 100 KB: far below the socket's receive buffer, so none is lost
  // however late the server reads them.
  constexpr int kFrames = 24;
  std::vector<std::string> burst;
  for (int n = 1; n <= kFrames; ++n) {
    burst.push_back(marker_message("S01", n));
    burst.push_back(marker_message("S02", n));
    if (n % 8 == 0) burst.push_back(std::string(5000, ' '));
  }
  UdpSender udp(ports.ingest_udp);
  for (const auto& d : burst) ASSERT_TRUE(udp.send(d));
  const auto frames_of = [&](std::string_view subject) {
    std::vector<std::int64_t> frames;
    for (const auto& l : sub->of_type("kinematics", "\"subject\":\"" + std::string(subject) + "\""))
      frames.push_back(json::parse(l)["frame"].get<std::int64_t>());
    return frames;
  };
  EXPECT_TRUE(eventually(
      [&] { return frames_of("S01").size() == kFrames && frames_of("S02").size() == kFrames; }));
  std::vector<std::int64_t> expected(kFrames);
  for (int n = 1; n <= kFrames; ++n) expected[n - 1] = n;
  EXPECT_EQ(frames_of("S01"), expected);
  EXPECT_EQ(frames_of("S02"), expected);
  EXPECT_TRUE(eventually([&] {
    return metric(ports.http, "pigstream_parse_errors_total{kind=\"too_large\"}") == 3.0;
  }));
  EXPECT_EQ(metric(ports.http, "pigstream_limit_hits_total{limit=\"message_bytes\"}"), 3.0);
}

TEST(ServerIngest, ABurstOfDatagramsArrivesWholeInOrderPerSubjectWithOversizeOnesCounted) {
  burst_arrives_whole_and_in_order("1");
}

TEST(ServerIngest, ABurstOfDatagramsArrivesWholeInOrderWithTwoFrameThreads) {
  burst_arrives_whole_and_in_order("2");
}

// ------------------------------------------------------------------ bad input

class ServerBadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = start_server({"--max-subjects", "3"});
    ASSERT_TRUE(server_);
    sub_ = tcp_collector(server_->ports().subscribe_tcp);
    ASSERT_TRUE(sub_);
    ASSERT_TRUE(eventually(
        [&] { return metric(http(), "pigstream_subscribers{transport=\"tcp\"}") == 1.0; }));
  }
  std::uint16_t http() const { return server_->ports().http; }
  double parse_errors(std::string_view kind) {
    return metric(http(), "pigstream_parse_errors_total{kind=\"" + std::string(kind) + "\"}")
        .value_or(-1);
  }
  // A good frame over UDP still reaches the subscriber.
  void expect_good_frame_flows() {
    const std::int64_t n = ++next_frame_;
    UdpSender udp(server_->ports().ingest_udp);
    ASSERT_TRUE(udp.send(marker_message("Good", n)));
    EXPECT_TRUE(eventually([&] { return sub_->count("kinematics", frame_key("Good", n)) == 1; }))
        << "frame " << n << " did not flow";
  }
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<Collector> sub_;
  std::int64_t next_frame_ = 0;
};

TEST_F(ServerBadInput, UdpGarbageTruncatedWrongTypesVersionAndNamesAreCountedByKind) {
  struct Case {
    std::string datagram;
    const char* kind;
  };
  const std::vector<Case> cases = {
      {"garbage", "bad_json"},
      {R"({"type":"markers","subject":"S1","frame":1,"markers":{"C7":[1,2)", "bad_json"},
      {R"({"type":"markers","subject":"S1","frame":1,"markers":{"C7":[nan,2,3]}})", "bad_json"},
      {R"({"type":"markers","subject":"S1","frame":1,"markers":{"C7":["1",2,3]}})", "bad_type"},
      {R"({"type":"markers","subject":"S1","frame":1,"markers":[]})", "bad_type"},
      {R"({"type":"kinematics","subject":"S1","frame":1,"markers":{}})", "bad_type"},
      {R"({"type":"markers","subject":"S1","frame":"7","markers":{}})", "bad_frame"},
      {R"({"v":2,"type":"markers","subject":"S1","frame":1,"markers":{}})", "bad_version"},
      {R"({"type":"markers","subject":"a b","frame":1,"markers":{}})", "bad_subject"},
      {std::string(65000, '{'), "bad_json"},  // a maximal datagram (UDP's own limit is < 64 KiB)
  };
  expect_good_frame_flows();
  UdpSender udp(server_->ports().ingest_udp);
  for (const auto& c : cases) {
    const double before = parse_errors(c.kind);
    ASSERT_TRUE(udp.send(c.datagram));
    EXPECT_TRUE(eventually([&] { return parse_errors(c.kind) == before + 1; }))
        << c.kind << ": " << c.datagram.substr(0, 80);
    expect_good_frame_flows();
  }
  // None of them created a subject.
  EXPECT_EQ(json::parse(http_get(http(), "/api/subjects").body)["subjects"].size(), 1u);
}

TEST_F(ServerBadInput, NonFiniteCoordinatesAreOcclusionsNotErrors) {
  UdpSender udp(server_->ports().ingest_udp);
  // 1e999 overflows to infinity; NaN and Infinity are non-standard tokens some bridges write.
  const char* kNonFinite[] = {"1e999", "NaN", "-Infinity"};
  const char* kMarkers[] = {"\"C7\":[", "\"LFHD\":[", "\"RELB\":["};
  std::string msg = marker_message("Good", 1);
  for (int i = 0; i < 3; ++i) {
    const auto at = msg.find(kMarkers[i]);
    ASSERT_NE(at, std::string::npos);
    const auto start = at + std::string_view(kMarkers[i]).size();
    msg.replace(start, msg.find(',', start) - start, kNonFinite[i]);
  }
  ++next_frame_;
  ASSERT_TRUE(udp.send(msg));
  ASSERT_TRUE(eventually([&] { return sub_->count("kinematics", frame_key("Good", 1)) == 1; }))
      << msg;
  const auto subject = json::parse(http_get(http(), "/api/subjects/Good").body);
  EXPECT_EQ(subject["counters"]["occlusions"]["C7"], 1);
  EXPECT_EQ(subject["counters"]["occlusions"]["LFHD"], 1);
  EXPECT_EQ(subject["counters"]["occlusions"]["RELB"], 1);
  EXPECT_EQ(subject["counters"]["occlusions"]["LSHO"], 0);
  const auto k = json::parse(sub_->of_type("kinematics", frame_key("Good", 1)).at(0));
  EXPECT_TRUE(k["segments"]["Head"].is_null());  // needs LFHD
  EXPECT_EQ(parse_errors("bad_json"), 0.0);
  expect_good_frame_flows();
}

TEST_F(ServerBadInput, LateFramesAndLimitOnSubjectsAreCountedDrops) {
  UdpSender udp(server_->ports().ingest_udp);
  expect_good_frame_flows();                         // Good frame 1
  expect_good_frame_flows();                         // Good frame 2
  ASSERT_TRUE(udp.send(marker_message("Good", 1)));  // late
  EXPECT_TRUE(eventually([&] {
    return metric(http(), "pigstream_frames_dropped_total{subject=\"Good\",reason=\"late\"}") ==
           1.0;
  }));
  next_frame_ = 10;
  expect_good_frame_flows();  // frame 11: 8 frames lost
  EXPECT_EQ(metric(http(), "pigstream_frames_dropped_total{subject=\"Good\",reason=\"lost\"}"),
            8.0);
  // A frame with a known subject but a bad field counts as invalid for that subject.
  ASSERT_TRUE(udp.send(R"({"type":"markers","subject":"Good","frame":"x","markers":{}})"));
  EXPECT_TRUE(eventually([&] {
    return metric(http(), "pigstream_frames_dropped_total{subject=\"Good\",reason=\"invalid\"}") ==
           1.0;
  }));
  // --max-subjects 3: the fourth is refused and counted.
  for (const char* s : {"A2", "A3", "A4"}) ASSERT_TRUE(udp.send(marker_message(s, 1)));
  EXPECT_TRUE(eventually([&] {
    return metric(http(), "pigstream_frames_dropped_total{subject=\"\",reason=\"limit\"}") == 1.0;
  }));
  EXPECT_EQ(json::parse(http_get(http(), "/api/subjects").body)["subjects"].size(), 3u);
  const auto r = http_request(http(), "POST", "/api/subjects/A9/calibration/start");
  EXPECT_EQ(r.status, 409);
  EXPECT_NE(r.body.find("max-subjects"), std::string::npos) << r.body;
  expect_good_frame_flows();
}

TEST_F(ServerBadInput, TcpIngestOversizeAndGarbageLinesAreDroppedAndTheConnectionKept) {
  auto bridge = LineClient::connect(server_->ports().ingest_tcp);
  ASSERT_TRUE(bridge);
  const double too_large = parse_errors("too_large");
  const double bad_json = parse_errors("bad_json");
  std::string big = R"({"type":"markers","subject":"Good","frame":1,"markers":{},"pad":")";
  big.append(protocol::kMaxMessageBytes + 10, 'x');
  big += "\"}\n";
  ASSERT_TRUE(bridge->send(big));
  ASSERT_TRUE(bridge->send("garbage\n{\"type\":\"markers\",\n"));
  EXPECT_TRUE(eventually([&] { return parse_errors("too_large") == too_large + 1; }));
  EXPECT_TRUE(eventually([&] { return parse_errors("bad_json") == bad_json + 2; }));
  // Same connection, next line: accepted.
  ASSERT_TRUE(bridge->send(marker_message("Good", 5) + "\n"));
  EXPECT_TRUE(eventually([&] { return sub_->count("kinematics", frame_key("Good", 5)) == 1; }));
  EXPECT_EQ(metric(http(), "pigstream_frames_in_total{subject=\"Good\",transport=\"tcp\"}"), 1.0);
  EXPECT_EQ(metric(http(), "pigstream_ingest_connections"), 1.0);
  next_frame_ = 5;
  expect_good_frame_flows();
}

TEST_F(ServerBadInput, SubscriberGarbageGetsAnErrorMessageAndStaysConnected) {
  std::shared_ptr<LineClient> raw;
  auto c = tcp_collector(server_->ports().subscribe_tcp, &raw);
  ASSERT_TRUE(c);
  ASSERT_TRUE(raw->send("not json\n"));
  ASSERT_TRUE(raw->send(R"({"v":7,"type":"subscribe"})"
                        "\n"));
  ASSERT_TRUE(raw->send(R"({"type":"subscribe","subjects":["bad name"]})"
                        "\n"));
  ASSERT_TRUE(eventually([&] { return c->count("error") == 3; }));
  EXPECT_NE(c->of_type("error")[1].find("supported"), std::string::npos) << c->of_type("error")[1];
  std::shared_ptr<clients::Subscriber> ws;
  auto wc = ws_collector(http(), &ws);
  ASSERT_TRUE(wc);
  ASSERT_TRUE(ws->send("{\"type\":").ok());
  ASSERT_TRUE(eventually([&] { return wc->count("error") == 1; }));
  ASSERT_TRUE(raw->send(R"({"type":"subscribe","subjects":["Good"]})"
                        "\n"));
  ASSERT_TRUE(eventually([&] { return c->count("subscribed") == 1; }));
  expect_good_frame_flows();
  EXPECT_TRUE(
      eventually([&] { return c->count("kinematics", frame_key("Good", next_frame_)) == 1; }));
  EXPECT_TRUE(
      eventually([&] { return wc->count("kinematics", frame_key("Good", next_frame_)) == 1; }));
}

TEST_F(ServerBadInput, ControlApiAnswersEveryBadCallWithAClearError) {
  struct Case {
    const char* method;
    std::string target;
    std::string body;
    int status;
    const char* says;
  };
  const std::vector<Case> cases = {
      {"GET", "/api/subjects/Nobody", "", 404, "unknown subject"},
      {"GET", "/api/subjects/Nobody/calibration", "", 404, "unknown subject"},
      {"POST", "/api/subjects/Nobody/calibration/lock", "", 404, "unknown subject"},
      {"POST", "/api/subjects/Nobody/reset", "", 404, "unknown subject"},
      {"DELETE", "/api/subjects/Nobody", "", 404, "unknown subject"},
      {"GET", "/api/subjects/bad%20name", "", 400, "bad subject name"},
      {"PUT", "/api/subjects/" + std::string(65, 'x') + "/measurements", "{}", 400,
       "bad subject name"},
      {"PUT", "/api/subjects/Good/measurements", "{\"LShoulderOffset\":", 400, ""},
      {"PUT", "/api/subjects/Good/measurements", "[1,2]", 400, ""},
      {"PUT", "/api/subjects/Good/measurements", R"({"LShoulderOffset":"wide"})", 400,
       "LShoulderOffset"},
      {"PUT", "/api/subjects/Good/measurements", R"({"LShoulderOffset":-3})", 400,
       "LShoulderOffset"},
      {"PUT", "/api/subjects/Good/measurements", R"({"Knee":3})", 400, "Knee"},
      {"PUT", "/api/subjects/Good/measurements", R"({"ProgressionPolicy":"sideways"})", 400,
       "ProgressionPolicy"},
      {"PUT", "/api/subjects/Good/measurements", R"({"HeadOffsetPolicy":true})", 400,
       "HeadOffsetPolicy"},
      // A given head offset the state loader would refuse at restart.
      {"PUT", "/api/subjects/Good/measurements", R"({"HeadOffsetPolicy":4.0})", 400,
       "HeadOffsetPolicy"},
      {"PUT", "/api/subjects/Good/measurements", R"({"HeadOffsetPolicy":1e300})", 400,
       "HeadOffsetPolicy"},
      {"POST", "/api/subjects/Good/calibration/lock", "{}", 409, "not calibrating"},
      {"POST", "/api/subjects/Good/calibration/lock", R"({"force":"yes"})", 400, "force"},
      {"GET", "/api/subjects/Good/calibration", "", 404, "no locked calibration"},
      {"POST", "/api/subjects", "", 405, "not allowed"},
      {"GET", "/api/nothing", "", 404, "no such path"},
      {"GET", "/no/such/file.js", "", 404, "no such path"},
  };
  expect_good_frame_flows();  // creates Good
  for (const auto& c : cases) {
    const auto r = http_request(http(), c.method, c.target, c.body);
    EXPECT_EQ(r.status, c.status) << c.method << " " << c.target << " " << c.body << ": " << r.body;
    const auto j = json::parse(r.body, nullptr, false);
    ASSERT_TRUE(j.is_object() && j.contains("error")) << r.body;
    EXPECT_NE(j["error"].get<std::string>().find(c.says), std::string::npos) << r.body;
  }
  // A body over the HTTP limit.
  const auto big =
      http_request(http(), "PUT", "/api/subjects/Good/measurements", std::string(2 << 20, ' '));
  EXPECT_EQ(big.status, 413);
  // The lock refuses a calibration without frames, with the reason, unless forced.
  EXPECT_EQ(http_request(http(), "POST", "/api/subjects/Good/calibration/start").status, 200);
  const auto refused = http_request(http(), "POST", "/api/subjects/Good/calibration/lock");
  EXPECT_EQ(refused.status, 409);
  EXPECT_NE(refused.body.find("lock refused"), std::string::npos) << refused.body;
  EXPECT_GE(metric(http(), "pigstream_control_errors_total").value_or(0),
            static_cast<double>(cases.size() + 2));
  expect_good_frame_flows();
  // The state is still consistent and the display still served.
  EXPECT_EQ(json::parse(http_get(http(), "/api/subjects/Good").body)["state"], "calibrating");
  EXPECT_EQ(http_get(http(), "/").status, 200);
  EXPECT_EQ(json::parse(http_get(http(), "/health").body)["status"], "ok");
}

TEST(ServerControl, MeasurementsPoliciesDeleteAndUnitConversionThroughTheApi) {
  auto server = start_server({"--units", "m"});
  ASSERT_TRUE(server);
  const auto http = server->ports().http;
  auto r = http_request(
      http, "PUT", "/api/subjects/S01/measurements",
      R"({"LShoulderOffset":50,"RightShoulderOffset":45,"HeadOffsetPolicy":0.25,"ProgressionPolicy":"-Y"})");
  ASSERT_EQ(r.status, 200) << r.body;
  auto j = json::parse(r.body);
  EXPECT_EQ(j["measurements"]["LShoulderOffset"], 50.0);
  EXPECT_EQ(j["measurements"]["RShoulderOffset"], 45.0);
  EXPECT_EQ(j["HeadOffsetPolicy"], 0.25);
  EXPECT_EQ(j["ProgressionPolicy"], "-Y");
  EXPECT_EQ(j["input"]["units"], "m");
  // Partial update keeps the rest.
  r = http_request(http, "PUT", "/api/subjects/S01/measurements", R"({"LElbowWidth":80})");
  j = json::parse(r.body);
  EXPECT_EQ(j["measurements"]["LShoulderOffset"], 50.0);
  EXPECT_EQ(j["measurements"]["LElbowWidth"], 80.0);
  // Metres in (global --units m), the raw marker frame goes out as received, the
  // kinematics are in mm: the subject's own convention can be overridden per subject.
  r = http_request(http, "PUT", "/api/subjects/S02/measurements",
                   R"({"units":"mm","up_axis":"Y"})");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(json::parse(r.body)["input"]["up_axis"], "Y");
  EXPECT_EQ(json::parse(r.body)["input"]["units"], "mm");
  EXPECT_EQ(json::parse(http_get(http, "/api/subjects/S01").body)["input"]["units"], "m");
  // Delete.
  EXPECT_EQ(http_request(http, "DELETE", "/api/subjects/S02").status, 200);
  EXPECT_EQ(http_get(http, "/api/subjects/S02").status, 404);
  const auto list = json::parse(http_get(http, "/api/subjects").body);
  ASSERT_EQ(list["subjects"].size(), 1u);
  EXPECT_EQ(list["subjects"][0]["name"], "S01");
}

TEST(ServerControl, LockLimitsFromServerDefaultsAndTheApiRefuseUntilForcedWithTheQualityAnswered) {
  std::string dir_template =
      (std::filesystem::temp_directory_path() / "pigstream-limits-XXXXXX").string();
  ASSERT_TRUE(::mkdtemp(dir_template.data()));
  const std::filesystem::path dir = dir_template;
  auto server =
      start_server({"--lock-min-frames", "5", "--state-dir", (dir / "state").string()}, dir / "s");
  ASSERT_TRUE(server);
  const auto http = server->ports().http;
  // A zero is a value; an absent measurement is null.
  auto r = http_request(http, "PUT", "/api/subjects/S01/measurements",
                        R"({"LWristWidth":0,"LShoulderOffset":50})");
  ASSERT_EQ(r.status, 200) << r.body;
  auto j = json::parse(r.body);
  EXPECT_EQ(j["measurements"]["LWristWidth"], 0.0);
  EXPECT_TRUE(j["measurements"]["RWristWidth"].is_null());
  // Written as the calibration messages write it: MarkerDiameter as given (null), the
  // diameter in force beside it.
  EXPECT_TRUE(j["measurements"]["MarkerDiameter"].is_null());
  EXPECT_EQ(j["marker_diameter_mm"], 14.0);
  EXPECT_EQ(j["CalibrationLimits"]["min_frames"], 5);  // the server's default
  EXPECT_TRUE(j["CalibrationLimits"]["max_arm_motion_mm"].is_null());

  auto collect_static = [&](std::int64_t first) {
    ASSERT_EQ(http_request(http, "POST", "/api/subjects/S01/calibration/start").status, 200);
    const auto before =
        json::parse(http_get(http, "/api/subjects/S01").body)["counters"]["frames_in"]
            .get<std::uint64_t>();
    UdpSender udp(server->ports().ingest_udp);
    for (std::int64_t n = first; n < first + 3; ++n) {
      ASSERT_TRUE(udp.send(marker_message("S01", n)));
      pigstream::testing::sleep_for_us(kUdpPaceUs);
    }
    ASSERT_TRUE(eventually([&] {
      return json::parse(http_get(http, "/api/subjects/S01").body)["counters"]["frames_in"]
                 .get<std::uint64_t>() >= before + 3;
    }));
  };
  collect_static(1);
  r = http_request(http, "POST", "/api/subjects/S01/calibration/lock", "{}");
  EXPECT_EQ(r.status, 409) << r.body;
  EXPECT_NE(r.body.find("only 3 static frames"), std::string::npos) << r.body;
  r = http_request(http, "POST", "/api/subjects/S01/calibration/lock", R"({"force":true})");
  ASSERT_EQ(r.status, 200) << r.body;
  j = json::parse(r.body);
  EXPECT_EQ(j["quality"]["frames_used"], 3);
  bool few = false;
  for (const auto& w : j["quality"]["warnings"]) few |= w["code"] == "few_frames";
  EXPECT_TRUE(few) << r.body;
  EXPECT_EQ(j["measurements"]["LWristWidth"], 0.0);
  // The state-dir file holds the quality and the limits too.
  std::ifstream saved(dir / "state" / "S01.calibration.json");
  const auto state = json::parse(saved);
  EXPECT_EQ(state["quality"], j["quality"]);
  EXPECT_EQ(state["limits"]["min_frames"], 5);

  // The API turns the subject's limits off: the same static locks without force.
  r = http_request(http, "PUT", "/api/subjects/S01/measurements", R"({"CalibrationLimits":null})");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_TRUE(json::parse(r.body)["CalibrationLimits"]["min_frames"].is_null());
  collect_static(10000);
  r = http_request(http, "POST", "/api/subjects/S01/calibration/lock", "{}");
  EXPECT_EQ(r.status, 200) << r.body;
  // And sets one of its own.
  r = http_request(http, "PUT", "/api/subjects/S01/measurements",
                   R"({"CalibrationLimits":{"min_frames":4}})");
  ASSERT_EQ(r.status, 200) << r.body;
  collect_static(20000);
  r = http_request(http, "POST", "/api/subjects/S01/calibration/lock", "{}");
  EXPECT_EQ(r.status, 409) << r.body;
  EXPECT_NE(r.body.find("at least 4"), std::string::npos) << r.body;
  EXPECT_EQ(http_request(http, "PUT", "/api/subjects/S01/measurements",
                         R"({"CalibrationLimits":{"min_frames":-4}})")
                .status,
            400);
  server.reset();
  std::filesystem::remove_all(dir);
}

// Calibrates `subject` on synthetic frames (start, frames 1..n over UDP, forced lock).
void force_lock_synthetic(const ServerProcess& server, std::string_view subject, int n) {
  const std::uint16_t http = server.ports().http;
  const std::string base = "/api/subjects/" + std::string(subject);
  ASSERT_EQ(http_request(http, "POST", base + "/calibration/start").status, 200);
  UdpSender udp(server.ports().ingest_udp);
  for (int i = 1; i <= n; ++i) {
    ASSERT_TRUE(udp.send(marker_message(subject, i)));
    pigstream::testing::sleep_for_us(kUdpPaceUs);
  }
  ASSERT_TRUE(eventually([&] {
    const auto j = json::parse(http_get(http, base).body, nullptr, false);
    return j.is_object() && j["counters"]["frames_processed"] == n;
  }));
  const auto r = http_request(http, "POST", base + "/calibration/lock", R"({"force":true})");
  ASSERT_EQ(r.status, 200) << r.body;
}

TEST(ServerControl, PolicyChangedAfterALockReachesSubscribersAndTheStateDirAndSurvivesRestart) {
  std::string dir_template =
      (std::filesystem::temp_directory_path() / "pigstream-policy-XXXXXX").string();
  ASSERT_TRUE(::mkdtemp(dir_template.data()));
  const std::filesystem::path dir = dir_template;
  const std::string state = (dir / "state").string();
  {
    auto server = start_server({"--state-dir", state}, dir / "first");
    ASSERT_TRUE(server);
    auto c = tcp_collector(server->ports().subscribe_tcp);
    ASSERT_TRUE(c);
    wait_subscribers(*server, 1, 0);
    force_lock_synthetic(*server, "S01", 20);
    const auto r = http_request(server->ports().http, "PUT", "/api/subjects/S01/measurements",
                                R"({"HeadOffsetPolicy":0.5})");
    ASSERT_EQ(r.status, 200) << r.body;
    // The subscriber is told: the newest calibration message has the new policy applied.
    ASSERT_TRUE(eventually([&] {
      const auto cals = c->of_type("calibration", "\"head_offset_policy\":0.5");
      return !cals.empty();
    })) << "no calibration message with the new policy";
    const auto last = json::parse(c->of_type("calibration").back());
    EXPECT_EQ(last["locked"], true);
    EXPECT_EQ(last["head_offset_rad"], 0.5);
    EXPECT_EQ(last["head_offset_applied"], true);
    EXPECT_EQ(server->stop(SIGTERM), 0);
  }
  auto second = start_server({"--state-dir", state}, dir / "second");
  ASSERT_TRUE(second);
  const auto j = json::parse(http_get(second->ports().http, "/api/subjects/S01").body);
  EXPECT_EQ(j["state"], "tracking");
  EXPECT_EQ(j["HeadOffsetPolicy"], 0.5);
  EXPECT_EQ(j["calibration"]["head_offset_rad"], 0.5);
  EXPECT_EQ(j["calibration"]["head_offset_policy"], 0.5);
  second.reset();
  std::filesystem::remove_all(dir);
}

TEST(ServerControl, TheInputConventionIsSavedWithTheCalibrationAndRestoredAtRestart) {
  std::string dir_template =
      (std::filesystem::temp_directory_path() / "pigstream-input-XXXXXX").string();
  ASSERT_TRUE(::mkdtemp(dir_template.data()));
  const std::filesystem::path dir = dir_template;
  const std::string state = (dir / "state").string();
  // The same frame for "YUp" (metres, Y up) as for "ZUp" (mm, Z up).
  core::MarkerFrame f = synthetic_frame(1), g = f;
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    const core::Vec3 p = f.p_lab[i];
    g.p_lab[i] = core::Vec3(p.x(), p.z(), -p.y()) / 1000.0;
  }
  {
    auto server = start_server({"--state-dir", state}, dir / "first");
    ASSERT_TRUE(server);
    const auto http = server->ports().http;
    ASSERT_EQ(http_request(http, "PUT", "/api/subjects/YUp/input", R"({"up_axis":"Y","units":"m"})")
                  .status,
              200);
    ASSERT_EQ(http_request(http, "POST", "/api/subjects/YUp/calibration/start").status, 200);
    UdpSender udp(server->ports().ingest_udp);
    std::string msg;
    protocol::encode_markers("YUp", g, msg);
    ASSERT_TRUE(udp.send(msg));
    ASSERT_TRUE(eventually([&] {
      return json::parse(
                 http_get(http, "/api/subjects/YUp").body)["counters"]["frames_processed"] == 1;
    }));
    ASSERT_EQ(http_request(http, "POST", "/api/subjects/YUp/calibration/lock", R"({"force":true})")
                  .status,
              200);
    EXPECT_EQ(server->stop(SIGTERM), 0);
  }
  auto second = start_server({"--state-dir", state}, dir / "second");
  ASSERT_TRUE(second);
  const auto j = json::parse(http_get(second->ports().http, "/api/subjects/YUp").body);
  EXPECT_EQ(j["state"], "tracking");
  EXPECT_EQ(j["input"]["up_axis"], "Y");
  EXPECT_EQ(j["input"]["units"], "m");
  // Frames after the restart are still read as metres, Y up: the same kinematics as the
  // millimetre Z-up frame.
  auto c = tcp_collector(second->ports().subscribe_tcp);
  ASSERT_TRUE(c);
  wait_subscribers(*second, 1, 0);
  std::string y, z;
  g.frame = f.frame = 2;
  protocol::encode_markers("YUp", g, y);
  protocol::encode_markers("ZUp", f, z);
  UdpSender udp(second->ports().ingest_udp);
  ASSERT_TRUE(udp.send(y));
  ASSERT_TRUE(udp.send(z));
  ASSERT_TRUE(eventually([&] {
    return c->count("kinematics", frame_key("YUp", 2)) == 1 &&
           c->count("kinematics", frame_key("ZUp", 2)) == 1;
  }));
  const auto ky = json::parse(c->of_type("kinematics", frame_key("YUp", 2)).front());
  const auto kz = json::parse(c->of_type("kinematics", frame_key("ZUp", 2)).front());
  ASSERT_TRUE(kz["segments"]["Thorax"].is_object()) << kz.dump();
  EXPECT_EQ(ky["segments"]["Thorax"], kz["segments"]["Thorax"]);
  EXPECT_EQ(ky["segments"]["Head"], kz["segments"]["Head"]);
  second.reset();
  std::filesystem::remove_all(dir);
}

TEST(ServerControl, AHeadOffsetTheLoaderWouldRefuseIsRefusedByTheApi) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const auto http = server->ports().http;
  for (const char* v : {"4.0", "-3.2", "1e300", "\"4.0\""}) {
    const auto r = http_request(http, "PUT", "/api/subjects/S01/measurements",
                                std::string(R"({"HeadOffsetPolicy":)") + v + "}");
    EXPECT_EQ(r.status, 400) << v << ": " << r.body;
    EXPECT_NE(r.body.find("[-pi, pi]"), std::string::npos) << r.body;
  }
  EXPECT_EQ(
      http_request(http, "PUT", "/api/subjects/S01/measurements", R"({"HeadOffsetPolicy":3.14})")
          .status,
      200);
}

TEST(ServerControl, OneCalibrationMessagePerChangeNeverTwoIdenticalInARow) {
  auto server = start_server();
  ASSERT_TRUE(server);
  auto c = tcp_collector(server->ports().subscribe_tcp);
  ASSERT_TRUE(c);
  wait_subscribers(*server, 1, 0);
  force_lock_synthetic(*server, "S01", 20);
  // Frames after the lock (the live progression is decided again on the first one).
  UdpSender udp(server->ports().ingest_udp);
  for (int i = 21; i <= 40; ++i) {
    ASSERT_TRUE(udp.send(marker_message("S01", i)));
    pigstream::testing::sleep_for_us(kUdpPaceUs);
  }
  ASSERT_TRUE(eventually([&] { return c->count("kinematics", frame_key("S01", 40)) == 1; }));
  const auto cals = c->of_type("calibration", "\"subject\":\"S01\"");
  ASSERT_FALSE(cals.empty());
  EXPECT_EQ(c->count("calibration", "\"locked\":true"), 1u);
  for (std::size_t i = 1; i < cals.size(); ++i) EXPECT_NE(cals[i], cals[i - 1]) << i;
}

TEST(ServerControl, ApiCountersAreTheOnesInMetrics) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const auto http = server->ports().http;
  UdpSender udp(server->ports().ingest_udp);
  for (int i : {1, 2, 3, 3, 2, 6, 7}) {  // two late, two lost
    ASSERT_TRUE(udp.send(marker_message("S01", i)));
    pigstream::testing::sleep_for_us(kUdpPaceUs);
  }
  ASSERT_TRUE(eventually([&] {
    return json::parse(http_get(http, "/api/subjects/S01").body)["counters"]["frames_processed"] ==
           5;
  }));
  const auto counters = json::parse(http_get(http, "/api/subjects/S01").body)["counters"];
  const std::string text = http_get(http, "/metrics").body;
  EXPECT_EQ(counters["frames_in"],
            metric(text, "pigstream_frames_in_total{subject=\"S01\",transport=\"udp\"}"));
  EXPECT_EQ(counters["late"],
            metric(text, "pigstream_frames_dropped_total{subject=\"S01\",reason=\"late\"}"));
  EXPECT_EQ(counters["lost"],
            metric(text, "pigstream_frames_dropped_total{subject=\"S01\",reason=\"lost\"}"));
  EXPECT_EQ(counters["sequences"], metric(text, "pigstream_sequences_total{subject=\"S01\"}"));
  EXPECT_EQ(counters["frames_out"], metric(text, "pigstream_frames_out_total{subject=\"S01\"}"));
  EXPECT_EQ(counters["frames_in"], 7);
  EXPECT_EQ(counters["late"], 2);
  EXPECT_EQ(counters["lost"], 2);
}

TEST(ServerControl, ErrorsNameTheDecodedSubjectAndSayLockRefusedOnce) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const auto http = server->ports().http;
  const auto bad = http_get(http, "/api/subjects/bad%20name");
  EXPECT_EQ(bad.status, 400);
  EXPECT_EQ(json::parse(bad.body)["error"],
            "bad subject name 'bad name' (expected [A-Za-z0-9_.-]{1,64})");
  // An escaped valid name is the same subject.
  ASSERT_EQ(http_request(http, "POST", "/api/subjects/S%30/calibration/start").status, 200);
  EXPECT_EQ(json::parse(http_get(http, "/api/subjects/S0").body)["state"], "calibrating");
  const auto refused = http_request(http, "POST", "/api/subjects/S0/calibration/lock");
  EXPECT_EQ(refused.status, 409);
  const std::string error = json::parse(refused.body)["error"];
  EXPECT_TRUE(error.starts_with("lock refused: ")) << error;
  EXPECT_EQ(error.find("lock: "), std::string::npos) << error;
}

TEST(ServerControl, MetresAndYUpStreamsGiveTheSameKinematicsAsMillimetresZUp) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const auto& ports = server->ports();
  auto c = tcp_collector(ports.subscribe_tcp);
  ASSERT_TRUE(c);
  wait_subscribers(*server, 1, 0);
  ASSERT_EQ(http_request(ports.http, "PUT", "/api/subjects/YUp/measurements",
                         R"({"units":"m","up_axis":"Y"})")
                .status,
            200);
  // The same frame: mm Z-up for "ZUp", metres Y-up for "YUp" ((x, y, z) -> (x, z, -y)).
  core::MarkerFrame f = synthetic_frame(1), g = f;
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    const core::Vec3 p = f.p_lab[i];
    g.p_lab[i] = core::Vec3(p.x(), p.z(), -p.y()) / 1000.0;
  }
  core::MarkerFrame back = g;
  core::to_lab_mm(core::InputConvention{core::UpAxis::Y, core::Units::Metres}, back);
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) f.p_lab[i] = back.p_lab[i];  // same doubles
  std::string a, b;
  protocol::encode_markers("ZUp", f, a);
  protocol::encode_markers("YUp", g, b);
  UdpSender udp(ports.ingest_udp);
  ASSERT_TRUE(udp.send(a));
  ASSERT_TRUE(udp.send(b));
  ASSERT_TRUE(eventually([&] { return c->count("kinematics") == 2; }));
  auto za = strip_latency(c->of_type("kinematics", "\"subject\":\"ZUp\"").at(0));
  auto yb = strip_latency(c->of_type("kinematics", "\"subject\":\"YUp\"").at(0));
  za.replace(za.find("ZUp"), 3, "YUp");
  EXPECT_EQ(za, yb);
}

// ------------------------------------------------------------------ shutdown

TEST(ServerShutdown, SigtermSendsWebSocketCloseFramesAndExitsZero) {
  auto server = start_server();
  ASSERT_TRUE(server);
  std::shared_ptr<LineClient> raw;
  auto tcp = tcp_collector(server->ports().subscribe_tcp, &raw);
  auto ws = ws_collector(server->ports().http);
  ASSERT_TRUE(tcp && ws);
  ASSERT_TRUE(eventually([&] {
    return metric(server->ports().http, "pigstream_subscribers{transport=\"ws\"}") == 1.0;
  }));
  UdpSender udp(server->ports().ingest_udp);
  ASSERT_TRUE(udp.send(marker_message("S01", 1)));
  ASSERT_TRUE(
      eventually([&] { return ws->count("kinematics") == 1 && tcp->count("kinematics") == 1; }));
  EXPECT_EQ(server->stop(SIGTERM), 0);
  EXPECT_TRUE(eventually([&] { return ws->closed() && tcp->closed(); }, 5s));
  const auto lines = ws->lines();
  ASSERT_FALSE(lines.empty());
  EXPECT_NE(lines.back().find("WebSocket closed by the server"), std::string::npos) << lines.back();
  const std::string log = server->log();
  EXPECT_NE(log.find("shutting down (SIGTERM)"), std::string::npos) << log;
  EXPECT_NE(log.find("pigstream-server stopped"), std::string::npos) << log;
}

TEST(ServerShutdown, ConfigFileSetsPortsAndABadFlagExitsNonZeroWithOneLine) {
  std::string dir_template =
      (std::filesystem::temp_directory_path() / "pigstream-config-XXXXXX").string();
  ASSERT_TRUE(::mkdtemp(dir_template.data()));
  const std::filesystem::path dir = dir_template;
  { std::ofstream(dir / "config.json") << R"({"max_subjects":1,"log_level":"debug"})"; }
  auto server = start_server({"--config", (dir / "config.json").string()}, dir / "run");
  ASSERT_TRUE(server);
  UdpSender udp(server->ports().ingest_udp);
  ASSERT_TRUE(udp.send(marker_message("S01", 1)));
  ASSERT_TRUE(udp.send(marker_message("S02", 1)));
  EXPECT_TRUE(eventually([&] {
    return metric(server->ports().http,
                  "pigstream_frames_dropped_total{subject=\"\",reason=\"limit\"}") == 1.0;
  }));
  EXPECT_EQ(server->stop(SIGINT), 0);
  std::string error;
  auto bad = ServerProcess::start({"--up-axis", "X"}, &error, dir / "bad", 3s);
  EXPECT_FALSE(bad);
  EXPECT_NE(error.find("--up-axis"), std::string::npos) << error;
  std::filesystem::remove_all(dir);
}

// Each thread's nice value, from /proc (field 19 of stat, after the parenthesised name).
std::map<int, int> thread_nice(int pid) {
  std::map<int, int> out;
  for (const auto& t :
       std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/task")) {
    std::ifstream in(t.path() / "stat");
    std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::istringstream rest(stat.substr(stat.rfind(')') + 2));
    std::string field;
    for (int i = 3; i <= 19 && rest >> field; ++i) {
    }
    out[std::stoi(t.path().filename().string())] = std::stoi(field);
  }
  return out;
}

// Whether this process may lower a thread's nice to `nice` (tried on a thread of its own:
// on Linux nice is per thread, so the test's other threads keep theirs).
bool may_set_nice(int nice) {
  bool ok = false;
  std::thread([&] { ok = ::setpriority(PRIO_PROCESS, 0, nice) == 0; }).join();
  return ok;
}

TEST(ServerThreads, FrameThreadsTakeTheirNiceAndSubscriberThreadsKeepTheOneTheyStartedWith) {
  const int base = ::getpriority(PRIO_PROCESS, 0);  // what the server starts with
  if (base <= -3) GTEST_SKIP() << "the test runs at nice " << base << ", already <= -3";
  const bool allowed = may_set_nice(-3);
  auto server = start_server({"--frame-nice", "-3", "--threads", "2", "--subscriber-threads", "2"});
  ASSERT_TRUE(server);
  // Main (which runs the frame context), one more frame thread, two subscriber threads.
  ASSERT_TRUE(eventually([&] {
    return server->log().find("frame threads: nice") != std::string::npos &&
           thread_nice(server->pid()).size() >= 4;
  }));
  const auto nice = thread_nice(server->pid());
  int at_wanted = 0, at_base = 0;
  for (const auto& [tid, n] : nice) {
    at_wanted += n == -3;
    at_base += n == base;
  }
  if (allowed) {
    EXPECT_EQ(nice.at(server->pid()), -3);  // the main thread runs the frame context
    EXPECT_EQ(at_wanted, 2);                // it and the second frame thread
    EXPECT_EQ(at_base, static_cast<int>(nice.size()) - 2);
  } else {
    EXPECT_NE(server->log().find("cannot set -3"), std::string::npos) << server->log();
    EXPECT_EQ(at_base, static_cast<int>(nice.size())) << "refused, so left as started";
  }
  EXPECT_EQ(server->stop(SIGTERM), 0);

  auto plain = start_server({"--frame-nice", "0"});
  ASSERT_TRUE(plain);
  for (const auto& [tid, n] : thread_nice(plain->pid())) EXPECT_EQ(n, base) << tid;
  EXPECT_EQ(plain->log().find("frame threads"), std::string::npos) << plain->log();
}

}  // namespace
