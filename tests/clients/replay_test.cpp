// pigstream-replay against the real server: Test_Files (static, lock, walking trial) over
// UDP and TCP, recorded by pigstream-record (TCP and WebSocket) and checked with
// pigcheck.py against Nexus; a JSON Lines marker recording replays to the same
// kinematics; a dropped TCP connection is reconnected; bad arguments fail in one line.
#include "harness.hpp"
#include "programs.hpp"
#include "refdata.hpp"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <csignal>
#include <cstdlib>
#include <fstream>

namespace fs = std::filesystem;
using namespace pigstream::testing;
using namespace std::chrono_literals;

namespace {

const fs::path kReplay = bin_dir() / "pigstream-replay";
const fs::path kRecord = bin_dir() / "pigstream-record";

std::unique_ptr<ServerProcess> start_server(const fs::path& dir) {
  std::string error;
  auto s = ServerProcess::start({}, &error, dir / "server");
  EXPECT_TRUE(s) << error;
  return s;
}

// Copies of the Test_Files C3Ds with Nexus's outputs removed.
struct TestFiles {
  fs::path static_c3d, trial_c3d, vsk, reference, pigcheck;
};
std::optional<TestFiles> blanked_test_files(const fs::path& dir, const fs::path& static_ref,
                                            const fs::path& trial_ref, const fs::path& vsk) {
  const auto pigcheck = shared_tool("pigcheck.py");
  const auto blank = shared_tool("c3d_blank.py");
  if (!pigcheck || !blank) return std::nullopt;
  TestFiles t{dir / "Static_trial.c3d", dir / "Movement_trial.c3d", vsk, trial_ref, *pigcheck};
  for (const auto& [in, out] :
       {std::pair{static_ref, t.static_c3d}, std::pair{trial_ref, t.trial_c3d}}) {
    const std::string cmd = "/usr/bin/python3 '" + blank->string() + "' --markers-only -q '" +
                            in.string() + "' '" + out.string() + "'";
    if (std::system(cmd.c_str()) != 0) return std::nullopt;
  }
  return t;
}

// Replays Test_Files (static, lock, trial) and records it; pigcheck must PASS.
void replay_and_check(const std::string& name, const std::string& transport, bool websocket) {
  PIGSTREAM_REQUIRE_REFDATA(static_ref, "cadop-pyCGM/Test_Files/Static_trial.c3d");
  PIGSTREAM_REQUIRE_REFDATA(trial_ref, "cadop-pyCGM/Test_Files/Movement_trial.c3d");
  PIGSTREAM_REQUIRE_REFDATA(vsk, "cadop-pyCGM/Test_Files/Test.vsk");
  const fs::path dir = fresh_dir(name);
  const auto files = blanked_test_files(dir, static_ref, trial_ref, vsk);
  ASSERT_TRUE(files) << "pigcheck.py / c3d_blank.py not found beside the refdata";
  auto server = start_server(dir);
  ASSERT_TRUE(server);
  const auto& ports = server->ports();
  // 498 static + 323 trial frames yield 821 kinematics frames.
  std::vector<std::string> rec_args = {"--subject", "Test",  "--frames",
                                       "821",       "--out", (dir / "rec.jsonl").string()};
  if (websocket) {
    rec_args.insert(rec_args.end(),
                    {"--ws", "ws://127.0.0.1:" + std::to_string(ports.http) + "/ws"});
  } else {
    rec_args.insert(rec_args.end(), {"--ports-file", server->ports_file()});
  }
  Program recorder(kRecord, rec_args, dir, "record");
  ASSERT_TRUE(
      eventually([&] { return recorder.err().find("subscribed to") != std::string::npos; }, 10s))
      << recorder.err();
  std::string replay_err;
  // The default progression policy auto: live, the walk starts facing -X (its axis of
  // travel too), so every frame equals Nexus's whole-trial progression (docs/model.md).
  const int rc = run_program(kReplay,
                             {files->trial_c3d.string(), "--static", files->static_c3d.string(),
                              "--vsk", files->vsk.string(), "--ports-file", server->ports_file(),
                              "--transport", transport, "--speed", transport == "udp" ? "1" : "4"},
                             dir, "replay", 120s, &replay_err);
  ASSERT_EQ(rc, 0) << replay_err;
  EXPECT_NE(replay_err.find("calibration locked"), std::string::npos) << replay_err;
  const auto rec_rc = recorder.wait(30s);
  ASSERT_EQ(rec_rc, 0) << recorder.err();
  const auto lines = read_lines(dir / "rec.jsonl");
  EXPECT_EQ(lines_of_type(lines, "kinematics").size(), 821u);
  // The trial's first frame carries time = frame / rate: 695 / 120 Hz.
  const auto kin = lines_of_type(lines, "kinematics");
  EXPECT_TRUE(std::any_of(kin.begin(), kin.end(), [](const std::string& l) {
    return l.find("\"frame\":695,\"time\":5.791666666666667,") != std::string::npos;
  }));
  const int check = std::system(
      pigcheck_command(files->pigcheck, files->reference, dir / "rec.jsonl", dir / "pigcheck.txt")
          .c_str());
  EXPECT_EQ(check, 0) << read_text(dir / "pigcheck.txt");
  EXPECT_NE(read_text(dir / "pigcheck.txt").find("PASS: 40 outputs"), std::string::npos);
}

// Kinematics lines without the fields that legitimately differ between two sessions.
std::vector<nlohmann::json> comparable_kinematics(const std::vector<std::string>& lines) {
  std::vector<nlohmann::json> out;
  for (const auto& l : lines_of_type(lines, "kinematics")) {
    auto j = nlohmann::json::parse(l);
    j.erase("latency_us");
    j.erase("subject");
    out.push_back(std::move(j));
  }
  return out;
}

}  // namespace

TEST(Replay, TestFilesOverUdpRecordedOverTcpPassesPigcheck) {
  replay_and_check("udp_tcp", "udp", false);
}

TEST(Replay, TestFilesOverTcpRecordedOverWebSocketPassesPigcheck) {
  replay_and_check("tcp_ws", "tcp", true);
}

TEST(Replay, JsonlMarkerRecordingReplaysToTheSameKinematics) {
  const fs::path dir = fresh_dir("jsonl");
  auto server = start_server(dir);
  ASSERT_TRUE(server);
  // Session 1: the synthetic subject, recorded with its raw marker frames.
  Program rec1(kRecord,
               {"--ports-file", server->ports_file(), "--subject", "synthetic", "--parts",
                "joints,segments,angles,markers", "--frames", "1700", "--out",
                (dir / "rec1.jsonl").string()},
               dir, "record1");
  ASSERT_TRUE(
      eventually([&] { return rec1.err().find("subscribed to") != std::string::npos; }, 10s));
  std::string err;
  // TCP: exact frame counts must not depend on UDP buffers (ASan, loaded machines).
  ASSERT_EQ(run_program(kReplay,
                        {"--synthetic", "--transport", "tcp", "--ports-file", server->ports_file(),
                         "--speed", "4"},
                        dir, "replay1", 120s, &err),
            0)
      << err;
  ASSERT_EQ(rec1.wait(30s), 0) << rec1.err();
  const auto lines1 = read_lines(dir / "rec1.jsonl");
  const auto markers = lines_of_type(lines1, "markers");
  ASSERT_EQ(markers.size(), 1700u);
  // Split the recording into its static (300 frames before the lock) and its trial.
  {
    std::ofstream st(dir / "static.jsonl"), tr(dir / "trial.jsonl");
    for (std::size_t i = 0; i < markers.size(); ++i) (i < 300 ? st : tr) << markers[i] << '\n';
  }
  // Session 2: replay the recording as another subject with the same measurements.
  Program rec2(kRecord,
               {"--ports-file", server->ports_file(), "--subject", "again", "--frames", "1700",
                "--out", (dir / "rec2.jsonl").string()},
               dir, "record2");
  ASSERT_TRUE(
      eventually([&] { return rec2.err().find("subscribed to") != std::string::npos; }, 10s));
  ASSERT_EQ(
      run_program(kReplay,
                  {(dir / "trial.jsonl").string(), "--static", (dir / "static.jsonl").string(),
                   "--subject", "again", "--measure", "ShoulderOffset=45", "--measure",
                   "ElbowWidth=75", "--measure", "WristWidth=55", "--measure", "HandThickness=25",
                   "--ports-file", server->ports_file(), "--transport", "tcp", "--speed", "4"},
                  dir, "replay2", 120s, &err),
      0)
      << err;
  ASSERT_EQ(rec2.wait(30s), 0) << rec2.err();
  const auto k1 = comparable_kinematics(lines1);
  const auto k2 = comparable_kinematics(read_lines(dir / "rec2.jsonl"));
  ASSERT_EQ(k1.size(), 1700u);
  ASSERT_EQ(k2.size(), k1.size());
  for (std::size_t i = 0; i < k1.size(); ++i) ASSERT_EQ(k1[i], k2[i]) << "kinematics line " << i;
}

TEST(Replay, TcpReplayReconnectsAfterTheServerRestarts) {
  const fs::path dir = fresh_dir("reconnect");
  auto first = start_server(dir);
  ASSERT_TRUE(first);
  const auto ports = first->ports();
  Program replay(
      kReplay,
      {"--synthetic", "--transport", "tcp", "--host", "127.0.0.1", "--port",
       std::to_string(ports.ingest_tcp), "--http-port", std::to_string(ports.http), "--loop"},
      dir, "replay");
  ASSERT_TRUE(
      eventually([&] { return replay.err().find("calibration locked") != std::string::npos; }, 20s))
      << replay.err();
  ASSERT_TRUE(first->stop(SIGTERM).has_value());
  // The same ports again, on a second server process (the harness takes port 0 only).
  fs::create_directories(dir / "server2");
  Program second(bin_dir() / "pigstream-server",
                 {"--ingest-udp", "0", "--subscribe-tcp", "0", "--ingest-tcp",
                  std::to_string(ports.ingest_tcp), "--http", std::to_string(ports.http),
                  "--ports-file", (dir / "server2" / "ports.json").string()},
                 dir / "server2", "server");
  if (!eventually([&] { return fs::exists(dir / "server2" / "ports.json"); }, 10s)) {
    GTEST_SKIP() << "could not restart on the same ports: " << second.err();
  }
  ASSERT_TRUE(
      eventually([&] { return replay.err().find("reconnected") != std::string::npos; }, 20s))
      << replay.err();
  EXPECT_TRUE(eventually([&] {
    const auto v =
        metric(ports.http, "pigstream_frames_in_total{subject=\"synthetic\",transport=\"tcp\"}");
    return v && *v > 10;
  }));
  second.signal(SIGTERM);
  EXPECT_EQ(second.wait(10s), 0) << second.err();
  replay.signal(SIGINT);
  EXPECT_EQ(replay.wait(10s), 0) << replay.err();
}

TEST(Replay, NamesTheMarkersInNoFrameBeforeStreaming) {
  const fs::path dir = fresh_dir("missing_markers");
  auto server = start_server(dir);
  ASSERT_TRUE(server);
  // Head and thorax only; a NaN coordinate (Python's lost marker) is an occlusion.
  {
    std::ofstream f(dir / "head.jsonl");
    for (int i = 1; i <= 20; ++i) {
      f << R"({"type":"markers","subject":"H","frame":)" << i
        << R"(,"markers":{"LFHD":[1,2,3],"RFHD":[1,-2,3],"LBHD":[0,2,3],"RBHD":[0,-2,3],)"
        << R"("C7":[0,0,2],"T10":[0,0,1],"CLAV":[1,0,2],"STRN":[1,0,1],"LSHO":[NaN,NaN,NaN]}})"
        << "\n";
    }
  }
  std::string err;
  ASSERT_EQ(run_program(kReplay,
                        {(dir / "head.jsonl").string(), "--no-control", "--transport", "tcp",
                         "--max", "--ports-file", server->ports_file()},
                        dir, "replay", 60s, &err),
            0)
      << err;
  const auto warning = err.find(
      "Plug-in Gait markers in no frame: LSHO, RSHO, LELB, RELB, "
      "LWRA, LWRB, RWRA, RWRB, LFIN, RFIN;");
  ASSERT_NE(warning, std::string::npos) << err;
  EXPECT_LT(warning, err.find("replaying ")) << err;  // before it starts
  EXPECT_NE(err.find("pelvis markers in no frame: LASI, RASI, SACR, LPSI, RPSI"), std::string::npos)
      << err;
  EXPECT_NE(err.find("at 100 Hz"), std::string::npos) << err;  // --rate's default, shortest
}

TEST(Replay, BadArgumentsExitNonZeroWithOneErrorLine) {
  const fs::path dir = fresh_dir("badargs");
  const std::vector<std::vector<std::string>> cases = {
      {},
      {"--bogus"},
      {"/nonexistent.c3d"},
      {"--synthetic", "--transport", "sctp"},
      {"--synthetic", "--speed", "0"},
      {"--synthetic", "--speed", "2", "--max"},
      {"--synthetic", "--head-offset", "sideways"},
      {"--synthetic", "--progression", "up"},
      {"--synthetic", "--measure", "Height=3"},
      {"--synthetic", "--subject", "bad name!"},
      {"--synthetic", "--static", "x.c3d"},
      {"--synthetic", "--map", "/nonexistent.map"},
      {"--synthetic", "--ports-file", "/nonexistent.json"},
  };
  int i = 0;
  for (const auto& args : cases) {
    std::string err;
    const int rc = run_program(kReplay, args, dir, "case" + std::to_string(i++), 20s, &err);
    EXPECT_NE(rc, 0) << join_args(args);
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
    EXPECT_NE(err.find("pigstream-replay: error: "), std::string::npos) << err;
  }
}
