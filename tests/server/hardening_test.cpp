// Issue 11 against the real pigstream-server: file descriptor exhaustion and connection
// caps, closed sessions not kept by idle subjects, the token and the Origin/Host checks,
// the limits, the subject allow-list and expiry, frame-number jumps, state-dir hygiene,
// /metrics at many subjects, and persistence under SIGKILL and an unwritable state dir.
// Each test fails when the protection it names is removed (docs/security.md).
#include "harness.hpp"

#include "pigstream/protocol/messages.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <sys/socket.h>
#include <unistd.h>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

namespace {

using namespace std::chrono_literals;
using pigstream::testing::eventually;
using pigstream::testing::http_get;
using pigstream::testing::http_request;
using pigstream::testing::http_request_with;
using pigstream::testing::LineClient;
using pigstream::testing::metric;
using pigstream::testing::ServerProcess;
using pigstream::testing::UdpSender;
namespace core = pigstream::core;
namespace protocol = pigstream::protocol;
using json = nlohmann::json;

std::unique_ptr<ServerProcess> server_with(const std::vector<std::string>& args,
                                           std::filesystem::path dir = {}, int fd_limit = 0) {
  std::string error;
  auto s = ServerProcess::start(args, &error, std::move(dir), 30s, fd_limit);
  EXPECT_TRUE(s) << error;
  return s;
}

// Every marker at a fixed place (the kinematics do not matter here, only that a forced
// lock accepts it).
std::string frame_message(std::string_view subject, std::int64_t n) {
  core::MarkerFrame f;
  f.frame = n;
  f.time = static_cast<double>(n) / 100.0;
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    const auto k = static_cast<double>(i);
    f.set(static_cast<core::Marker>(i),
          core::Vec3(40.0 * std::fmod(k, 6.0), 70.0 * std::fmod(k, 4.0), 950.0 + 22.0 * k));
  }
  std::string s;
  protocol::encode_markers(subject, f, s);
  return s;
}

std::filesystem::path temp_dir(std::string_view what) {
  std::string t =
      (std::filesystem::temp_directory_path() / ("pigstream-" + std::string(what) + "-XXXXXX"))
          .string();
  EXPECT_TRUE(::mkdtemp(t.data()));
  return t;
}

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// utime + stime of a process, seconds.
double cpu_seconds(int pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::istringstream fields(stat.substr(stat.rfind(')') + 2));
  std::string f;
  double ticks = 0;
  for (int i = 3; i <= 15 && fields >> f; ++i) {
    if (i == 14 || i == 15) ticks += std::stod(f);
  }
  return ticks / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

std::size_t count_lines(const std::string& s) {
  return static_cast<std::size_t>(std::count(s.begin(), s.end(), '\n'));
}

// ------------------------------------------------------------------ descriptors (item 3)

TEST(HardeningConnections, TheConnectionCapKeepsHealthReachableWhenAFloodWouldExhaustDescriptors) {
  // 256 descriptors: --max-connections 0 derives (256 - 64) / 4 = 48 per listener.
  auto server = server_with({}, {}, 256);
  ASSERT_TRUE(server);
  EXPECT_EQ(metric(server->ports().http, "pigstream_limit{limit=\"connections\"}"), 48.0);
  std::vector<std::unique_ptr<LineClient>> flood;
  for (int i = 0; i < 300; ++i) {
    if (auto c = LineClient::connect(server->ports().subscribe_tcp)) flood.push_back(std::move(c));
  }
  pigstream::testing::sleep_for_ms(300);
  const auto health = http_get(server->ports().http, "/health");
  EXPECT_EQ(health.status, 200) << "/health unreachable during a connection flood";
  EXPECT_GE(metric(server->ports().http, "pigstream_limit_hits_total{limit=\"connections\"}"),
            200.0);
  EXPECT_EQ(metric(server->ports().http, "pigstream_subscribers{transport=\"tcp\"}"), 48.0);
  flood.clear();
  // Slots are given back: a new subscriber gets in.
  EXPECT_TRUE(eventually([&] {
    return metric(server->ports().http, "pigstream_subscribers{transport=\"tcp\"}") == 0.0;
  }));
  auto late = LineClient::connect(server->ports().subscribe_tcp);
  ASSERT_TRUE(late);
  EXPECT_TRUE(eventually([&] {
    return metric(server->ports().http, "pigstream_subscribers{transport=\"tcp\"}") == 1.0;
  }));
  // Logged once (rate-limited), not once per refused connection.
  const std::string log = server->log();
  std::size_t hits = 0;
  for (auto at = log.find("limit connections reached"); at != std::string::npos;
       at = log.find("limit connections reached", at + 1))
    ++hits;
  EXPECT_LE(hits, 2u);
}

TEST(HardeningConnections, OutOfDescriptorsTheAcceptLoopWaitsInsteadOfSpinning) {
#if defined(__SANITIZE_ADDRESS__)
  // The sanitizer build (address,undefined) cannot run out of descriptors: UBSan's vptr check
  // probes memory through a pipe, and with no descriptor left it reports every virtual call
  // (an error_category's, in Boost.System) as "invalid vptr" and stops the server. The
  // Release suite runs this test.
  GTEST_SKIP() << "UBSan's vptr check needs a free descriptor; run in the Release suite";
#endif
  // No effective cap: the flood exhausts the 128 descriptors.
  auto server = server_with({"--max-connections", "100000"}, {}, 128);
  ASSERT_TRUE(server);
  std::vector<std::unique_ptr<LineClient>> flood;
  for (int i = 0; i < 200; ++i) {
    if (auto c = LineClient::connect(server->ports().subscribe_tcp)) flood.push_back(std::move(c));
  }
  pigstream::testing::sleep_for_ms(300);
  const std::size_t lines_before = count_lines(server->log());
  const double cpu_before = cpu_seconds(server->pid());
  pigstream::testing::sleep_for_ms(1000);
  const double cpu = cpu_seconds(server->pid()) - cpu_before;
  const std::size_t lines = count_lines(server->log()) - lines_before;
  EXPECT_LT(cpu, 0.1) << "the accept loop spins out of descriptors";
  EXPECT_LE(lines, 3u) << "accept failures are logged per attempt";
  flood.clear();
  EXPECT_TRUE(eventually([&] { return http_get(server->ports().http, "/health").status == 200; }));
  EXPECT_GE(metric(server->ports().http, "pigstream_limit_hits_total{limit=\"file_descriptors\"}"),
            1.0);
}

// ------------------------------------------------------------------ sessions (item 4)

TEST(HardeningSessions, ClosedSubscribersAreNotKeptByIdleSubjects) {
  auto server = server_with({});
  ASSERT_TRUE(server);
  UdpSender udp(server->ports().ingest_udp);
  for (int i = 0; i < 32; ++i) {
    ASSERT_TRUE(udp.send(frame_message("Idle" + std::to_string(i), 1)));
    pigstream::testing::sleep_for_us(200);
  }
  ASSERT_TRUE(
      eventually([&] { return metric(server->ports().http, "pigstream_subjects") == 32.0; }));
  for (int i = 0; i < 300; ++i) {
    auto c = LineClient::connect(server->ports().subscribe_tcp);
    ASSERT_TRUE(c);
    ASSERT_TRUE(c->read_line(5s)) << "no calibration message";  // attached to every subject
  }
  // The idle subjects receive no frame: only the close itself may release the sessions.
  EXPECT_TRUE(eventually([&] {
    return metric(server->ports().http, "pigstream_subscriber_sessions") <= 2.0;
  })) << metric(server->ports().http, "pigstream_subscriber_sessions").value_or(-1)
      << " session objects kept";
}

// ------------------------------------------------------------------ access (item 5)

TEST(HardeningAccess, TheTokenGuardsApiMetricsWsAndTcpSubscribersAndIsNeverLogged) {
  const std::string token = "pig-Secret-4711";
  auto server = server_with({"--token", token});
  ASSERT_TRUE(server);
  const auto http = server->ports().http;
  EXPECT_EQ(http_get(http, "/api/subjects").status, 401);
  EXPECT_EQ(http_get(http, "/metrics").status, 401);
  EXPECT_EQ(http_get(http, "/api/subjects?token=wrong").status, 401);
  EXPECT_EQ(http_get(http, "/health").status, 200);
  EXPECT_EQ(http_get(http, "/").status, 200);  // the display's page itself
  EXPECT_EQ(http_get(http, "/api/subjects?token=" + token).status, 200);
  EXPECT_EQ(http_request_with(http, "GET", "/api/subjects",
                              "Host: 127.0.0.1\r\nAuthorization: Bearer " + token + "\r\n")
                .status,
            200);
  EXPECT_EQ(http_request(http, "POST", "/api/subjects/S01/calibration/start").status, 401);
  EXPECT_EQ(http_get(http, "/api/subjects/S01?token=" + token).status, 404);
  // /ws: the upgrade is refused without the token, accepted with it in the query.
  const std::string upgrade =
      " HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";
  EXPECT_EQ(pigstream::testing::http_exchange(http, "GET /ws" + upgrade, 3s).status, 401);
  EXPECT_EQ(pigstream::testing::http_exchange(http, "GET /ws?token=" + token + upgrade, 3s).status,
            101);
  // TCP subscribers: a first line that is not the auth message is answered and closed.
  auto bad = LineClient::connect(server->ports().subscribe_tcp);
  ASSERT_TRUE(bad);
  ASSERT_TRUE(bad->send(R"({"type":"auth","token":"nope"})"
                        "\n"));
  const auto refused = bad->read_line(5s);
  ASSERT_TRUE(refused);
  EXPECT_NE(refused->find("wrong token"), std::string::npos) << *refused;
  EXPECT_TRUE(bad->wait_closed(5s));
  auto good = LineClient::connect(server->ports().subscribe_tcp);
  ASSERT_TRUE(good);
  UdpSender udp(server->ports().ingest_udp);
  ASSERT_TRUE(udp.send(frame_message("S02", 1)));
  ASSERT_TRUE(eventually([&] {
    return http_get(http, "/api/subjects?token=" + token).body.find("S02") != std::string::npos;
  }));
  pigstream::testing::sleep_for_ms(200);
  EXPECT_FALSE(good->read_line(300ms)) << "sent before authenticating";
  ASSERT_TRUE(good->send(R"({"type":"auth","token":")" + token + "\"}\n"));
  const auto first = good->read_line(5s);
  ASSERT_TRUE(first);
  EXPECT_NE(first->find("\"subject\":\"S02\""), std::string::npos) << *first;
  const auto m = http_get(http, "/metrics?token=" + token);
  ASSERT_EQ(m.status, 200);
  EXPECT_GE(metric(m.body, "pigstream_refused_total{reason=\"token\"}"), 6.0);
  EXPECT_EQ(server->log().find(token), std::string::npos) << "the token is in the log";
}

TEST(HardeningAccess, ANonLoopbackBindNeedsATokenUnlessWaived) {
  std::string error;
  auto refused = ServerProcess::start({"--bind", "0.0.0.0"}, &error, {}, 10s);
  EXPECT_FALSE(refused);
  EXPECT_NE(error.find("--token"), std::string::npos) << error;
  auto waived = server_with({"--bind", "0.0.0.0", "--allow-no-token", "true"});
  EXPECT_TRUE(waived);
  auto with_token = server_with({"--bind", "0.0.0.0", "--token", "t0ken-for-the-lab"});
  ASSERT_TRUE(with_token);
  EXPECT_EQ(http_get(with_token->ports().http, "/api/subjects").status, 401);
}

TEST(HardeningAccess, CrossOriginRequestsAndForeignHostsAreRefused) {
  auto server = server_with({"--allowed-origins", "http://lab.example:8080"});
  ASSERT_TRUE(server);
  const auto http = server->ports().http;
  const std::string host = "Host: 127.0.0.1:" + std::to_string(http) + "\r\n";
  // A web page elsewhere POSTs text/plain (no preflight): refused, nothing created.
  const auto cross = http_request_with(http, "POST", "/api/subjects/S01/calibration/start",
                                       host +
                                           "Origin: http://evil.example\r\n"
                                           "Content-Type: text/plain\r\n",
                                       "x");
  EXPECT_EQ(cross.status, 403) << cross.body;
  EXPECT_EQ(http_get(http, "/api/subjects/S01").status, 404);
  // The display's own origin, and a listed one, pass.
  EXPECT_EQ(http_request_with(http, "POST", "/api/subjects/S01/calibration/start",
                              host + "Origin: http://127.0.0.1:" + std::to_string(http) + "\r\n")
                .status,
            200);
  EXPECT_EQ(
      http_request_with(http, "GET", "/api/subjects", host + "Origin: http://lab.example:8080\r\n")
          .status,
      200);
  // /ws from a foreign origin.
  const auto ws = pigstream::testing::http_exchange(
      http,
      "GET /ws HTTP/1.1\r\n" + host +
          "Origin: http://evil.example\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
          "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n",
      3s);
  EXPECT_EQ(ws.status, 403);
  // DNS rebinding: a foreign name resolving to 127.0.0.1.
  EXPECT_EQ(http_request_with(http, "GET", "/api/subjects", "Host: evil.example:80\r\n").status,
            403);
  EXPECT_EQ(metric(http, "pigstream_refused_total{reason=\"origin\"}"), 2.0);
  EXPECT_EQ(metric(http, "pigstream_refused_total{reason=\"host\"}"), 1.0);
}

TEST(HardeningLimits, HeaderMessageAndSubscriberLimitsAreEnforcedCountedAndReported) {
  auto server = server_with(
      {"--max-header-bytes", "1024", "--max-message-bytes", "512", "--max-subscribers", "2"});
  ASSERT_TRUE(server);
  const auto http = server->ports().http;
  const auto big = http_request_with(
      http, "GET", "/api/subjects", "Host: 127.0.0.1\r\nX-Pad: " + std::string(2000, 'a') + "\r\n");
  EXPECT_EQ(big.status, 431);
  EXPECT_EQ(metric(http, "pigstream_limit_hits_total{limit=\"header_bytes\"}"), 1.0);
  UdpSender udp(server->ports().ingest_udp);
  ASSERT_TRUE(udp.send(std::string(600, ' ')));
  EXPECT_TRUE(eventually(
      [&] { return metric(http, "pigstream_limit_hits_total{limit=\"message_bytes\"}") == 1.0; }));
  EXPECT_EQ(metric(http, "pigstream_limit{limit=\"message_bytes\"}"), 512.0);
  auto a = LineClient::connect(server->ports().subscribe_tcp);
  auto b = LineClient::connect(server->ports().subscribe_tcp);
  ASSERT_TRUE(
      eventually([&] { return metric(http, "pigstream_subscribers{transport=\"tcp\"}") == 2.0; }));
  auto c = LineClient::connect(server->ports().subscribe_tcp);
  ASSERT_TRUE(c);
  const auto answer = c->read_line(5s);
  ASSERT_TRUE(answer);
  EXPECT_NE(answer->find("max-subscribers"), std::string::npos) << *answer;
  EXPECT_TRUE(c->wait_closed(5s));
  EXPECT_EQ(metric(http, "pigstream_limit_hits_total{limit=\"subscribers\"}"), 1.0);
}

// ------------------------------------------------------------------ subjects (item 6)

TEST(HardeningSubjects, OnlyListedNamesBecomeSubjectsAndIdleJunkExpires) {
  auto listed = server_with({"--subjects", "S01,S02"});
  ASSERT_TRUE(listed);
  UdpSender udp(listed->ports().ingest_udp);
  ASSERT_TRUE(udp.send(frame_message("Junk", 1)));
  ASSERT_TRUE(udp.send(frame_message("S01", 1)));
  ASSERT_TRUE(
      eventually([&] { return metric(listed->ports().http, "pigstream_subjects") == 1.0; }));
  EXPECT_TRUE(eventually([&] {
    return metric(listed->ports().http, "pigstream_refused_total{reason=\"subject\"}") == 1.0;
  }));
  EXPECT_EQ(http_request(listed->ports().http, "POST", "/api/subjects/X/calibration/start").status,
            400);

  auto expiring = server_with({"--subject-expiry-s", "1", "--max-subjects", "3"});
  ASSERT_TRUE(expiring);
  const auto http = expiring->ports().http;
  UdpSender udp2(expiring->ports().ingest_udp);
  for (const char* junk : {"J1", "J2"}) ASSERT_TRUE(udp2.send(frame_message(junk, 1)));
  ASSERT_EQ(
      http_request(http, "PUT", "/api/subjects/Real/measurements", R"({"LElbowWidth":80})").status,
      200);
  ASSERT_TRUE(eventually([&] { return metric(http, "pigstream_subjects") == 3.0; }));
  EXPECT_EQ(http_request(http, "POST", "/api/subjects/Other/calibration/start").status, 409);
  // The junk goes; the configured subject stays, and a real one then gets a slot.
  EXPECT_TRUE(eventually([&] { return metric(http, "pigstream_subjects") == 1.0; }, 10s));
  EXPECT_EQ(metric(http, "pigstream_subjects_expired_total"), 2.0);
  EXPECT_EQ(http_get(http, "/api/subjects/Real").status, 200);
  EXPECT_EQ(http_request(http, "POST", "/api/subjects/Other/calibration/start").status, 200);
}

// ------------------------------------------------------------------ frame numbers (item 7)

TEST(HardeningFrames, AForgedFrameNumberNeitherMakesRealFramesLateNorDrivesLost) {
  auto server = server_with({"--max-frame-jump", "100"});
  ASSERT_TRUE(server);
  const auto http = server->ports().http;
  UdpSender udp(server->ports().ingest_udp);
  auto send = [&](std::int64_t n) {
    ASSERT_TRUE(udp.send(frame_message("S01", n)));
    pigstream::testing::sleep_for_us(300);
  };
  for (int i = 1; i <= 20; ++i) send(i);
  send(20 + 1000);  // forged: a jump of 1000
  for (int i = 21; i <= 60; ++i) send(i);
  send(9'000'000'000'000'000);  // forged: far ahead (the wire allows +-(2^53-1))
  for (int i = 61; i <= 80; ++i) send(i);
  ASSERT_TRUE(eventually([&] {
    return metric(http, "pigstream_frames_in_total{subject=\"S01\",transport=\"udp\"}") == 82.0;
  }));
  ASSERT_TRUE(eventually([&] {
    const auto j = json::parse(http_get(http, "/api/subjects/S01").body, nullptr, false);
    return j.is_object() && j["counters"]["frames_processed"] == 82;
  })) << http_get(http, "/api/subjects/S01").body;
  EXPECT_EQ(metric(http, "pigstream_frames_dropped_total{subject=\"S01\",reason=\"late\"}"), 0.0);
  EXPECT_EQ(metric(http, "pigstream_frames_dropped_total{subject=\"S01\",reason=\"lost\"}"), 0.0);
  EXPECT_EQ(metric(http, "pigstream_sequences_total{subject=\"S01\"}"), 5.0);
}

// ------------------------------------------------------------------ /metrics (item 8)

TEST(HardeningMetrics, ManySubjectsAreSummedBeyondThePerSubjectSeriesCap) {
  auto server = server_with({"--max-subjects", "100000", "--metrics-max-subjects", "10"});
  ASSERT_TRUE(server);
  UdpSender udp(server->ports().ingest_udp);
  for (int i = 0; i < 300; ++i) {
    ASSERT_TRUE(udp.send(frame_message("Many" + std::to_string(i), 1)));
    pigstream::testing::sleep_for_us(200);
  }
  const auto http = server->ports().http;
  ASSERT_TRUE(eventually([&] {
    return metric(http, "pigstream_all_subjects_total{counter=\"frames_in\",transport=\"udp\"}") ==
           300.0;
  }));
  const auto m = http_get(http, "/metrics");
  ASSERT_EQ(m.status, 200);
  std::size_t series = 0;
  for (auto at = m.body.find("\npigstream_frames_out_total{"); at != std::string::npos;
       at = m.body.find("\npigstream_frames_out_total{", at + 1))
    ++series;
  EXPECT_EQ(series, 10u);
  EXPECT_EQ(metric(m.body, "pigstream_metrics_subjects_omitted"), 290.0);
  EXPECT_EQ(metric(m.body, "pigstream_subjects"), 300.0);
  EXPECT_LT(m.body.size(), 20000u);
}

// ------------------------------------------------------------------ state dir (item 8)

TEST(HardeningState, AFileNamedForAnotherSubjectIsRefusedAndStaleTmpFilesAreRemoved) {
  const auto dir = temp_dir("misnamed");
  const auto state = dir / "state";
  std::filesystem::create_directories(state);
  {
    auto server = server_with({"--state-dir", state.string()}, dir / "first");
    ASSERT_TRUE(server);
    const auto http = server->ports().http;
    ASSERT_EQ(http_request(http, "POST", "/api/subjects/S01/calibration/start").status, 200);
    UdpSender udp(server->ports().ingest_udp);
    ASSERT_TRUE(udp.send(frame_message("S01", 1)));
    ASSERT_TRUE(eventually(
        [&] { return metric(http, "pigstream_frames_out_total{subject=\"S01\"}") == 1.0; }));
    ASSERT_EQ(http_request(http, "POST", "/api/subjects/S01/calibration/lock", R"({"force":true})")
                  .status,
              200);
  }
  std::filesystem::rename(state / "S01.calibration.json", state / "S02.calibration.json");
  { std::ofstream(state / "S03.calibration.json.tmp") << "{\"half\":"; }
  auto second = server_with({"--state-dir", state.string()}, dir / "second");
  ASSERT_TRUE(second);
  EXPECT_EQ(http_get(second->ports().http, "/api/subjects/S01").status, 404);
  EXPECT_EQ(http_get(second->ports().http, "/api/subjects/S02").status, 404);
  EXPECT_NE(second->log().find("holds subject 'S01', not 'S02'"), std::string::npos)
      << second->log();
  EXPECT_FALSE(std::filesystem::exists(state / "S03.calibration.json.tmp"));
  second.reset();
  std::filesystem::remove_all(dir);
}

// Locks S01 on one frame (forced) with LElbowWidth `width`.
void lock_once(const ServerProcess& server, int width) {
  const auto http = server.ports().http;
  ASSERT_EQ(http_request(http, "PUT", "/api/subjects/S01/measurements",
                         "{\"LElbowWidth\":" + std::to_string(width) + "}")
                .status,
            200);
  ASSERT_EQ(http_request(http, "POST", "/api/subjects/S01/calibration/start").status, 200);
  UdpSender udp(server.ports().ingest_udp);
  const auto before = metric(http, "pigstream_frames_out_total{subject=\"S01\"}").value_or(0);
  ASSERT_TRUE(udp.send(frame_message("S01", 1)));
  ASSERT_TRUE(eventually(
      [&] { return metric(http, "pigstream_frames_out_total{subject=\"S01\"}") == before + 1; }));
  ASSERT_EQ(
      http_request(http, "POST", "/api/subjects/S01/calibration/lock", R"({"force":true})").status,
      200);
}

TEST(HardeningState, SigkillDuringBurstsOfLocksLeavesTheOldOrTheNewCalibration) {
  const auto dir = temp_dir("sigkill");
  const auto state = dir / "state";
  {
    auto server = server_with({"--state-dir", state.string()}, dir / "setup");
    ASSERT_TRUE(server);
    lock_once(*server, 70);
  }
  for (int round = 0; round < 5; ++round) {
    auto server =
        server_with({"--state-dir", state.string()}, dir / ("round" + std::to_string(round)));
    ASSERT_TRUE(server);
    const auto http = server->ports().http;
    ASSERT_EQ(json::parse(http_get(http, "/api/subjects/S01").body)["state"], "tracking")
        << "round " << round << ": " << server->log();
    // A burst of re-saves (a locked calibration is saved again on every change), killed
    // in the middle.
    std::atomic<bool> stop{false};
    std::thread burst([&] {
      for (int h = 1; !stop.load(); ++h) {
        http_request(http, "PUT", "/api/subjects/S01/measurements",
                     "{\"HeadOffsetPolicy\":" + std::to_string(0.001 * (h % 1000)) + "}", 1s);
      }
    });
    pigstream::testing::sleep_for_ms(100 + 37 * round);
    EXPECT_EQ(server->stop(SIGKILL), 128 + SIGKILL);
    stop = true;
    burst.join();
    for (const auto& e : std::filesystem::directory_iterator(state)) {
      const std::string name = e.path().filename().string();
      if (name.ends_with(".tmp")) continue;  // removed by the next start
      const auto j = json::parse(read_text(e.path()), nullptr, false);
      EXPECT_FALSE(j.is_discarded()) << name << " is corrupt after SIGKILL";
    }
  }
  auto last = server_with({"--state-dir", state.string()}, dir / "last");
  ASSERT_TRUE(last);
  const auto j = json::parse(http_get(last->ports().http, "/api/subjects/S01").body);
  EXPECT_EQ(j["state"], "tracking");
  EXPECT_TRUE(j["HeadOffsetPolicy"].is_number()) << j.dump();  // one of the burst's values
  UdpSender udp(last->ports().ingest_udp);
  ASSERT_TRUE(udp.send(frame_message("S01", 5)));
  EXPECT_TRUE(eventually([&] {
    return metric(last->ports().http, "pigstream_frames_out_total{subject=\"S01\"}") == 1.0;
  })) << "tracking does not resume";
  EXPECT_EQ(last->log().find("ignored"), std::string::npos) << last->log();
  last.reset();
  std::filesystem::remove_all(dir);
}

TEST(HardeningState, ALockThatCannotBeWrittenAnswersAnErrorAndKeepsTheOldFile) {
  // Works as root (CI): the temporary file's path is taken by a directory, so the write
  // fails whatever the permissions (as on a full or read-only disk).
  const auto dir = temp_dir("unwritable");
  const auto state = dir / "state";
  auto server = server_with({"--state-dir", state.string()}, dir / "run");
  ASSERT_TRUE(server);
  lock_once(*server, 75);
  const std::string old_bytes = read_text(state / "S01.calibration.json");
  ASSERT_FALSE(old_bytes.empty());
  std::filesystem::create_directory(state / "S01.calibration.json.tmp");
  const auto http = server->ports().http;
  ASSERT_EQ(http_request(http, "POST", "/api/subjects/S01/calibration/start").status, 200);
  UdpSender udp(server->ports().ingest_udp);
  ASSERT_TRUE(udp.send(frame_message("S01", 100)));
  ASSERT_TRUE(eventually(
      [&] { return metric(http, "pigstream_frames_out_total{subject=\"S01\"}") == 2.0; }));
  const auto r =
      http_request(http, "POST", "/api/subjects/S01/calibration/lock", R"({"force":true})");
  EXPECT_EQ(r.status, 500) << r.body;
  EXPECT_NE(r.body.find("not saved"), std::string::npos) << r.body;
  EXPECT_EQ(read_text(state / "S01.calibration.json"), old_bytes);
  // A state dir that cannot exist (its parent is a regular file): an error, no crash.
  { std::ofstream(dir / "plain-file") << "x"; }
  auto nowhere = server_with({"--state-dir", (dir / "plain-file" / "state").string()}, dir / "n");
  ASSERT_TRUE(nowhere);
  ASSERT_EQ(
      http_request(nowhere->ports().http, "POST", "/api/subjects/S01/calibration/start").status,
      200);
  UdpSender udp2(nowhere->ports().ingest_udp);
  ASSERT_TRUE(udp2.send(frame_message("S01", 1)));
  ASSERT_TRUE(eventually([&] {
    return metric(nowhere->ports().http, "pigstream_frames_out_total{subject=\"S01\"}") == 1.0;
  }));
  EXPECT_EQ(http_request(nowhere->ports().http, "POST", "/api/subjects/S01/calibration/lock",
                         R"({"force":true})")
                .status,
            500);
  EXPECT_TRUE(nowhere->running());
  server.reset();
  nowhere.reset();
  std::filesystem::remove_all(dir);
}

}  // namespace
