// Takes to replay: JSON Lines marker recordings, label maps, clipping, --measure.
#include "pigstream/clients/take.hpp"
#include "pigstream/clients/cli.hpp"
#include "pigstream/clients/subscriber.hpp"
#include "pigstream/protocol/messages.hpp"
#include "refdata.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace fs = std::filesystem;
using namespace pigstream;
using pigstream::clients::load_label_map;
using pigstream::clients::load_take;

namespace {
fs::path write_temp(const std::string& name, const std::string& text) {
  const fs::path p = fs::temp_directory_path() /
                     ("pigstream_take_test_" + std::to_string(::getpid()) + "_" + name);
  std::ofstream(p) << text;
  return p;
}
}  // namespace

TEST(LabelMap, ReadsBothSpellingsAndComments) {
  const auto p =
      write_temp("map.txt", "# comment\nHeadFrontLeft LFHD\nSternum=STRN  # trailing\n\n");
  auto map = load_label_map(p);
  ASSERT_TRUE(map.ok()) << map.status().message();
  EXPECT_EQ(map->extra.at("HeadFrontLeft"), "LFHD");
  EXPECT_EQ(map->extra.at("Sternum"), "STRN");
  EXPECT_EQ(protocol::marker_for_label("Bob:Sternum", *map), core::Marker::STRN);
  EXPECT_EQ(protocol::marker_for_label("Bob:C7", *map), core::Marker::C7);
  EXPECT_FALSE(protocol::marker_for_label("Bob:Nose", *map).has_value());
}

TEST(LabelMap, RejectsAnUnknownPigNameWithItsLine) {
  const auto p = write_temp("badmap.txt", "A LFHD\nB NOSE\n");
  auto map = load_label_map(p);
  ASSERT_FALSE(map.ok());
  EXPECT_NE(map.status().message().find(":2:"), std::string::npos) << map.status().message();
  EXPECT_NE(map.status().message().find("NOSE"), std::string::npos);
}

TEST(JsonlTake, ReadsMarkerLinesAndSkipsOtherTypes) {
  core::MarkerFrame f;
  f.frame = 7;
  f.time = 0.06;
  f.set(core::Marker::C7, core::Vec3(0.1, 1e-7, 1234.5678901234567));
  std::string line;
  protocol::encode_markers("S01", f, line);
  const auto p = write_temp("rec.jsonl", "{\"type\":\"calibration\",\"subject\":\"S01\"}\n" + line +
                                             "\n{\"type\":\"kinematics\",\"frame\":7}\n");
  auto take = load_take(p, {});
  ASSERT_TRUE(take.ok()) << take.status().message();
  ASSERT_EQ(take->frames.size(), 1u);
  EXPECT_EQ(take->subject, "S01");
  EXPECT_EQ(take->frames[0].frame, 7);
  EXPECT_TRUE(take->frames[0].has(core::Marker::C7));
  EXPECT_FALSE(take->frames[0].has(core::Marker::T10));
  // Shortest round-trip numbers read back as the same doubles.
  EXPECT_EQ(take->frames[0].at(core::Marker::C7), f.at(core::Marker::C7));
  std::string again;
  protocol::encode_markers("S01", take->frames[0], again);
  EXPECT_EQ(again, line);
}

TEST(JsonlTake, AppliesTheMapAndStripsSubjectPrefixes) {
  const auto map_path = write_temp("m2.txt", "Neck C7\n");
  auto map = load_label_map(map_path);
  ASSERT_TRUE(map.ok());
  const auto p = write_temp(
      "rec2.jsonl",
      R"({"type":"markers","subject":"X","frame":1,"markers":{"X:Neck":[1,2,3],"X:T10":[4,5,6]}})"
      "\n");
  auto take = load_take(p, *map, 50.0);
  ASSERT_TRUE(take.ok()) << take.status().message();
  ASSERT_EQ(take->frames.size(), 1u);
  EXPECT_EQ(take->frames[0].at(core::Marker::C7), core::Vec3(1, 2, 3));
  EXPECT_EQ(take->frames[0].at(core::Marker::T10), core::Vec3(4, 5, 6));
  EXPECT_EQ(take->rate_hz, 50.0);  // no times: frame / the given rate
  EXPECT_EQ(take->frames[0].time, 1.0 / 50.0);
}

TEST(JsonlTake, UntimedFramesGetFrameOverRate) {
  const auto p =
      write_temp("untimed.jsonl", R"({"type":"markers","subject":"S","frame":695,"markers":{}})"
                                  "\n"
                                  R"({"type":"markers","subject":"S","frame":696,"markers":{}})"
                                  "\n");
  auto take = load_take(p, {}, 120.0);
  ASSERT_TRUE(take.ok()) << take.status().message();
  ASSERT_EQ(take->frames.size(), 2u);
  EXPECT_EQ(take->frames[0].time, 695.0 / 120.0);  // 5.7917 s, not 0
  EXPECT_EQ(take->frames[1].time, 696.0 / 120.0);
}

// What Python's json.dumps writes for a lost marker: the replay takes it as the server does.
TEST(JsonlTake, NanInfinityAnd1e999CoordinatesAreOcclusionsAsOnTheServer) {
  const std::string lines[] = {
      R"({"type":"markers","subject":"S","frame":1,"time":0.01,"markers":{"C7":[NaN,NaN,NaN],"T10":[1,2,3]}})",
      R"({"type":"markers","subject":"S","frame":2,"time":0.02,"markers":{"C7":[1e999,0,0],"T10":[1,2,3]}})",
      R"({"type":"markers","subject":"S","frame":3,"time":0.03,"markers":{"C7":[-Infinity,0,0],"T10":[1,2,3]}})",
      R"({"type":"markers","subject":"S","frame":4,"time":0.04,"markers":{"C7":[Infinity,0,0],"T10":[1,2,3]}})",
  };
  std::string text;
  for (const auto& l : lines) text += l + "\n";
  auto take = load_take(write_temp("nan.jsonl", text), {});
  ASSERT_TRUE(take.ok()) << take.status().message();
  ASSERT_EQ(take->frames.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    protocol::MarkerMessage server;
    ASSERT_TRUE(protocol::decode_markers(lines[i], server).ok()) << lines[i];
    EXPECT_EQ(take->frames[i].present, server.frame.present) << lines[i];
    EXPECT_FALSE(take->frames[i].has(core::Marker::C7)) << lines[i];
    EXPECT_EQ(take->frames[i].at(core::Marker::T10), core::Vec3(1, 2, 3));
  }
}

TEST(JsonlTake, AMarkerLineTheServerRefusesIsAnErrorWithTheServersReason) {
  const auto p =
      write_temp("badframe.jsonl", R"({"type":"markers","subject":"S","frame":1.5,"markers":{}})"
                                   "\n");
  auto take = load_take(p, {});
  ASSERT_FALSE(take.ok());
  EXPECT_NE(take.status().message().find(":1: \"frame\" must be an integer"), std::string::npos)
      << take.status().message();
}

TEST(MissingMarkers, NamesTheUpperBodyMarkersInNoFrameAndThePelvisApart) {
  clients::Take take;
  core::MarkerFrame a, b;
  for (std::size_t i = 0; i < core::kMarkerCount; ++i)
    a.set(static_cast<core::Marker>(i), core::Vec3::Zero());
  a.clear(core::Marker::LFHD);
  a.clear(core::Marker::RFIN);
  a.clear(core::Marker::RBAK);  // read but unused: never reported
  a.clear(core::Marker::SACR);
  b.set(core::Marker::RFIN, core::Vec3::Zero());
  take.frames = {a, b};
  EXPECT_EQ(clients::missing_markers(take), "LFHD");
  EXPECT_EQ(clients::missing_markers(take, true), "SACR");
  take.frames = {core::MarkerFrame{}};
  EXPECT_EQ(clients::missing_markers(take, true), "LASI, RASI, SACR, LPSI, RPSI");
}

TEST(HeadOffsetArg, AcceptsOffAutoAndRadiansWithinPi) {
  for (const char* ok : {"off", "auto", "0", "-0.5", "3.14159"})
    EXPECT_TRUE(clients::check_head_offset_arg(ok).ok()) << ok;
  for (const char* bad : {"sideways", "4", "-3.2", "nan", "1e300", ""})
    EXPECT_FALSE(clients::check_head_offset_arg(bad).ok()) << bad;
}

TEST(JsonlTake, GarbageIsAnErrorNamingTheLine) {
  const auto p =
      write_temp("bad.jsonl",
                 "{\"type\":\"markers\",\"subject\":\"S\",\"frame\":1,\"markers\":{}}\nnot json\n");
  auto take = load_take(p, {});
  ASSERT_FALSE(take.ok());
  EXPECT_NE(take.status().message().find(":2:"), std::string::npos) << take.status().message();
}

TEST(JsonlTake, MissingFileIsAnError) {
  auto take = load_take("/nonexistent/file.c3d", {});
  ASSERT_FALSE(take.ok());
  EXPECT_NE(take.status().message().find("cannot open '/nonexistent/file.c3d': No such file"),
            std::string::npos)
      << take.status().message();
}

TEST(C3dTake, ReadsSubjectRateAndProcessingMeasurements) {
  PIGSTREAM_REQUIRE_REFDATA(path, "cadop-pyCGM/Test_Files/Static_trial.c3d");
  auto take = load_take(path, {});
  ASSERT_TRUE(take.ok()) << take.status().message();
  EXPECT_GT(take->frames.size(), 10u);
  EXPECT_GT(take->rate_hz, 0.0);
  ASSERT_TRUE(take->frames[1].time.has_value());
  EXPECT_NEAR(*take->frames[1].time - *take->frames[0].time, 1.0 / take->rate_hz, 1e-12);
  EXPECT_EQ(*take->frames[0].time, static_cast<double>(take->frames[0].frame) / take->rate_hz);
  EXPECT_FALSE(take->frames[0].present.none());
}

TEST(ClipTake, KeepsTheInclusiveFrameRange) {
  clients::Take take;
  for (int i = 1; i <= 10; ++i) {
    core::MarkerFrame f;
    f.frame = i;
    take.frames.push_back(f);
  }
  ASSERT_TRUE(clients::clip_take(take, 3, 5).ok());
  ASSERT_EQ(take.frames.size(), 3u);
  EXPECT_EQ(take.frames.front().frame, 3);
  EXPECT_EQ(take.frames.back().frame, 5);
  EXPECT_FALSE(clients::clip_take(take, 8, std::nullopt).ok());
}

std::size_t count_given(const core::Measurements& m) {
  std::size_t n = 0;
  for (const auto& v : m.mm) n += v.has_value();
  return n;
}

TEST(MeasureArg, AcceptsBothSpellingsAndTheBothSidesShorthand) {
  core::Measurements m;
  ASSERT_TRUE(clients::apply_measure_arg("LShoulderOffset=50", m).ok());
  ASSERT_TRUE(clients::apply_measure_arg("RightElbowWidth=70.5", m).ok());
  ASSERT_TRUE(clients::apply_measure_arg("WristWidth=40", m).ok());
  EXPECT_EQ(m.get(core::Measure::LShoulderOffset), 50);
  EXPECT_EQ(m.get(core::Measure::RElbowWidth), 70.5);
  EXPECT_EQ(m.get(core::Measure::LWristWidth), 40);
  EXPECT_EQ(m.get(core::Measure::RWristWidth), 40);
  EXPECT_EQ(count_given(m), 4u);
}

TEST(MeasureArg, AZeroIsAGivenValue) {
  core::Measurements m;
  ASSERT_TRUE(clients::apply_measure_arg("LShoulderOffset=0", m).ok());
  ASSERT_TRUE(clients::apply_measure_arg("WristWidth=0", m).ok());
  EXPECT_TRUE(m.has(core::Measure::LShoulderOffset));
  EXPECT_EQ(m.get(core::Measure::LShoulderOffset), 0.0);
  EXPECT_EQ(m.get(core::Measure::RWristWidth), 0.0);
  EXPECT_FALSE(m.has(core::Measure::RShoulderOffset));
}

TEST(MeasureArg, RejectsUnknownNamesAndBadNumbers) {
  core::Measurements m;
  EXPECT_FALSE(clients::apply_measure_arg("Height=1800", m).ok());
  EXPECT_FALSE(clients::apply_measure_arg("LShoulderOffset=abc", m).ok());
  EXPECT_FALSE(clients::apply_measure_arg("LShoulderOffset=-3", m).ok());
  EXPECT_FALSE(clients::apply_measure_arg("LShoulderOffset=1e6", m).ok());
  EXPECT_FALSE(clients::apply_measure_arg("LShoulderOffset=inf", m).ok());
  EXPECT_FALSE(clients::apply_measure_arg("LShoulderOffset", m).ok());
  EXPECT_EQ(count_given(m), 0u);
}

TEST(MeasurementPrecedence, FirstSourceThatGivesAMeasurementWinsAndAZeroCounts) {
  using core::Measure;
  core::Measurements cli, vsk, processing;
  cli.set(Measure::LShoulderOffset, 0);  // given as 0: wins over the VSK's 45
  vsk.set(Measure::LShoulderOffset, 45);
  vsk.set(Measure::LWristWidth, 0);  // a VSK zero: wins over PROCESSING's 61
  processing.set(Measure::LWristWidth, 61);
  processing.set(Measure::RWristWidth, 65);  // only here
  const std::vector<clients::MeasurementSource> sources{
      {"--measure", cli}, {"--vsk", vsk}, {"PROCESSING", processing}};
  const core::Measurements m = clients::first_given(sources);
  EXPECT_EQ(m.get(Measure::LShoulderOffset), 0.0);
  EXPECT_EQ(m.get(Measure::LWristWidth), 0.0);
  EXPECT_EQ(m.get(Measure::RWristWidth), 65.0);
  EXPECT_FALSE(m.has(Measure::RShoulderOffset));  // no source: absent
  EXPECT_EQ(m.first_missing(), Measure::RShoulderOffset);
}

TEST(WsUrl, ParsesHostPortAndPath) {
  auto e = clients::parse_ws_url("ws://127.0.0.1:9873/ws");
  ASSERT_TRUE(e.ok());
  EXPECT_TRUE(e->websocket);
  EXPECT_EQ(e->host, "127.0.0.1");
  EXPECT_EQ(e->port, 9873);
  EXPECT_EQ(e->path, "/ws");
  EXPECT_FALSE(clients::parse_ws_url("http://x/ws").ok());
  EXPECT_FALSE(clients::parse_ws_url("ws://x:99999/ws").ok());
}

TEST(PortsFile, ReadsTheServersPorts) {
  const auto p =
      write_temp("ports.json", R"({"ingest_udp":1,"ingest_tcp":2,"subscribe_tcp":3,"http":4})");
  auto ports = clients::read_ports_file(p);
  ASSERT_TRUE(ports.ok()) << ports.status().message();
  EXPECT_EQ(ports->ingest_udp, 1);
  EXPECT_EQ(ports->ingest_tcp, 2);
  EXPECT_EQ(ports->subscribe_tcp, 3);
  EXPECT_EQ(ports->http, 4);
  EXPECT_FALSE(clients::read_ports_file(write_temp("bad.json", "[1]")).ok());
}
