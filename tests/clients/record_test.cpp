// pigstream-record against the real server: --frames stops exactly, SIGINT writes every
// line received and exits 0, --seconds ends a quiet session, reconnects after a server
// restart, bad arguments fail in one line. Replays go over TCP where counts must be exact.
#include "harness.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/c3d_write.hpp"
#include "programs.hpp"
#include "refdata.hpp"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <csignal>
#include <fstream>
#include <random>

namespace fs = std::filesystem;
using namespace pigstream::testing;
using namespace std::chrono_literals;

namespace {

const fs::path kReplay = bin_dir() / "pigstream-replay";
const fs::path kRecord = bin_dir() / "pigstream-record";

struct Session {
  fs::path dir;
  std::unique_ptr<ServerProcess> server;
  std::string ports_file() const { return server->ports_file(); }
};

Session start_session(const std::string& name) {
  Session s{fresh_dir(name), nullptr};
  std::string error;
  s.server = ServerProcess::start({}, &error, s.dir / "server");
  EXPECT_TRUE(s.server) << error;
  return s;
}

bool subscribed(const Program& p) { return p.err().find("subscribed to") != std::string::npos; }

// Replays the synthetic session (1700 frames) over TCP to the server of `ports_file`.
void replay_synthetic(const Session& s, const std::string& ports_file) {
  std::string err;
  ASSERT_EQ(
      run_program(kReplay,
                  {"--synthetic", "--transport", "tcp", "--ports-file", ports_file, "--speed", "8"},
                  s.dir, "replay", 60s, &err),
      0)
      << err;
}

// True once `rec` (started with --summary-every 0.1) has logged that it received `n` kinematics
// frames: its own count, not the server's, so a loaded machine cannot make it early.
bool recorder_received(const Program& rec, std::size_t n) {
  std::string needle = " ";
  needle += std::to_string(n);
  needle += " kinematics frames (";
  return rec.err().find(needle) != std::string::npos;
}

// Streams the synthetic session (1700 frames) over TCP, waits until `rec` (started with
// --summary-every 0.1) has received every frame, then SIGINTs it at once (its periodic flush has
// not necessarily run) and expects exit 0.
void replay_synthetic_then_stop(const Session& s, Program& rec) {
  replay_synthetic(s, s.ports_file());
  if (::testing::Test::HasFatalFailure()) return;
  ASSERT_TRUE(eventually([&] { return recorder_received(rec, 1700); }, 30s)) << rec.err();
  rec.signal(SIGINT);
  ASSERT_EQ(rec.wait(10s), 0) << rec.err();
}

pigstream::core::Result<pigstream::protocol::C3dFile> read_c3d(const fs::path& p) {
  const std::string bytes = read_text(p);
  return pigstream::protocol::parse_c3d(
      std::span(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()));
}

// The C3D point `label` of C3D frame index `i`, as stored; nullopt when invalid.
std::optional<std::array<double, 3>> c3d_point(const pigstream::protocol::C3dFile& f, std::size_t i,
                                               const std::string& label) {
  const auto p = f.point_index(label);
  if (!p) return std::nullopt;
  const std::size_t idx = i * f.point_count() + *p;
  if (!f.valid[idx]) return std::nullopt;
  return std::array<double, 3>{f.xyz[idx * 3], f.xyz[idx * 3 + 1], f.xyz[idx * 3 + 2]};
}

std::optional<std::array<double, 3>> as_stored(const nlohmann::json& v) {
  if (v.is_null()) return std::nullopt;
  std::array<double, 3> out{};
  for (std::size_t c = 0; c < 3; ++c) {
    out[c] = static_cast<double>(static_cast<float>(v[c].get<double>()));
  }
  // A valid (0, 0, 0) is stored nudged (protocol/c3d_write.hpp).
  if (out[0] == 0 && out[1] == 0 && out[2] == 0) {
    out[2] = static_cast<double>(pigstream::protocol::kValidOrigin);
  }
  return out;
}

}  // namespace

TEST(Record, FramesStopsAfterExactlyNKinematicsFrames) {
  auto s = start_session("frames");
  ASSERT_TRUE(s.server);
  Program rec(
      kRecord,
      {"--ports-file", s.ports_file(), "--frames", "250", "--out", (s.dir / "rec.jsonl").string()},
      s.dir, "record");
  ASSERT_TRUE(eventually([&] { return subscribed(rec); }, 10s)) << rec.err();
  Program replay(
      kReplay,
      {"--synthetic", "--transport", "tcp", "--ports-file", s.ports_file(), "--speed", "4"}, s.dir,
      "replay");
  ASSERT_EQ(rec.wait(60s), 0) << rec.err();
  const auto lines = read_lines(s.dir / "rec.jsonl");
  EXPECT_EQ(lines_of_type(lines, "kinematics").size(), 250u);
  EXPECT_EQ(lines.size(),
            lines_of_type(lines, "kinematics").size() + lines_of_type(lines, "calibration").size());
  EXPECT_EQ(replay.wait(60s), 0) << replay.err();
}

TEST(Record, SigintWritesEveryLineReceivedAndExitsZero) {
  auto s = start_session("sigint");
  ASSERT_TRUE(s.server);
  Program rec(kRecord,
              {"--ports-file", s.ports_file(), "--parts", "angles", "--summary-every", "0.1",
               "--out", (s.dir / "rec.jsonl").string()},
              s.dir, "record");
  ASSERT_TRUE(eventually([&] { return subscribed(rec); }, 10s)) << rec.err();
  replay_synthetic_then_stop(s, rec);
  if (HasFatalFailure()) return;
  const std::string text = read_text(s.dir / "rec.jsonl");
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n');
  const auto lines = read_lines(s.dir / "rec.jsonl");
  for (const auto& l : lines)
    EXPECT_FALSE(nlohmann::json::parse(l, nullptr, false).is_discarded()) << l;
  const auto kin = lines_of_type(lines, "kinematics");
  ASSERT_EQ(kin.size(), 1700u);
  EXPECT_EQ(nlohmann::json::parse(kin.back())["frame"], 1400);  // the trial's last frame
  EXPECT_NE(rec.err().find("recorded 1700 kinematics frames"), std::string::npos) << rec.err();
}

TEST(Record, SecondsEndsTheSessionWithoutFrames) {
  auto s = start_session("seconds");
  ASSERT_TRUE(s.server);
  const auto start = std::chrono::steady_clock::now();
  std::string err;
  const int rc = run_program(
      kRecord,
      {"--ports-file", s.ports_file(), "--seconds", "1", "--out", (s.dir / "rec.jsonl").string()},
      s.dir, "record", 20s, &err);
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(rc, 0) << err;
  EXPECT_GE(elapsed, 0.9);
  EXPECT_LT(elapsed, 5.0);
  EXPECT_TRUE(lines_of_type(read_lines(s.dir / "rec.jsonl"), "kinematics").empty());
}

TEST(Record, ReconnectsWhenTheServerRestartsAndKeepsRecording) {
  auto s = start_session("reconnect");
  ASSERT_TRUE(s.server);
  const auto ports = s.server->ports();
  Program rec(kRecord,
              {"--port", std::to_string(ports.subscribe_tcp), "--frames", "1700", "--out",
               (s.dir / "rec.jsonl").string()},
              s.dir, "record");
  ASSERT_TRUE(eventually([&] { return subscribed(rec); }, 10s)) << rec.err();
  ASSERT_TRUE(s.server->stop(SIGTERM).has_value());
  ASSERT_TRUE(
      eventually([&] { return rec.err().find("connection lost") != std::string::npos; }, 10s))
      << rec.err();
  // A second server on the same subscriber port (the harness takes port 0 only).
  fs::create_directories(s.dir / "server2");
  const auto ports2 = s.dir / "server2" / "ports.json";
  Program second(bin_dir() / "pigstream-server",
                 {"--ingest-udp", "0", "--ingest-tcp", "0", "--http", "0", "--subscribe-tcp",
                  std::to_string(ports.subscribe_tcp), "--ports-file", ports2.string()},
                 s.dir / "server2", "server");
  if (!eventually([&] { return fs::exists(ports2); }, 10s))
    GTEST_SKIP() << "could not restart: " << second.err();
  ASSERT_TRUE(
      eventually([&] { return rec.err().find("reconnected to") != std::string::npos; }, 20s))
      << rec.err();
  // "reconnected to" is logged at connect: wait until the second server has registered the
  // subscriber, or the first frames of the replay could reach no one.
  std::ifstream ports2_in(ports2);
  const auto http2 = nlohmann::json::parse(ports2_in, nullptr, false).value("http", 0);
  ASSERT_GT(http2, 0) << "no http port in " << ports2;
  ASSERT_TRUE(eventually(
      [&] {
        return metric(static_cast<std::uint16_t>(http2),
                      "pigstream_subscribers{transport=\"tcp\"}") == 1.0;
      },
      20s))
      << rec.err();
  replay_synthetic(s, ports2.string());
  if (HasFatalFailure()) return;
  ASSERT_EQ(rec.wait(30s), 0) << rec.err();
  EXPECT_EQ(lines_of_type(read_lines(s.dir / "rec.jsonl"), "kinematics").size(), 1700u);
  // The summary reports the reconnect. More than one may happen under load: a connect can
  // land on the first server's socket while it is still shutting down, then drop again.
  const std::string log = rec.err();
  const auto at = log.rfind(" reconnects");
  ASSERT_NE(at, std::string::npos) << log;
  const auto num_start = log.find_last_not_of("0123456789", at - 1) + 1;
  EXPECT_GE(std::stoi(log.substr(num_start, at - num_start)), 1) << log;
  second.signal(SIGTERM);
  EXPECT_EQ(second.wait(10s), 0) << second.err();
}

TEST(Record, OutC3dHoldsEveryFrameOfTheSessionWithItsMarkersAndResults) {
  auto s = start_session("c3d");
  ASSERT_TRUE(s.server);
  Program rec(kRecord,
              {"--ports-file", s.ports_file(), "--summary-every", "0.1", "--out-c3d",
               (s.dir / "rec.c3d").string(), "--out", (s.dir / "rec.jsonl").string()},
              s.dir, "record");
  ASSERT_TRUE(eventually([&] { return subscribed(rec); }, 10s)) << rec.err();
  replay_synthetic_then_stop(s, rec);
  if (HasFatalFailure()) return;
  const auto c3d = read_c3d(s.dir / "rec.c3d");
  ASSERT_TRUE(c3d.ok()) << c3d.status().message();
  // The static take (300 frames) then the trial (1400), appended: frames from 1.
  ASSERT_EQ(c3d->frame_count, 1700u) << rec.err();
  EXPECT_EQ(c3d->first_frame, 1);
  EXPECT_EQ(c3d->subjects, std::vector<std::string>{"synthetic"});
  EXPECT_EQ(c3d->labels.front(), "synthetic:LFHD");
  const auto kin = lines_of_type(read_lines(s.dir / "rec.jsonl"), "kinematics");
  ASSERT_EQ(kin.size(), 1700u);
  // The rate the stream's times give (time = frame / rate).
  const auto last = nlohmann::json::parse(kin.back());
  EXPECT_NEAR(c3d->rate_hz, last["frame"].get<double>() / last["time"].get<double>(), 1e-6);
  for (std::size_t i = 0; i < kin.size(); ++i) {
    const auto j = nlohmann::json::parse(kin[i]);
    for (const char* part : {"joints", "angles"}) {
      for (const auto& [name, v] : j[part].items()) {
        ASSERT_EQ(c3d_point(*c3d, i, name), as_stored(v)) << "C3D frame " << i << " " << name;
      }
    }
    ASSERT_TRUE(c3d_point(*c3d, i, "LFHD")) << i;
  }
  EXPECT_TRUE(c3d_point(*c3d, 1699, "HEDO"));
  const auto m = pigstream::protocol::measurements_from_processing(*c3d);
  EXPECT_TRUE(m.has(pigstream::core::Measure::LShoulderOffset));
  ASSERT_NE(c3d->parameter("PROCESSING", "HeadOffset"), nullptr);
}

TEST(Record, OutC3dStoppedAtRandomMomentsAlwaysReadsBack) {
  auto s = start_session("c3d_random");
  ASSERT_TRUE(s.server);
  std::mt19937 rng(16);
  std::uniform_int_distribution<int> wait_ms(0, 2500);
  for (int round = 0; round < 6; ++round) {
    const fs::path file = s.dir / ("rec" + std::to_string(round) + ".c3d");
    Program rec(kRecord, {"--ports-file", s.ports_file(), "--out-c3d", file.string()}, s.dir,
                "record" + std::to_string(round));
    ASSERT_TRUE(eventually([&] { return subscribed(rec); }, 10s)) << rec.err();
    Program replay(
        kReplay,
        {"--synthetic", "--transport", "tcp", "--ports-file", s.ports_file(), "--speed", "4"},
        s.dir, "replay" + std::to_string(round));
    // SIGINT finishes the file; SIGKILL leaves it as of the last checkpoint (about 1 s ago).
    const bool kill = round % 2 == 1;
    if (kill) {
      // The file is empty until the first frame arrives (its header is written then, a valid
      // file of no frames): a SIGKILL before that leaves nothing to read back.
      ASSERT_TRUE(eventually(
          [&] {
            std::error_code ec;
            return fs::file_size(file, ec) > 0;
          },
          30s))
          << rec.err();
    }
    pigstream::testing::sleep_for_ms(wait_ms(rng));
    rec.signal(kill ? SIGKILL : SIGINT);
    const auto rc = rec.wait(30s);
    ASSERT_TRUE(rc.has_value());
    EXPECT_EQ(*rc, kill ? 128 + SIGKILL : 0) << rec.err();
    const auto c3d = read_c3d(file);
    ASSERT_TRUE(c3d.ok()) << "round " << round << ": " << c3d.status().message();
    EXPECT_LE(c3d->frame_count, 1700u);
    if (!kill) {
      EXPECT_NE(rec.err().find("C3D: "), std::string::npos) << rec.err();
    }
  }
}

TEST(Record, OutC3dIsAValidFileWhileTheServerIsGone) {
  auto s = start_session("c3d_shutdown");
  ASSERT_TRUE(s.server);
  Program rec(kRecord, {"--ports-file", s.ports_file(), "--out-c3d", (s.dir / "rec.c3d").string()},
              s.dir, "record");
  ASSERT_TRUE(eventually([&] { return subscribed(rec); }, 10s)) << rec.err();
  replay_synthetic(s, s.ports_file());
  if (HasFatalFailure()) return;
  pigstream::testing::sleep_for_ms(300);
  ASSERT_TRUE(s.server->stop(SIGTERM).has_value());
  ASSERT_TRUE(
      eventually([&] { return rec.err().find("connection lost") != std::string::npos; }, 10s));
  // The recorder still runs (it waits to reconnect); its file already holds the session.
  ASSERT_TRUE(eventually(
      [&] {
        const auto c3d = read_c3d(s.dir / "rec.c3d");
        return c3d.ok() && c3d->frame_count >= 1700 - 32;
      },
      10s));
  rec.signal(SIGINT);
  ASSERT_EQ(rec.wait(10s), 0) << rec.err();
  const auto c3d = read_c3d(s.dir / "rec.c3d");
  ASSERT_TRUE(c3d.ok()) << c3d.status().message();
  EXPECT_EQ(c3d->frame_count, 1700u);
}

TEST(Record, SubjectFilterRecordsThatSubjectOnlyEvenBeforeTheServersAnswer) {
  auto s = start_session("subject_filter");
  ASSERT_TRUE(s.server);
  // Five subjects exist: a new subscriber is sent each one's calibration at once, before
  // the server has read its subscribe message.
  for (const char* name : {"S1", "S2", "S3", "S4", "S5"}) {
    const auto r = http_request(s.server->ports().http, "PUT",
                                std::string("/api/subjects/") + name + "/measurements",
                                R"({"LShoulderOffset":40})");
    ASSERT_EQ(r.status, 200) << r.body;
    EXPECT_NE(r.body.find("\"LShoulderOffset\":40,"), std::string::npos) << r.body;  // not 40.0
  }
  for (int attempt = 0; attempt < 4; ++attempt) {
    const fs::path out = s.dir / ("rec" + std::to_string(attempt) + ".jsonl");
    std::string err;
    ASSERT_EQ(run_program(kRecord,
                          {"--ports-file", s.ports_file(), "--subject", "S2", "--seconds", "1",
                           "--out", out.string()},
                          s.dir, "record" + std::to_string(attempt), 30s, &err),
              0)
        << err;
    const auto lines = read_lines(out);
    ASSERT_EQ(lines.size(), 1u) << err;  // S2's calibration, sent again after the answer
    const auto j = nlohmann::json::parse(lines[0]);
    EXPECT_EQ(j["type"], "calibration");
    EXPECT_EQ(j["subject"], "S2");
  }
}

TEST(Record, BadArgumentsExitNonZeroWithOneErrorLine) {
  const fs::path dir = fresh_dir("record_badargs");
  const std::vector<std::vector<std::string>> cases = {
      {"--bogus"},
      {"--frames", "x"},
      {"--frames", "0"},
      {"--seconds", "-1"},
      {"--parts", "joints,bones"},
      {"--ws", "http://127.0.0.1:1/ws"},
      {"--ws", "ws://127.0.0.1:1/ws", "--port", "5"},
      {"--out", "/nonexistent/dir/rec.jsonl"},
      {"--ports-file", "/nonexistent.json"},
      {"--out-c3d", "x.c3d", "--parts", "angles"},
      {"--out-c3d", "x.c3d", "--subject", "A,B"},
      {"--out-c3d", "/nonexistent/dir/rec.c3d"},
      {"--out-c3d", "x.c3d", "--c3d-rate", "0"},
  };
  int i = 0;
  for (const auto& args : cases) {
    std::string err;
    const int rc = run_program(kRecord, args, dir, "case" + std::to_string(i++), 20s, &err);
    EXPECT_NE(rc, 0) << join_args(args);
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << join_args(args) << ": " << err;
    EXPECT_NE(err.find("pigstream-record: error: "), std::string::npos) << err;
  }
}
