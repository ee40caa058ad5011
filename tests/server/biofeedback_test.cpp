// Biofeedback against the real pigstream-server binary (issue 15): the targets routes and
// their validation, the `feedback` object of every kinematics frame, the targets message
// announced to subscribers, persistence across a restart (--state-dir), smoothing with
// raw and smoothed frames side by side, short gaps filled and listed.
#include "harness.hpp"

#include "pigstream/clients/synthetic.hpp"
#include "pigstream/protocol/messages.hpp"
#include "synthetic_band.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>

namespace {

using namespace std::chrono_literals;
using pigstream::testing::eventually;
using pigstream::testing::http_get;
using pigstream::testing::http_request;
using pigstream::testing::LineClient;
using pigstream::testing::ServerProcess;
namespace core = pigstream::core;
namespace protocol = pigstream::protocol;
namespace clients = pigstream::clients;
using json = nlohmann::json;

std::unique_ptr<ServerProcess> start_server(const std::vector<std::string>& args = {},
                                            std::filesystem::path dir = {}) {
  std::string error;
  auto s = ServerProcess::start(args, &error, std::move(dir));
  EXPECT_TRUE(s) << error;
  return s;
}

const clients::SyntheticSubject& synthetic() {
  static const clients::SyntheticSubject s;
  return s;
}

std::string line_of(const core::MarkerFrame& f) {
  std::string s;
  protocol::encode_markers("S01", f, s);
  s.push_back('\n');
  return s;
}

// Frames processed by S01 (the API's counter).
std::int64_t processed(std::uint16_t http) {
  const auto j = json::parse(http_get(http, "/api/subjects/S01").body, nullptr, false);
  return j.is_object() ? j["counters"]["frames_processed"].get<std::int64_t>() : -1;
}

// Calibrates S01 on the synthetic static over TCP ingest.
void calibrate(const ServerProcess& server, LineClient& ingest) {
  const std::uint16_t http = server.ports().http;
  // The synthetic subject's measurements (SyntheticOptions::default_measurements).
  ASSERT_EQ(http_request(http, "PUT", "/api/subjects/S01/measurements",
                         R"({"LShoulderOffset":45,"RShoulderOffset":45,"LElbowWidth":75,)"
                         R"("RElbowWidth":75,"LWristWidth":55,"RWristWidth":55,)"
                         R"("LHandThickness":25,"RHandThickness":25})")
                .status,
            200);
  ASSERT_EQ(http_request(http, "POST", "/api/subjects/S01/calibration/start").status, 200);
  const auto& syn = synthetic();
  const std::int64_t before = processed(http);
  std::string batch;
  for (std::size_t i = 0; i < syn.static_frame_count(); ++i) {
    batch += line_of(syn.markers(syn.static_pose(i)));
  }
  ASSERT_TRUE(ingest.send(batch));
  ASSERT_TRUE(eventually([&] {
    return processed(http) >= before + static_cast<std::int64_t>(syn.static_frame_count());
  }));
  const auto r = http_request(http, "POST", "/api/subjects/S01/calibration/lock");
  ASSERT_EQ(r.status, 200) << r.body;
}

// Reads lines until a kinematics frame numbered `last` (or a timeout); returns them all.
std::vector<json> read_until_frame(LineClient& sub, std::int64_t last) {
  std::vector<json> out;
  while (auto line = sub.read_line(10s)) {
    auto j = json::parse(*line, nullptr, false);
    if (!j.is_object()) continue;
    out.push_back(j);
    if (j["type"] == "kinematics" && j["frame"] == last) break;
  }
  return out;
}

// A subscriber of a calibrated subject, attached to it when this returns.
std::unique_ptr<LineClient> subscriber(const ServerProcess& server, std::string_view subscribe) {
  auto sub = LineClient::connect(server.ports().subscribe_tcp);
  EXPECT_TRUE(sub);
  if (!sub) return sub;
  EXPECT_TRUE(sub->send(std::string(subscribe) + "\n"));
  while (auto line = sub->read_line(5s)) {
    if (line->find("\"type\":\"subscribed\"") != std::string::npos) break;
  }
  // The answer comes before the subscription reaches the (calibrated) subject; the subject's
  // calibration message, sent when it attaches, says frames sent from now on will arrive.
  while (auto line = sub->read_line(10s)) {
    if (line->find("\"type\":\"calibration\"") != std::string::npos) break;
  }
  return sub;
}

TEST(BiofeedbackRoutes, TargetsAreSetAddedReplacedRemovedAndValidated) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const std::uint16_t http = server->ports().http;
  const std::string base = "/api/subjects/S01/targets";
  EXPECT_EQ(http_get(http, base).status, 404) << "unknown subject";

  auto r = http_request(http, "PUT", base,
                        R"({"targets":[{"name":"elbow","output":"LElbowAngles.x","low":30,)"
                        R"("high":60,"hold_s":0.5}]})");
  ASSERT_EQ(r.status, 200) << r.body;
  auto j = json::parse(r.body);
  EXPECT_EQ(j["type"], "targets");
  EXPECT_EQ(j["subject"], "S01");
  ASSERT_EQ(j["targets"].size(), 1u);
  EXPECT_EQ(j["targets"][0]["output"], "LElbowAngles.x");
  EXPECT_EQ(j["targets"][0]["hold_s"], 0.5);

  r = http_request(http, "POST", base,
                   R"({"name":"wrist","output":"LWJC.thorax.z","low":-600,"high":-400})");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(json::parse(r.body)["targets"].size(), 2u);
  EXPECT_EQ(json::parse(r.body)["targets"][1]["hold_s"], nullptr);
  r = http_request(http, "POST", base,
                   R"({"name":"wrist","output":"LWJC.thorax.z","low":0,"high":1})");
  EXPECT_EQ(r.status, 409) << "a name is added once; PUT .../targets/wrist replaces";
  r = http_request(http, "PUT", base + "/wrist", R"({"output":"RWJC.thorax.x","low":0,"high":1})");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(json::parse(r.body)["targets"][1]["output"], "RWJC.thorax.x");
  r = http_request(http, "DELETE", base + "/wrist");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(json::parse(r.body)["targets"].size(), 1u);
  EXPECT_EQ(http_request(http, "DELETE", base + "/wrist").status, 404);

  const std::pair<const char*, const char*> kBad[] = {
      {R"({"name":"a","output":"LElbowAngles.w","low":0,"high":1})", "unknown output"},
      {R"({"name":"a","output":"Elbow","low":0,"high":1})", "unknown output"},
      {R"({"name":"a","output":"LElbowAngles.x","low":2,"high":1})", "low is above high"},
      {R"({"name":"a","output":"LElbowAngles.x","low":0,"high":1e999})", "number overflow"},
      {R"({"name":"a","output":"LElbowAngles.x","low":"0","high":1})", "finite number"},
      {R"({"name":"a","output":"LElbowAngles.x","low":0,"high":1,"hold_s":-1})", "hold_s"},
      {R"({"name":"a","output":"LElbowAngles.x","low":0})", "missing"},
      {R"({"name":"a b","output":"LElbowAngles.x","low":0,"high":1})", "name"},
      {R"({"name":"a","output":"LElbowAngles.x","low":0,"high":1,"colour":"red"})", "unknown key"},
      {R"(not json)", "not valid JSON"},
  };
  for (const auto& [body, why] : kBad) {
    r = http_request(http, "POST", base, body);
    EXPECT_EQ(r.status, 400) << body;
    EXPECT_NE(r.body.find(why), std::string::npos) << body << " -> " << r.body;
  }
  r = http_request(http, "PUT", base,
                   R"({"targets":[{"name":"a","output":"LElbowAngles.x","low":0,"high":1},)"
                   R"({"name":"a","output":"LElbowAngles.y","low":0,"high":1}]})");
  EXPECT_EQ(r.status, 400);
  EXPECT_NE(r.body.find("used twice"), std::string::npos) << r.body;
  EXPECT_EQ(json::parse(http_get(http, base).body)["targets"].size(), 1u)
      << "a refused body changes nothing";

  EXPECT_EQ(http_request(http, "PUT", "/api/subjects/S01/smoothing", R"({"cutoff_hz":0})").status,
            400);
  EXPECT_EQ(http_request(http, "PUT", "/api/subjects/S01/gaps", R"({"max_gap_ms":"x"})").status,
            400);
  r = http_request(http, "PUT", "/api/subjects/S01/gaps", R"({"enabled":true})");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(json::parse(r.body)["max_gap_ms"], 100) << "default 100 ms";
}

TEST(BiofeedbackFrames, FeedbackInEveryFrameNullWhereTheOutputIsNullAndAnnounced) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const std::uint16_t http = server->ports().http;
  auto ingest = LineClient::connect(server->ports().ingest_tcp);
  ASSERT_TRUE(ingest);
  calibrate(*server, *ingest);
  auto sub = subscriber(*server, R"({"type":"subscribe","subjects":["S01"]})");
  ASSERT_TRUE(sub);

  // Without targets: no feedback object at all.
  const auto& syn = synthetic();
  ASSERT_TRUE(ingest->send(line_of(syn.markers(syn.trial_pose(0)))));
  auto lines = read_until_frame(*sub, 1);
  ASSERT_FALSE(lines.empty());
  EXPECT_EQ(lines.back()["type"], "kinematics");
  EXPECT_FALSE(lines.back().contains("feedback"));

  // A band around the middle of the trial's left elbow flexion.
  const auto band = pigstream::testing::middle_third_of_left_elbow_flexion(syn);
  const double low = band.low, high = band.high;
  const json body = {{"targets",
                      {{{"name", "elbow"},
                        {"output", "LElbowAngles.x"},
                        {"low", low},
                        {"high", high},
                        {"hold_s", 0.2}}}}};
  ASSERT_EQ(http_request(http, "PUT", "/api/subjects/S01/targets", body.dump()).status, 200);
  auto announced = sub->read_line(5s);
  ASSERT_TRUE(announced);
  EXPECT_NE(announced->find("\"type\":\"targets\""), std::string::npos) << *announced;

  std::string batch;
  const std::size_t n = syn.trial_frame_count();
  for (std::size_t i = 1; i < n; ++i) {
    core::MarkerFrame f = syn.markers(syn.trial_pose(i));
    if (i >= 100 && i < 105) {  // no left wrist: no left elbow angles
      f.clear(core::Marker::LWRA);
      f.clear(core::Marker::LWRB);
    }
    batch += line_of(f);
  }
  ASSERT_TRUE(ingest->send(batch));
  lines = read_until_frame(*sub, static_cast<std::int64_t>(n));
  std::size_t in = 0, out = 0, nulls = 0, held = 0, leaves = 0;
  std::optional<bool> last_inside;  // of the last frame with a value
  for (const auto& j : lines) {
    if (j["type"] != "kinematics") continue;
    ASSERT_TRUE(j.contains("feedback")) << j.dump();
    const json& fb = j["feedback"]["elbow"];
    const json& angle = j["angles"]["LElbowAngles"];
    if (angle.is_null()) {
      EXPECT_TRUE(fb["in_band"].is_null());
      EXPECT_TRUE(fb["distance"].is_null());
      EXPECT_EQ(fb["left"], leaves) << "the count is in frames without a value too";
      ++nulls;
      continue;
    }
    const double x = angle[0].get<double>();
    const bool inside = x >= low && x <= high;
    if (!inside && last_inside.value_or(false)) ++leaves;
    last_inside = inside;
    EXPECT_EQ(fb["left"], leaves) << "every leave counted, on the frame it happens";
    EXPECT_EQ(fb["in_band"].get<bool>(), inside) << x;
    EXPECT_NEAR(fb["value"].get<double>(), x, 1e-5);
    if (inside) {
      ++in;
      EXPECT_EQ(fb["distance"], 0);
    } else {
      ++out;
      EXPECT_NEAR(fb["distance"].get<double>(), x > high ? x - high : x - low, 1e-5);
    }
    held += fb["hold_met"].get<bool>();
  }
  EXPECT_GT(in, 10u);
  EXPECT_GT(out, 10u);
  EXPECT_EQ(nulls, 5u);
  EXPECT_GT(held, 0u) << "some stretch in the band lasted 0.2 s";
  EXPECT_GT(leaves, 0u);

  // A new subscriber is sent the targets with the calibration.
  auto late = LineClient::connect(server->ports().subscribe_tcp);
  ASSERT_TRUE(late);
  bool got_targets = false;
  while (auto line = late->read_line(2s)) {
    if (line->find("\"type\":\"targets\"") != std::string::npos) {
      got_targets = true;
      break;
    }
  }
  EXPECT_TRUE(got_targets);
}

TEST(BiofeedbackState, TargetsSmoothingAndGapsSurviveARestartAndDeleteRemovesThem) {
  std::string dir_template =
      (std::filesystem::temp_directory_path() / "pigstream-biofeedback-XXXXXX").string();
  ASSERT_TRUE(::mkdtemp(dir_template.data()));
  const std::filesystem::path dir = dir_template;
  const std::string state = (dir / "state").string();
  std::string targets;
  {
    auto server = start_server({"--state-dir", state}, dir / "first");
    ASSERT_TRUE(server);
    const std::uint16_t http = server->ports().http;
    auto r = http_request(http, "PUT", "/api/subjects/S01/targets",
                          R"([{"name":"neck","output":"LNeckAngles.y","low":-5,"high":5}])");
    ASSERT_EQ(r.status, 200) << r.body;
    targets = r.body;
    ASSERT_EQ(http_request(http, "PUT", "/api/subjects/S01/smoothing",
                           R"({"enabled":true,"cutoff_hz":8})")
                  .status,
              200);
    ASSERT_EQ(
        http_request(http, "PUT", "/api/subjects/S01/gaps", R"({"enabled":true,"max_gap_ms":50})")
            .status,
        200);
    EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(state) / "S01.biofeedback.json"));
  }
  {
    auto server = start_server({"--state-dir", state}, dir / "second");
    ASSERT_TRUE(server);
    const std::uint16_t http = server->ports().http;
    EXPECT_EQ(http_get(http, "/api/subjects/S01/targets").body, targets);
    const auto sm = json::parse(http_get(http, "/api/subjects/S01/smoothing").body);
    EXPECT_EQ(sm["enabled"], true);
    EXPECT_EQ(sm["cutoff_hz"], 8);
    const auto gaps = json::parse(http_get(http, "/api/subjects/S01/gaps").body);
    EXPECT_EQ(gaps["enabled"], true);
    EXPECT_EQ(gaps["max_gap_ms"], 50);
    ASSERT_EQ(http_request(http, "DELETE", "/api/subjects/S01").status, 200);
    EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(state) / "S01.biofeedback.json"));
  }
  std::filesystem::remove_all(dir);
}

// Every number of `a` within `tol` of `b`'s, same shape otherwise.
bool near(const json& a, const json& b, double tol) {
  if (a.is_number() && b.is_number()) return std::abs(a.get<double>() - b.get<double>()) <= tol;
  if (a.type() != b.type() || a.size() != b.size()) return false;
  if (a.is_array()) {
    for (std::size_t i = 0; i < a.size(); ++i) {
      if (!near(a[i], b[i], tol)) return false;
    }
    return true;
  }
  if (a.is_object()) {
    for (auto it = a.begin(); it != a.end(); ++it) {
      if (!b.contains(it.key()) || !near(*it, b[it.key()], tol)) return false;
    }
    return true;
  }
  return a == b;
}

// The gap filler's reference shapes are the locked calibration's and are saved with it: right
// after a restart, before any frame with a whole cluster, a blanked head and thorax marker is
// filled exactly as by the server that locked (the shapes are written as exact decimals).
TEST(BiofeedbackState, GapShapesComeFromTheLockedCalibrationAndSurviveARestart) {
  constexpr double kToleranceMm = 1e-6;
  std::string dir_template =
      (std::filesystem::temp_directory_path() / "pigstream-biofeedback-XXXXXX").string();
  ASSERT_TRUE(::mkdtemp(dir_template.data()));
  const std::filesystem::path dir = dir_template;
  const std::string state = (dir / "state").string();
  // Frame 1: C7 and LFHD seen, but T10 and RBHD not (no complete cluster, so nothing for a
  // last-complete-frame reference); frames 2..5: C7 and LFHD missing, the others back.
  const auto& syn = synthetic();
  constexpr std::int64_t kFrames = 5;
  std::string batch;
  for (std::int64_t i = 0; i < kFrames; ++i) {
    core::MarkerFrame f = syn.markers(syn.trial_pose(static_cast<std::size_t>(i)));
    if (i == 0) {
      f.clear(core::Marker::T10);
      f.clear(core::Marker::RBHD);
    } else {
      f.clear(core::Marker::C7);
      f.clear(core::Marker::LFHD);
    }
    batch += line_of(f);
  }
  auto run = [&](const ServerProcess& server, LineClient& ingest) {
    std::map<std::int64_t, json> out;
    auto sub = subscriber(server, R"({"type":"subscribe","subjects":["S01"]})");
    if (!sub || !ingest.send(batch)) return out;
    for (const auto& j : read_until_frame(*sub, kFrames)) {
      if (j["type"] == "kinematics") out[j["frame"].get<std::int64_t>()] = j;
    }
    return out;
  };
  std::map<std::int64_t, json> locked, restarted;
  {
    auto server = start_server({"--state-dir", state}, dir / "first");
    ASSERT_TRUE(server);
    auto ingest = LineClient::connect(server->ports().ingest_tcp);
    ASSERT_TRUE(ingest);
    ASSERT_EQ(
        http_request(server->ports().http, "PUT", "/api/subjects/S01/gaps", R"({"enabled":true})")
            .status,
        200);
    calibrate(*server, *ingest);
    locked = run(*server, *ingest);
  }
  const std::string saved = [&] {
    std::ifstream in(std::filesystem::path(state) / "S01.calibration.json");
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }();
  EXPECT_NE(saved.find("\"cluster_shapes\":{\"head\":{\"LFHD\":["), std::string::npos) << saved;
  {
    auto server = start_server({"--state-dir", state}, dir / "second");
    ASSERT_TRUE(server);
    auto ingest = LineClient::connect(server->ports().ingest_tcp);
    ASSERT_TRUE(ingest);
    restarted = run(*server, *ingest);
  }
  std::filesystem::remove_all(dir);
  ASSERT_EQ(locked.size(), static_cast<std::size_t>(kFrames));
  ASSERT_EQ(restarted.size(), static_cast<std::size_t>(kFrames));
  for (std::int64_t fr = 2; fr <= kFrames; ++fr) {
    const json& a = locked[fr];
    const json& b = restarted[fr];
    ASSERT_TRUE(a.contains("filled")) << "frame " << fr << ": " << a.dump();
    ASSERT_TRUE(b.contains("filled")) << "frame " << fr << " after the restart: " << b.dump();
    EXPECT_EQ(a["filled"]["markers"], json::array({"LFHD", "C7"}));
    EXPECT_EQ(b["filled"], a["filled"]);
    for (const char* j : {"LSJC", "RSJC", "LEJC", "REJC", "LWJC", "RWJC"}) {
      ASSERT_FALSE(a["joints"][j].is_null()) << j;
      EXPECT_TRUE(near(b["joints"][j], a["joints"][j], kToleranceMm))
          << "frame " << fr << " " << j << ": " << b["joints"][j] << " vs " << a["joints"][j];
    }
    ASSERT_FALSE(a["segments"]["Head"].is_null());
    EXPECT_TRUE(near(b["segments"], a["segments"], kToleranceMm)) << "frame " << fr;
    EXPECT_TRUE(near(b["angles"], a["angles"], kToleranceMm)) << "frame " << fr;
  }
}

TEST(BiofeedbackFrames, SmoothedAndRawFramesSideBySideAndShortGapsFilledAndListed) {
  auto server = start_server();
  ASSERT_TRUE(server);
  const std::uint16_t http = server->ports().http;
  auto ingest = LineClient::connect(server->ports().ingest_tcp);
  ASSERT_TRUE(ingest);
  calibrate(*server, *ingest);
  ASSERT_EQ(http_request(http, "PUT", "/api/subjects/S01/smoothing", R"({"enabled":true})").status,
            200);
  ASSERT_EQ(http_request(http, "PUT", "/api/subjects/S01/gaps", R"({"enabled":true})").status, 200);
  auto smoothed = subscriber(*server, R"({"type":"subscribe","subjects":["S01"]})");
  auto raw = subscriber(*server, R"({"type":"subscribe","subjects":["S01"],"raw":true})");
  ASSERT_TRUE(smoothed && raw);

  const auto& syn = synthetic();
  const std::size_t n = 400;  // 4 s at 100 Hz
  // C7 missing for 5 frames (50 ms) from index 100, for 20 frames (200 ms) from index 200.
  auto blank = [](std::size_t i) { return (i >= 100 && i < 105) || (i >= 200 && i < 220); };
  std::string batch;
  for (std::size_t i = 0; i < n; ++i) {
    core::MarkerFrame f = syn.markers(syn.trial_pose(i));
    if (blank(i)) f.clear(core::Marker::C7);
    batch += line_of(f);
  }
  ASSERT_TRUE(ingest->send(batch));
  const auto a = read_until_frame(*smoothed, static_cast<std::int64_t>(n));
  const auto b = read_until_frame(*raw, static_cast<std::int64_t>(n));
  std::map<std::int64_t, json> sm, rw;
  for (const auto& j : a) {
    if (j["type"] == "kinematics") sm[j["frame"].get<std::int64_t>()] = j;
  }
  for (const auto& j : b) {
    if (j["type"] == "kinematics") rw[j["frame"].get<std::int64_t>()] = j;
  }
  ASSERT_EQ(sm.size(), n);
  ASSERT_EQ(rw.size(), n);
  std::size_t differ = 0, filled = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const auto fr = static_cast<std::int64_t>(i + 1);
    const json& s = sm[fr];
    const json& r = rw[fr];
    EXPECT_EQ(s["smoothed"], true);
    EXPECT_EQ(r["smoothed"], false);
    if (!s["joints"]["LWJC"].is_null() && !r["joints"]["LWJC"].is_null() &&
        s["joints"]["LWJC"] != r["joints"]["LWJC"]) {
      ++differ;
    }
    // The first 100 ms of a gap are filled (frames 1..10 after the last seen), never more.
    const std::size_t into = i >= 200 ? i - 199 : i >= 100 ? i - 99 : 0;
    const bool expect_filled = blank(i) && into <= 10;
    EXPECT_EQ(s.contains("filled"), expect_filled) << "frame " << fr;
    if (expect_filled) {
      ++filled;
      EXPECT_EQ(s["filled"]["markers"], json::array({"C7"}));
      const auto& outs = s["filled"]["outputs"];
      EXPECT_NE(std::find(outs.begin(), outs.end(), "Thorax"), outs.end());
      EXPECT_FALSE(s["segments"]["Thorax"].is_null());
    } else if (blank(i)) {
      EXPECT_TRUE(s["segments"]["Thorax"].is_null()) << "frame " << fr << " beyond the limit";
    }
  }
  EXPECT_GT(differ, n / 2) << "smoothing changes the moving wrist";
  EXPECT_EQ(filled, 15u);
}

}  // namespace
