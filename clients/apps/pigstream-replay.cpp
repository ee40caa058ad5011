// pigstream-replay: streams a take (C3D, JSON Lines marker recording, or the synthetic
// subject) to a pigstream server over UDP or TCP, paced at the take's rate, after
// setting the subject's measurements and policies through the control API; with
// --static (and always with --synthetic) it first streams a calibration and locks it.
#include "pigstream/clients/cli.hpp"
#include "pigstream/clients/http_client.hpp"
#ifdef PIGSTREAM_HAVE_NATS
#include "pigstream/clients/nats_source.hpp"
#endif
#include "pigstream/clients/pacing.hpp"
#include "pigstream/clients/sender.hpp"
#include "pigstream/clients/synthetic.hpp"
#include "pigstream/clients/take.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pigstream/protocol/vsk.hpp"

#include <spdlog/spdlog.h>
#include <boost/program_options.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <thread>

namespace po = boost::program_options;
namespace fs = std::filesystem;
using namespace pigstream;
using clients::Take;

namespace {

constexpr const char* kProgram = "pigstream-replay";
constexpr std::int64_t kMaxFrame = (std::int64_t{1} << 53) - 1;  // as the server accepts
constexpr std::uint64_t kMaxCount = 1'000'000'000;
using Clock = std::chrono::steady_clock;

struct Options {
  std::string file, static_file, host = "127.0.0.1", transport = "udp", subject, vsk, map_file,
                                 ports_file;
  std::optional<std::uint16_t> port;
  std::uint16_t http_port = 9873;
  std::vector<std::string> measures;
  std::optional<double> marker_diameter;
  std::string head_offset = "off", progression = "auto";
  double speed = 1.0, default_rate = 100.0, connect_timeout = 10.0;
  bool max = false, loop = false, synthetic = false, no_control = false, force_lock = false;
  std::optional<std::int64_t> from, to;
  std::optional<std::uint64_t> loops;
};

// A file, or nats://HOST:PORT/SUBJECT: the subject's marker frames in the JetStream
// recording (docs/clients.md).
core::Result<Take> load(const std::string& source, const protocol::LabelMap& map, double rate) {
  if (source.rfind("nats://", 0) == 0) {
#ifdef PIGSTREAM_HAVE_NATS
    auto s = clients::parse_nats_source(source);
    if (!s.ok()) return s.status();
    return clients::load_nats_take(*s, map, rate);
#else
    return core::Status::FailedPrecondition(source +
                                            ": this build has no NATS support (PIGSTREAM_NATS)");
#endif
  }
  return clients::load_take(source, map, rate);
}

// Finds a numeric "frames_in" anywhere in a JSON answer (the subject's counters).
std::optional<std::uint64_t> find_frames_in(const nlohmann::json& j) {
  if (j.is_object()) {
    for (const auto& [key, value] : j.items()) {
      if (key == "frames_in" && value.is_number_unsigned()) return value.get<std::uint64_t>();
      if (auto v = find_frames_in(value)) return v;
    }
  }
  return std::nullopt;
}

struct Streamed {
  std::uint64_t frames = 0, errors = 0;
};

class Replayer {
 public:
  Replayer(const Options& o, clients::MarkerSender& sender, const std::atomic<bool>& stop,
           std::string subject)
      : o_(o),
        sender_(sender),
        stop_(stop),
        subject_(std::move(subject)),
        progress_(clients::stderr_is_tty()) {}

  // Streams the take once (or, with `loop`, until stopped or the loop count); returns
  // false when stopped.
  bool stream(const Take& take, bool loop, std::string_view what) {
    clients::Pacer pacer(o_.max ? 0.0 : o_.speed);
    const auto start = Clock::now();
    const double period = take.rate_hz > 0 ? 1.0 / take.rate_hz : 0.01;
    const double duration = *take.frames.back().time - *take.frames.front().time + period;
    // A looped take shorter than the server's 1000-frame jump-back rule would be dropped
    // as late: continue its frame numbers instead.
    const std::int64_t span = take.frames.back().frame - take.frames.front().frame + 1;
    const bool renumber = loop && span <= 1000;
    if (renumber)
      spdlog::info("{}: {} frames per loop; frame numbers continue across loops", what, span);
    std::uint64_t sent = 0;
    const std::uint64_t total = loop ? 0 : take.frames.size();
    for (std::uint64_t rep = 0;; ++rep) {
      for (const core::MarkerFrame& f : take.frames) {
        if (stop_.load()) return finish(what, sent, start, false);
        const double t = *f.time + static_cast<double>(rep) * duration;
        pacer.wait(t);
        core::MarkerFrame out = f;
        out.time = t;
        if (renumber) out.frame += static_cast<std::int64_t>(rep) * span;
        buffer_.clear();
        protocol::encode_markers(subject_, out, buffer_);
        if (auto st = sender_.send(buffer_); !st.ok()) {
          if (stop_.load()) return finish(what, sent, start, false);
          if (totals_.errors++ == 0) spdlog::warn("{}", st.message());
        } else {
          ++sent;
          ++totals_.frames;
        }
        const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
        std::optional<double> remaining;
        if (!loop && sent > 0 && !o_.max)
          remaining = std::max(0.0, (duration - (t - *take.frames.front().time)) / o_.speed);
        progress_.update(sent, total, elapsed > 0 ? static_cast<double>(sent) / elapsed : 0,
                         elapsed, remaining,
                         loop ? "loop " + std::to_string(rep + 1) : std::string(what));
      }
      if (!loop || (o_.loops && rep + 1 >= *o_.loops)) break;
    }
    return finish(what, sent, start, true);
  }

  const Streamed& totals() const { return totals_; }

 private:
  bool finish(std::string_view what, std::uint64_t sent, Clock::time_point start, bool complete) {
    progress_.finish();
    const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    spdlog::info(
        "{}: sent {} frames in {:.2f} s ({:.1f} frames/s){}{}", what, sent, elapsed,
        elapsed > 0 ? static_cast<double>(sent) / elapsed : 0.0,
        sender_.reconnects() ? fmt::format(", {} reconnects", sender_.reconnects()) : std::string(),
        complete ? "" : " (stopped)");
    return complete;
  }

  const Options& o_;
  clients::MarkerSender& sender_;
  const std::atomic<bool>& stop_;
  std::string subject_;
  clients::ProgressLine progress_;
  std::string buffer_;
  Streamed totals_;
};

// The subject's frames_in counter on the server, when it reports one.
std::optional<std::uint64_t> frames_in(const clients::HttpClient& http,
                                       const std::string& subject) {
  auto body = clients::get_subject(http, subject);
  if (!body) return std::nullopt;
  return find_frames_in(nlohmann::json::parse(*body, nullptr, false));
}

// Waits until the server's frames_in for the subject reaches `expected` (so that the
// lock sees the whole static), for at most 3 s.
void wait_for_ingest(const clients::HttpClient& http, const std::string& subject,
                     std::uint64_t expected, const std::atomic<bool>& stop) {
  const auto deadline = Clock::now() + std::chrono::seconds(3);
  std::optional<std::uint64_t> seen;
  while (!stop.load() && Clock::now() < deadline) {
    seen = frames_in(http, subject);
    if (!seen || *seen >= expected) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  spdlog::warn("server counted {} of the {} calibration frames sent before the lock",
               seen ? std::to_string(*seen) : "?", expected);
}

std::string calibration_summary(const std::string& body) {
  const auto j = nlohmann::json::parse(body, nullptr, false);
  if (!j.is_object()) return body;
  const auto text = [&](const char* key) {
    const auto it = j.find(key);
    return it == j.end() ? std::string("?") : it->dump();
  };
  return "head offset " + text("head_offset_rad") + " rad (applied " + text("head_offset_applied") +
         "), progression " + text("progression");
}

// The lock answer's quality warnings, one warning line each on stderr.
void log_quality_warnings(const std::string& body, std::string_view what) {
  const auto j = nlohmann::json::parse(body, nullptr, false);
  if (!j.is_object() || !j.contains("quality") || !j["quality"].is_object()) return;
  const auto& w = j["quality"].find("warnings");
  if (w == j["quality"].end() || !w->is_array()) return;
  for (const auto& item : *w) {
    if (!item.is_object()) continue;
    spdlog::warn("calibration on {}: {}: {}", what, item.value("code", std::string("?")),
                 item.value("message", std::string()));
  }
}

}  // namespace

int main(int argc, char** argv) {
  clients::setup_logging("replay");
  Options o;
  std::int64_t from = 0, to = 0;
  std::uint64_t loops = 0;
  int port = 0, http_port = 0;
  double marker_diameter = 0;
  po::options_description desc(
      "Usage: pigstream-replay FILE|nats://HOST:PORT/SUBJECT|--synthetic [options]\n"
      "Streams a C3D file or a JSON Lines marker recording (or the built-in synthetic subject,\n"
      "or a subject's marker frames recorded on JetStream by --nats-record) to a pigstream\n"
      "server, paced at the file's frame rate.\n\nOptions");
  desc.add_options()("help,h", "show this help and exit")("version", "print the version and exit")(
      "synthetic", "stream the built-in synthetic subject (calibration, lock, trial)")(
      "static", po::value(&o.static_file),
      "static trial (C3D or JSONL): start a calibration, stream it, lock, then FILE")(
      "host", po::value(&o.host)->default_value(o.host), "server address")(
      "transport", po::value(&o.transport)->default_value(o.transport), "udp | tcp")(
      "port", clients::number_option("port", &port, 1, 65535),
      "ingest port (default 9870 for udp, 9871 for tcp)")(
      "http-port", clients::number_option("http-port", &http_port, 1, 65535),
      "control API port (default 9873)")("ports-file", po::value(&o.ports_file),
                                         "read the ports from a server's --ports-file")(
      "subject", po::value(&o.subject),
      "subject name (default: the C3D's subject, else the file's stem)")(
      "vsk", po::value(&o.vsk), "subject measurements from a Vicon VSK file")(
      "measure", po::value(&o.measures)->composing(),
      "NAME=VALUE measurement in mm (repeatable; ShoulderOffset=50 sets both sides)")(
      "marker-diameter", clients::number_option("marker-diameter", &marker_diameter, 1.0, 100.0),
      "marker diameter in mm (default: the file's, else 14)")(
      "head-offset", po::value(&o.head_offset)->default_value(o.head_offset),
      "off | auto | RADIANS")("progression",
                              po::value(&o.progression)->default_value(o.progression),
                              "auto | facing | travel | +X | -X | +Y | -Y")(
      "speed", clients::number_option("speed", &o.speed, 0.001, 1000.0, true),
      "playback speed factor")("max", "as fast as possible (no pacing)")(
      "loop", "repeat the trial until interrupted")(
      "loops", clients::number_option("loops", &loops, std::uint64_t{1}, kMaxCount),
      "with --loop: stop after N repetitions")(
      "from", clients::number_option("from", &from, -kMaxFrame, kMaxFrame),
      "first frame number to send (C3D frame numbers)")(
      "to", clients::number_option("to", &to, -kMaxFrame, kMaxFrame), "last frame number to send")(
      "map", po::value(&o.map_file), "label map file: 'LABEL PIGNAME' per line")(
      "rate", clients::number_option("rate", &o.default_rate, 1.0, 100000.0, true),
      "frame rate for JSON Lines without times (Hz)")(
      "no-control", "do not use the control API (measurements, calibration)")(
      "force-lock", "lock even when the static breaks the lock limits")(
      "connect-timeout",
      clients::number_option("connect-timeout", &o.connect_timeout, 0.0, 86400.0, true),
      "seconds to keep trying the first TCP connection");
  clients::add_limit_options(desc);
  po::options_description hidden;
  hidden.add_options()("file", po::value(&o.file));
  po::positional_options_description pos;
  pos.add("file", 1);
  po::variables_map vm;
  if (auto code = clients::parse_command_line(kProgram, argc, argv, desc, hidden, pos, vm))
    return *code;
  o.synthetic = vm.count("synthetic") > 0;
  o.max = vm.count("max") > 0;
  o.loop = vm.count("loop") > 0;
  o.no_control = vm.count("no-control") > 0;
  o.force_lock = vm.count("force-lock") > 0;
  if (vm.count("from")) o.from = from;
  if (vm.count("to")) o.to = to;
  if (vm.count("loops")) o.loops = loops;
  if (vm.count("marker-diameter")) o.marker_diameter = marker_diameter;

  // ------------------------------------------------------------ argument checks
  if (o.synthetic == !o.file.empty())
    return clients::fail(kProgram, "give exactly one of FILE or --synthetic (see --help)");
  if (o.synthetic && !o.static_file.empty())
    return clients::fail(kProgram, "--static does not apply to --synthetic (it has its own)");
  if (o.transport != "udp" && o.transport != "tcp")
    return clients::fail(kProgram, "--transport must be udp or tcp, not '" + o.transport + "'");
  if (o.max && !vm["speed"].defaulted())
    return clients::fail(kProgram, "--speed and --max exclude each other");
  if (o.from && o.to && *o.from > *o.to) return clients::fail(kProgram, "--from is after --to");
  if (auto st = clients::check_head_offset_arg(o.head_offset); !st.ok())
    return clients::fail(kProgram, st.message());
  if (!core::progression_policy_from_name(o.progression)) {
    return clients::fail(kProgram,
                         "--progression must be auto, facing, travel, +X, -X, +Y or -Y, not '" +
                             o.progression + "'");
  }
  const clients::Transport transport =
      o.transport == "tcp" ? clients::Transport::Tcp : clients::Transport::Udp;
  clients::ServerPorts ports;
  if (!o.ports_file.empty()) {
    auto p = clients::read_ports_file(o.ports_file);
    if (!p) return clients::fail(kProgram, p.status().message());
    ports = *p;
  }
  const std::uint16_t ingest_port =
      port ? static_cast<std::uint16_t>(port)
           : (transport == clients::Transport::Tcp ? ports.ingest_tcp : ports.ingest_udp);
  o.http_port = http_port ? static_cast<std::uint16_t>(http_port) : ports.http;

  std::optional<core::CalibrationLimits> limits;
  if (auto l = clients::limits_from_options(vm); !l) {
    return clients::fail(kProgram, l.status().message());
  } else if (l->any()) {
    limits = *l;
  }

  // Measurements given on the command line.
  core::Measurements cli_measures;
  for (const auto& m : o.measures) {
    if (auto st = clients::apply_measure_arg(m, cli_measures); !st.ok())
      return clients::fail(kProgram, st.message());
  }
  if (o.marker_diameter) {
    cli_measures.set(core::Measure::MarkerDiameter, *o.marker_diameter);
  }
  std::optional<protocol::VskFile> vsk;
  if (!o.vsk.empty()) {
    auto text = clients::read_file(o.vsk);
    if (!text) return clients::fail(kProgram, text.status().message());
    auto parsed = protocol::parse_vsk(*text);
    if (!parsed) return clients::fail(kProgram, o.vsk + ": " + parsed.status().message());
    vsk = std::move(*parsed);
  }

  // ------------------------------------------------------------ takes
  protocol::LabelMap map;
  if (!o.map_file.empty()) {
    auto m = clients::load_label_map(o.map_file);
    if (!m) return clients::fail(kProgram, m.status().message());
    map = std::move(*m);
  }
  std::optional<Take> static_take;
  Take trial;
  if (o.synthetic) {
    clients::SyntheticOptions so;
    std::vector<clients::MeasurementSource> sources{{"--measure", cli_measures}};
    if (vsk) sources.push_back({"--vsk", vsk->measurements});
    sources.push_back({"the synthetic subject", so.measurements});
    so.measurements = clients::first_given(sources);
    const clients::SyntheticSubject subject(so);
    static_take = clients::synthetic_static_take(subject);
    trial = clients::synthetic_trial_take(subject);
  } else {
    auto t = load(o.file, map, o.default_rate);
    if (!t) return clients::fail(kProgram, t.status().message());
    trial = std::move(*t);
    if (!o.static_file.empty()) {
      auto s = clients::load_take(o.static_file, map, o.default_rate);
      if (!s) return clients::fail(kProgram, s.status().message());
      static_take = std::move(*s);
    }
  }
  if (auto st = clients::clip_take(trial, o.from, o.to); !st.ok())
    return clients::fail(kProgram, st.message());

  std::string subject = o.subject;
  if (subject.empty())
    subject = !trial.subject.empty() ? trial.subject : fs::path(o.file).stem().string();
  if (!protocol::valid_subject_name(subject)) {
    return clients::fail(
        kProgram, "subject name '" + subject + "' is not [A-Za-z0-9_.-]{1,64}; give --subject");
  }

  for (const Take* take : {static_take ? &*static_take : nullptr, &trial}) {
    if (take == nullptr) continue;
    if (const auto missing = clients::missing_markers(*take); !missing.empty()) {
      spdlog::warn("{}: Plug-in Gait markers in no frame: {}; the outputs that need them stay null",
                   take->source, missing);
    }
    if (const auto pelvis = clients::missing_markers(*take, true); !pelvis.empty()) {
      spdlog::info(
          "{}: pelvis markers in no frame: {} (the Spine angles need LASI, RASI and SACR "
          "or LPSI and RPSI)",
          take->source, pelvis);
    }
  }

  // Measurements: --measure, --vsk, the static's PROCESSING, the trial's PROCESSING.
  std::vector<clients::MeasurementSource> sources{{"--measure", cli_measures}};
  if (vsk) sources.push_back({"--vsk", vsk->measurements});
  if (static_take) sources.push_back({"the static's PROCESSING", static_take->measurements});
  sources.push_back({"the trial's PROCESSING", trial.measurements});
  const core::Measurements measures = clients::first_given(sources);
  if (const auto missing = measures.first_missing(); missing && !o.no_control) {
    spdlog::warn(
        "measurement {} not given (--measure, --vsk or the C3D's PROCESSING group): the outputs "
        "that need it stay null",
        core::name(*missing));
  }

  // ------------------------------------------------------------ streaming
  const auto& stop = clients::install_stop_handler();
  auto sender =
      clients::MarkerSender::open(transport, o.host, ingest_port, o.connect_timeout, &stop);
  if (!sender) return clients::fail(kProgram, sender.status().message(), 1);
  const clients::HttpClient http(o.host, o.http_port);
  spdlog::info("replaying {} ({} frames at {:.6g} Hz) as subject '{}' to {}:{} over {}",
               trial.source, trial.frames.size(), trial.rate_hz, subject, o.host, ingest_port,
               o.transport);

  if (!o.no_control) {
    const auto body = clients::measurements_body(measures, o.head_offset, o.progression, limits);
    if (auto r = clients::put_measurements(http, subject, body); !r)
      return clients::fail(kProgram, r.status().message(), 1);
    spdlog::info("measurements and policies set (head offset {}, progression {})", o.head_offset,
                 o.progression);
  }
  Replayer replayer(o, **sender, stop, subject);
  if (static_take) {
    if (o.no_control)
      return clients::fail(kProgram, "--static needs the control API (drop --no-control)");
    if (auto r = clients::start_calibration(http, subject); !r)
      return clients::fail(kProgram, r.status().message(), 1);
    spdlog::info("calibration started; streaming the static ({} frames)",
                 static_take->frames.size());
    const std::uint64_t before = frames_in(http, subject).value_or(0);
    if (!replayer.stream(*static_take, false, "static")) return 0;
    wait_for_ingest(http, subject, before + replayer.totals().frames, stop);
    auto locked = clients::lock_calibration(http, subject, o.force_lock);
    if (!locked)
      return clients::fail(kProgram, "calibration not locked: " + locked.status().message(), 1);
    spdlog::info("calibration locked: {}", calibration_summary(*locked));
    log_quality_warnings(*locked, static_take->source);
  }
  replayer.stream(trial, o.loop, "trial");
  spdlog::info("done: {} frames sent to '{}'{}", replayer.totals().frames, subject,
               replayer.totals().errors ? fmt::format(", {} send errors", replayer.totals().errors)
                                        : std::string());
  return 0;
}
