// pigstream-record: subscribes to a pigstream server (TCP lines or WebSocket) and writes
// what it receives as JSON Lines (calibration, kinematics and, with --parts markers, the
// raw marker frames, which pigstream-replay reads back), with a live summary on stderr.
// Stops after --frames kinematics frames, --seconds, or SIGINT/SIGTERM (exit 0, every
// line received written); reconnects with backoff when the connection drops.
#include "pigstream/clients/c3d_recorder.hpp"
#include "pigstream/clients/cli.hpp"
#ifdef PIGSTREAM_HAVE_NATS
#include "pigstream/clients/nats_source.hpp"
#endif
#include "pigstream/clients/pacing.hpp"
#include "pigstream/clients/subscriber.hpp"
#include "pigstream/clients/version.hpp"

#include <spdlog/spdlog.h>
#include <boost/program_options.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <thread>
#include <vector>

namespace po = boost::program_options;
using namespace pigstream;
using Clock = std::chrono::steady_clock;

namespace {

constexpr const char* kProgram = "pigstream-record";
constexpr std::uint64_t kMaxFrames = 1'000'000'000'000;
constexpr double kMaxSeconds = 1e7;  // about 116 days

// --nats: the subject's messages on NATS (its marker frames too with `markers`).
core::Result<std::unique_ptr<clients::Subscriber>> connect_nats(
    const std::string& url, const std::vector<std::string>& subjects, bool markers,
    bool from_start) {
#ifdef PIGSTREAM_HAVE_NATS
  return clients::connect_nats_subscriber({url, subjects.front()}, markers, from_start);
#else
  (void)subjects, (void)markers, (void)from_start;
  return core::Status::FailedPrecondition("--nats " + url +
                                          ": this build has no NATS support (PIGSTREAM_NATS)");
#endif
}

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

// Counters and the live summary.
struct Stats {
  std::uint64_t kinematics = 0, calibrations = 0, markers = 0, other = 0, lines = 0;
  std::uint64_t server_dropped = 0;  // "total" of the last dropped message
  std::uint64_t reconnects = 0;
  std::vector<double> latency_us;  // since the last summary
  std::optional<double> last_p50_us, last_max_us;
  std::uint64_t kinematics_at_last = 0;
  Clock::time_point last_summary = Clock::now();
  double rate_hz = 0;
  std::string last_state;  // "subject state progression" of the last kinematics frame

  void roll(Clock::time_point now) {
    const double dt = std::chrono::duration<double>(now - last_summary).count();
    rate_hz = dt > 0 ? static_cast<double>(kinematics - kinematics_at_last) / dt : 0;
    kinematics_at_last = kinematics;
    last_summary = now;
    if (!latency_us.empty()) {
      std::sort(latency_us.begin(), latency_us.end());
      last_p50_us = latency_us[latency_us.size() / 2];
      last_max_us = latency_us.back();
      latency_us.clear();
    } else {
      last_p50_us.reset();
      last_max_us.reset();
    }
  }
  std::string text() const {
    std::string s = fmt::format(
        "{} kinematics frames ({:.1f}/s), {} calibration, {} marker lines, dropped by server {}",
        kinematics, rate_hz, calibrations, markers, server_dropped);
    if (last_p50_us)
      s += fmt::format(", latency p50 {:.0f} us max {:.0f} us", *last_p50_us, *last_max_us);
    if (reconnects) s += fmt::format(", {} reconnects", reconnects);
    if (!last_state.empty()) s += "; last: " + last_state;
    return s;
  }
};

}  // namespace

int main(int argc, char** argv) {
  clients::setup_logging("record");
  std::string nats_url;
  bool nats_from_start = false;
  std::string host = "127.0.0.1", ws_url, subject_list, parts, outputs, out_path, ports_file,
              out_c3d_path;
  double c3d_rate = 0;
  int port = 0;
  std::uint64_t frames = 0;
  double seconds = 0, max_rate = 0, connect_timeout = 10.0, summary_every = 5.0;
  po::options_description desc(
      "Usage: pigstream-record [options]\n"
      "Subscribes to a pigstream server and writes what it receives as JSON Lines.\n\nOptions");
  desc.add_options()("help,h", "show this help and exit")("version", "print the version and exit")(
      "host", po::value(&host)->default_value(host), "server address (TCP subscribers)")(
      "port", clients::number_option("port", &port, 1, 65535),
      "TCP subscriber port (default 9872)")(
      "ws", po::value(&ws_url), "subscribe over WebSocket instead, e.g. ws://127.0.0.1:9873/ws")(
      "nats", po::value(&nats_url),
      "read one --subject from NATS instead (nats://HOST:PORT; a server's --nats)")(
      "from-start", po::bool_switch(&nats_from_start),
      "with --nats: first what the JetStream recording holds (--nats-record), then live")(
      "ports-file", po::value(&ports_file),
      "read the subscriber port from a server's --ports-file")(
      "subject", po::value(&subject_list), "subject(s) to record, comma-separated (default: all)")(
      "parts", po::value(&parts),
      "parts to receive, comma-separated: joints,segments,angles,nexus_bones,markers")(
      "outputs", po::value(&outputs),
      "only these named outputs, comma-separated (e.g. LElbowAngles)")(
      "max-rate", clients::number_option("max-rate", &max_rate, 0.001, 100000.0),
      "maximum kinematics rate per subject (Hz)")(
      "out", po::value(&out_path), "output file (default: stdout, unless --out-c3d is given)")(
      "out-c3d", po::value(&out_c3d_path)->value_name("FILE.c3d"),
      "also (or, without --out, only) write one subject's markers and results as C3D")(
      "c3d-rate", clients::number_option("c3d-rate", &c3d_rate, 0.001, 100000.0)->value_name("HZ"),
      "rate written to --out-c3d (default: learnt from the stream's frame numbers and times)")(
      "frames", clients::number_option("frames", &frames, std::uint64_t{1}, kMaxFrames),
      "stop after N kinematics frames")(
      "seconds", clients::number_option("seconds", &seconds, 0.001, kMaxSeconds),
      "stop after S seconds")(
      "connect-timeout",
      clients::number_option("connect-timeout", &connect_timeout, 0.0, 86400.0, true),
      "seconds to keep trying the first connection")(
      "summary-every", clients::number_option("summary-every", &summary_every, 0.1, 86400.0, true),
      "seconds between summary log lines when stderr is not a terminal");
  po::variables_map vm;
  if (auto code = clients::parse_command_line(kProgram, argc, argv, desc, {}, {}, vm)) return *code;

  clients::SubscriberEndpoint endpoint;
  endpoint.host = host;
  if (!ports_file.empty()) {
    auto p = clients::read_ports_file(ports_file);
    if (!p) return clients::fail(kProgram, p.status().message());
    endpoint.port = p->subscribe_tcp;
  }
  if (port) endpoint.port = static_cast<std::uint16_t>(port);
  if (!ws_url.empty()) {
    if (port) return clients::fail(kProgram, "--port and --ws exclude each other");
    auto e = clients::parse_ws_url(ws_url);
    if (!e) return clients::fail(kProgram, e.status().message());
    endpoint = *e;
  }

  // The subscribe message (sent only when something is filtered).
  nlohmann::json subscribe = {{"type", "subscribe"}};
  const auto subjects = split_list(subject_list);
  const auto part_list = split_list(parts);
  const auto output_list = split_list(outputs);
  for (const auto& p : part_list) {
    if (p != "joints" && p != "segments" && p != "angles" && p != "markers" && p != "nexus_bones") {
      return clients::fail(kProgram, "--parts: unknown part '" + p +
                                         "' (joints, segments, angles, nexus_bones, markers)");
    }
  }
  if (!out_c3d_path.empty()) {
    // The C3D holds every output and the markers of one subject.
    if (!part_list.empty() || !output_list.empty())
      return clients::fail(kProgram, "--out-c3d records every output: drop --parts/--outputs");
    if (subjects.size() > 1)
      return clients::fail(kProgram, "--out-c3d records one subject: give one --subject");
    subscribe["parts"] = {"joints", "segments", "angles", "markers", "calibrations"};
  }
  if (!subjects.empty()) subscribe["subjects"] = subjects;
  if (!part_list.empty()) subscribe["parts"] = part_list;
  if (!output_list.empty()) subscribe["outputs"] = output_list;
  if (max_rate > 0) subscribe["max_rate_hz"] = max_rate;
  const bool send_subscribe = subscribe.size() > 1 && nats_url.empty();
  if (!nats_url.empty()) {
    if (!ws_url.empty() || port || !ports_file.empty())
      return clients::fail(kProgram, "--nats excludes --ws, --port and --ports-file");
    if (subjects.size() != 1) return clients::fail(kProgram, "--nats records one --subject");
    for (const auto& p : part_list) {
      if (p != "markers")
        return clients::fail(kProgram, "--nats records whole messages: --parts takes only markers");
    }
    if (!output_list.empty() || max_rate > 0)
      return clients::fail(kProgram, "--nats records whole messages: drop --outputs/--max-rate");
  } else if (nats_from_start) {
    return clients::fail(kProgram, "--from-start needs --nats");
  }
  // Only the --subject subjects are recorded, whatever the server sends.
  const auto wanted_subject = [&subjects](const nlohmann::json& j) {
    if (subjects.empty()) return true;
    const auto s = j.find("subject");
    return s != j.end() && s->is_string() &&
           std::find(subjects.begin(), subjects.end(), s->get<std::string>()) != subjects.end();
  };

  std::ofstream file;
  if (!out_path.empty()) {
    file.open(out_path, std::ios::binary | std::ios::trunc);
    if (!file) return clients::fail(kProgram, clients::cannot_write(out_path));
  }
  // Without --out, JSON Lines go to stdout, unless --out-c3d is the output.
  std::ostream null_out(nullptr);
  std::ostream& out = !out_path.empty() ? file : (out_c3d_path.empty() ? std::cout : null_out);
  std::unique_ptr<clients::C3dRecorder> c3d;
  if (!out_c3d_path.empty()) {
    clients::C3dRecorder::Options o;
    o.path = out_c3d_path;
    if (!subjects.empty()) o.subject = subjects.front();
    if (c3d_rate > 0) o.rate_hz = c3d_rate;
    o.version = std::string(clients::version());
    auto r = clients::C3dRecorder::create(o);
    if (!r) return clients::fail(kProgram, r.status().message());
    c3d = std::move(*r);
  }
  core::Status c3d_status;
  const auto c3d_check = [&](core::Status st) {
    if (!st.ok() && c3d_status.ok()) {
      spdlog::error("{}: {}", out_c3d_path, st.message());
      c3d_status = std::move(st);
    }
  };
  protocol::MarkerMessage c3d_markers;
  protocol::KinematicsMessage c3d_kinematics;

  const auto& stop = clients::install_stop_handler();
  const auto start = Clock::now();
  const std::optional<Clock::time_point> end_at =
      vm.count("seconds") ? std::optional(start + std::chrono::duration_cast<Clock::duration>(
                                                      std::chrono::duration<double>(seconds)))
                          : std::nullopt;
  const bool tty = clients::stderr_is_tty();
  clients::ProgressLine progress(tty);
  Stats stats;
  auto next_log = start + std::chrono::duration_cast<Clock::duration>(
                              std::chrono::duration<double>(summary_every));
  auto next_flush = start + std::chrono::seconds(1);
  const auto finished = [&] {
    return stop.load() || (end_at && Clock::now() >= *end_at) ||
           (frames && stats.kinematics >= frames);
  };

  int exit_code = 0;
  bool ever_connected = false;
  clients::Backoff backoff;
  while (!finished()) {
    // Connect (the first time within --connect-timeout; later for as long as it takes).
    auto deadline = Clock::now() + std::chrono::seconds(3);
    if (end_at) deadline = std::min(deadline, *end_at);
    auto sub = nats_url.empty() ? clients::Subscriber::connect(endpoint, deadline)
                                : connect_nats(nats_url, subjects,
                                               !out_c3d_path.empty() ||
                                                   std::find(part_list.begin(), part_list.end(),
                                                             "markers") != part_list.end(),
                                               nats_from_start);
    if (!sub) {
      const double waited = std::chrono::duration<double>(Clock::now() - start).count();
      if (!ever_connected && waited >= connect_timeout) {
        exit_code = clients::fail(kProgram, sub.status().message(), 1);
        break;
      }
      const auto delay = backoff.next();
      spdlog::warn("{}; retrying in {} ms", sub.status().message(), delay.count());
      const auto until = Clock::now() + delay;
      while (!finished() && Clock::now() < until)
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      continue;
    }
    if (ever_connected) ++stats.reconnects;
    spdlog::info("{} {}", ever_connected ? "reconnected to" : "subscribed to",
                 clients::describe(endpoint));
    ever_connected = true;
    backoff.reset();
    if (send_subscribe) {
      if (auto st = (*sub)->send(subscribe.dump()); !st.ok()) {
        spdlog::warn("subscribe: {}", st.message());
        continue;
      }
    }
    // Until the server answers the subscribe message, it sends what a default subscription
    // gets (every subject, every part): those lines are not part of this recording. The
    // server sends the wanted subjects' calibrations again after its answer.
    bool answered = !send_subscribe;
    bool fatal = false;
    while (!finished()) {
      auto read_deadline = Clock::now() + std::chrono::milliseconds(100);
      if (end_at) read_deadline = std::min(read_deadline, *end_at);
      auto line = (*sub)->read(read_deadline);
      const auto now = Clock::now();
      if (line && *line) {
        ++stats.lines;
        const std::string& text = **line;
        const auto j = nlohmann::json::parse(text, nullptr, false);
        std::string type;
        if (j.is_object() && j.contains("type") && j["type"].is_string())
          type = j["type"].get<std::string>();
        if ((type == "kinematics" || type == "calibration" || type == "markers") &&
            (!answered || !wanted_subject(j))) {
          ++stats.other;  // not part of this recording
        } else if (type == "kinematics") {
          ++stats.kinematics;
          if (const auto l = j.find("latency_us"); l != j.end() && l->is_number())
            stats.latency_us.push_back(l->get<double>());
          const auto field = [&j](const char* key) {
            const auto it = j.find(key);
            return it == j.end()     ? std::string("?")
                   : it->is_string() ? it->get<std::string>()
                                     : it->dump();
          };
          stats.last_state =
              field("subject") + " " + field("state") + " progression " + field("progression");
          out << text << '\n';
          if (c3d && c3d_status.ok()) {
            if (auto e = protocol::decode_kinematics(text, c3d_kinematics); !e.ok()) {
              spdlog::warn("C3D: kinematics line not recorded: {}", e.message());
            } else {
              c3d_check(c3d->kinematics(c3d_kinematics));
            }
          }
        } else if (type == "calibration") {
          ++stats.calibrations;
          out << text << '\n';
          if (c3d) {
            core::Measurements m;
            if (const auto ms = j.find("measurements"); ms != j.end() && ms->is_object()) {
              for (const auto& [name, v] : ms->items()) {
                const auto measure = core::measure_from_name(name);
                if (measure && v.is_number()) m.set(*measure, v.get<double>());
              }
            }
            const auto h = j.find("head_offset_rad");
            const auto applied = j.find("head_offset_applied");
            c3d->calibration(
                j.value("subject", std::string()), m,
                h != j.end() && h->is_number() ? std::optional(h->get<double>()) : std::nullopt,
                applied != j.end() && applied->is_boolean() && applied->get<bool>());
          }
        } else if (type == "markers") {
          ++stats.markers;
          out << text << '\n';
          if (c3d && c3d_status.ok()) {
            if (auto e = protocol::decode_markers(text, c3d_markers); !e.ok()) {
              spdlog::warn("C3D: marker line not recorded: {}", e.message());
            } else {
              c3d_check(c3d->markers(c3d_markers));
            }
          }
        } else if (type == "dropped") {
          if (const auto t = j.find("total"); t != j.end() && t->is_number_unsigned())
            stats.server_dropped = t->get<std::uint64_t>();
          spdlog::warn("server dropped frames for this subscriber: {}", text);
        } else if (type == "error") {
          spdlog::error("server: {}", j.value("error", text));
          exit_code = 1;
          fatal = true;
          break;
        } else if (type == "subscribed") {
          answered = true;
          spdlog::info("server: {}", text);
        } else {
          ++stats.other;  // unknown types are skipped
        }
      } else if (!line) {
        spdlog::warn("connection lost: {}", line.status().message());
        break;
      }
      if (now >= next_flush) {
        out.flush();
        if (c3d && c3d_status.ok()) c3d_check(c3d->checkpoint());
        next_flush = now + std::chrono::seconds(1);
      }
      if (tty && now - stats.last_summary >= std::chrono::milliseconds(500)) {
        stats.roll(now);
        progress.update_text(stats.text());
      } else if (!tty && now >= next_log) {
        stats.roll(now);
        spdlog::info("{}", stats.text());
        next_log = now + std::chrono::duration_cast<Clock::duration>(
                             std::chrono::duration<double>(summary_every));
      }
    }
    (*sub)->close();
    // The stream has ended: what the C3D has is a valid file while we wait to reconnect.
    if (c3d && c3d_status.ok()) c3d_check(c3d->flush());
    if (fatal) break;
  }
  out.flush();
  if (c3d) {
    c3d_check(c3d->finish());
    const auto& c = c3d->counters();
    spdlog::info("C3D: {} frames of {} to {} ({} never received, {} late messages dropped){}",
                 c.frames, c3d->subject().empty() ? "no subject" : c3d->subject(), out_c3d_path,
                 c.filled, c.late,
                 c3d->rate_hz() ? fmt::format(", {:.6g} Hz", *c3d->rate_hz()) : std::string());
    if (!c3d_status.ok() && exit_code == 0) exit_code = 1;
  }
  progress.finish();
  if (!ever_connected && exit_code != 0) return exit_code;
  stats.roll(Clock::now());
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  spdlog::info(
      "recorded {} kinematics frames in {:.2f} s ({:.1f}/s), {} calibration and {} marker lines, "
      "dropped by server {}{}{}",
      stats.kinematics, elapsed,
      elapsed > 0 ? static_cast<double>(stats.kinematics) / elapsed : 0.0, stats.calibrations,
      stats.markers, stats.server_dropped,
      stats.reconnects ? fmt::format(", {} reconnects", stats.reconnects) : std::string(),
      out_path.empty() ? std::string() : " to " + out_path);
  if (!out_path.empty() || out_c3d_path.empty()) {
    if (!out) return clients::fail(kProgram, "writing the output failed", 1);
  }
  return exit_code;
}
