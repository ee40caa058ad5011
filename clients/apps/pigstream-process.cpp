// pigstream-process: the pipeline offline (docs/clients.md). Calibrates on a static C3D,
// then writes one kinematics line per frame of a trial C3D, after a first calibration
// line. Offline, the progression policy "auto" is decided from the whole trial. Both files
// are read a chunk of frames at a time (clients::C3dFrameReader), so memory does not grow
// with the trial's length; "auto" takes a first pass over the trial for its first and last
// C7 (and reads the whole trial only when those give no travel axis: see below).
#include "pigstream/clients/c3d_file.hpp"
#include "pigstream/clients/cli.hpp"
#include "pigstream/clients/take.hpp"
#include "pigstream/clients/version.hpp"
#include "pigstream/core/pipeline.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/c3d_results.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pigstream/protocol/vsk.hpp"

#include <spdlog/spdlog.h>
#include <boost/program_options.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <vector>

namespace po = boost::program_options;
using namespace pigstream;

namespace {

constexpr const char* kProgram = "pigstream-process";

int fail(const std::string& message, int code) { return clients::fail(kProgram, message, code); }

// Exit codes: 2 for bad arguments and bad input, 1 for a file that cannot be read or written.
constexpr int kBadInput = 2, kIoError = 1;

// The exit code of a reader's error: an unreadable file or bad content.
int code_of(const core::Status& st) {
  return st.code() == core::StatusCode::IOError ? kIoError : kBadInput;
}

// Calls `each(frame, chunk, index_in_chunk)` for every frame of the file, in order.
template <class Each>
core::Status for_each_frame(clients::C3dFrameReader& reader, Each&& each) {
  reader.rewind();
  for (;;) {
    auto more = reader.next();
    if (!more) return more.status();
    if (!*more) return core::Status::Ok();
    const auto& frames = reader.frames();
    for (std::size_t i = 0; i < frames.size(); ++i) {
      if (core::Status st = each(frames[i], reader.chunk(), i); !st.ok()) return st;
    }
  }
}

// progression_from_trial over the whole trial, streamed (core::TrialProgression: the same
// answer in bounded memory, given the frame count from the C3D's header).
core::Result<std::optional<core::Axis>> trial_progression(clients::C3dFrameReader& reader) {
  core::TrialProgression progression(reader.head().frame_count);
  core::Status st = for_each_frame(reader, [&](const core::MarkerFrame& f, const auto&, auto) {
    progression.add(f);
    return core::Status::Ok();
  });
  if (!st.ok()) return st;
  return progression.result();
}

struct Options {
  std::string static_path, trial_path, vsk_path, out_path, out_c3d_path;
  protocol::C3dProcessor c3d_format = protocol::C3dProcessor::Intel;
  bool nexus_bones = false;
  std::optional<double> marker_diameter;
  std::vector<std::string> measures;
  core::HeadOffsetPolicy head_offset;
  core::ProgressionPolicy progression = core::ProgressionPolicy::Auto;
  bool force_lock = false;
};

}  // namespace

int main(int argc, char** argv) {
  clients::setup_logging(kProgram);

  Options opt;
  std::string head_offset_text = "off", progression_text = "auto", c3d_format_text = "intel";
  double marker_diameter = 0;
  po::options_description desc(
      "pigstream-process --static STATIC.c3d --trial TRIAL.c3d [options]\n"
      "Runs the Plug-in Gait upper-body pipeline offline: calibrates on the static trial,\n"
      "then writes JSON Lines: a calibration line, then one kinematics line per trial frame.\n"
      "Measurements come from the first of: --measure, --vsk, the static's PROCESSING group,\n"
      "the trial's PROCESSING group.\nOptions");
  desc.add_options()("help,h", "this help")("version", "print the version and exit")(
      "static", po::value(&opt.static_path)->value_name("STATIC.c3d"),
      "static (calibration) trial")("trial", po::value(&opt.trial_path)->value_name("TRIAL.c3d"),
                                    "trial to process")(
      "vsk", po::value(&opt.vsk_path)->value_name("SUBJECT.vsk"),
      "subject measurements (Vicon VSK)")(
      "marker-diameter",
      clients::number_option("marker-diameter", &marker_diameter, 1.0, 100.0)->value_name("MM"),
      "marker diameter (default 14)")(
      "measure", po::value(&opt.measures)->value_name("NAME=VALUE"),
      "a measurement in mm, e.g. LShoulderOffset=50 or ShoulderOffset=50 (both sides); repeatable")(
      "head-offset", po::value(&head_offset_text)->value_name("off|auto|RADIANS"),
      "head offset policy (default off: computed and reported, not applied)")(
      "progression", po::value(&progression_text)->value_name("POLICY"),
      "auto (default: from the whole trial, as Nexus), facing, travel, +X, -X, +Y, -Y")(
      "force-lock", po::bool_switch(&opt.force_lock),
      "lock even when the static breaks the lock limits")(
      "out", po::value(&opt.out_path)->value_name("FILE.jsonl"), "output file (default stdout)")(
      "nexus-bones", po::bool_switch(&opt.nexus_bones),
      "add the segments as the bone points Nexus writes (\"nexus_bones\": HEDO HEDA HEDL HEDP "
      "...)")("out-c3d", po::value(&opt.out_c3d_path)->value_name("FILE.c3d"),
              "also write the trial's markers and the results as a C3D file, laid out as Nexus's")(
      "c3d-format", po::value(&c3d_format_text)->value_name("intel|dec|mips"),
      "processor format of --out-c3d (default intel: little-endian float)");
  clients::add_limit_options(desc);
  po::variables_map vm;
  if (auto code = clients::parse_command_line(kProgram, argc, argv, desc, {}, {}, vm)) return *code;
  if (opt.static_path.empty() || opt.trial_path.empty()) {
    return fail("--static and --trial are required (see --help)", kBadInput);
  }
  if (auto st = clients::check_head_offset_arg(head_offset_text); !st.ok())
    return fail(st.message(), kBadInput);
  opt.head_offset = *core::head_offset_policy_from_text(head_offset_text);
  const auto prog_policy = core::progression_policy_from_name(progression_text);
  if (!prog_policy)
    return fail("--progression: expected auto, facing, travel, +X, -X, +Y or -Y, got '" +
                    progression_text + "'",
                kBadInput);
  opt.progression = *prog_policy;
  if (c3d_format_text == "intel") {
    opt.c3d_format = protocol::C3dProcessor::Intel;
  } else if (c3d_format_text == "dec") {
    opt.c3d_format = protocol::C3dProcessor::Dec;
  } else if (c3d_format_text == "mips") {
    opt.c3d_format = protocol::C3dProcessor::Mips;
  } else {
    return fail("--c3d-format: expected intel, dec or mips, got '" + c3d_format_text + "'",
                kBadInput);
  }
  if (vm.count("marker-diameter")) opt.marker_diameter = marker_diameter;

  auto limits = clients::limits_from_options(vm);
  if (!limits) return fail(limits.status().message(), kBadInput);

  // Measurements, by precedence.
  core::Measurements measures;
  for (const auto& m : opt.measures) {
    if (auto st = clients::apply_measure_arg(m, measures); !st)
      return fail(st.message(), kBadInput);
  }
  if (opt.marker_diameter) {
    measures.set(core::Measure::MarkerDiameter, *opt.marker_diameter);
  }
  auto static_reader = clients::C3dFrameReader::open(opt.static_path);
  if (!static_reader)
    return fail(static_reader.status().message(), code_of(static_reader.status()));
  auto trial_reader = clients::C3dFrameReader::open(opt.trial_path);
  if (!trial_reader) return fail(trial_reader.status().message(), code_of(trial_reader.status()));
  const protocol::C3dFile* static_file = &(*static_reader)->head();
  const protocol::C3dFile* trial_file = &(*trial_reader)->head();
  std::vector<clients::MeasurementSource> sources{{"--measure", measures}};
  if (!opt.vsk_path.empty()) {
    auto text = clients::read_file(opt.vsk_path);
    if (!text) return fail(text.status().message(), kIoError);
    auto vsk = protocol::parse_vsk(*text);
    if (!vsk) return fail(opt.vsk_path + ": " + vsk.status().message(), kBadInput);
    sources.push_back({"--vsk", vsk->measurements});
  }
  sources.push_back(
      {"the static trial's PROCESSING", protocol::measurements_from_processing(*static_file)});
  sources.push_back(
      {"the trial's PROCESSING", protocol::measurements_from_processing(*trial_file)});
  measures = clients::first_given(sources);
  if (auto missing = measures.first_missing()) {
    return fail("required measurement " + std::string(core::name(*missing)) +
                    " not found (give --measure, --vsk, or a C3D with a PROCESSING group)",
                kBadInput);
  }

  if (static_file->frame_count == 0) return fail(opt.static_path + ": no frames", kBadInput);
  if (trial_file->frame_count == 0) return fail(opt.trial_path + ": no frames", kBadInput);
  std::string subject;
  if (!trial_file->subjects.empty()) subject = trial_file->subjects.front();
  if (subject.empty() || !protocol::valid_subject_name(subject)) {
    subject = std::filesystem::path(opt.trial_path).stem().string();
  }
  if (!protocol::valid_subject_name(subject)) subject = "subject";

  core::SubjectConfig config;
  config.measurements = measures;
  config.head_offset = opt.head_offset;
  config.progression = opt.progression;
  config.limits = *limits;
  core::Pipeline pipeline(config);
  core::Kinematics k;
  pipeline.start_calibration();
  if (core::Status st = for_each_frame(**static_reader,
                                       [&](const core::MarkerFrame& f, const auto&, auto) {
                                         pipeline.process(f, k);
                                         return core::Status::Ok();
                                       });
      !st.ok()) {
    return fail(st.message(), code_of(st));
  }
  auto calibration = pipeline.lock(opt.force_lock);
  if (!calibration) {
    return fail(opt.static_path + ": lock refused: " + calibration.status().message() +
                    " (--force-lock to lock anyway)",
                kBadInput);
  }
  clients::log_calibration_warnings(opt.static_path, calibration->quality);
  if (opt.progression == core::ProgressionPolicy::Auto) {
    const auto found = trial_progression(**trial_reader);
    if (!found) return fail(found.status().message(), code_of(found.status()));
    const auto axis = *found;
    if (axis) {
      pipeline.set_offline_progression(*axis);
    } else {
      spdlog::warn(
          "{}: no progression from the trial (no C7 travel, no T10/CLAV/STRN); using the "
          "static's facing",
          opt.trial_path);
    }
  }
  const auto head_offset = pipeline.calibration()->head_offset_rad;
  spdlog::info("{}: calibrated on {} frames, head offset {} ({}), progression {}", subject,
               calibration->frames_used,
               head_offset ? fmt::format("{:.6g} rad", *head_offset) : "not computed",
               pipeline.calibration()->head_offset_applied ? "applied" : "not applied",
               pipeline.progression() ? core::name(*pipeline.progression()) : "none");

  std::ofstream file_out;
  if (!opt.out_path.empty()) {
    file_out.open(opt.out_path, std::ios::binary | std::ios::trunc);
    if (!file_out) return fail(clients::cannot_write(opt.out_path), kIoError);
  }
  std::ostream& out = opt.out_path.empty() ? std::cout : file_out;
  // --out-c3d: the trial's markers (not Nexus's outputs) and ours, frame by frame.
  std::unique_ptr<clients::C3dFileSink> c3d_sink;
  std::optional<protocol::C3dStreamWriter> c3d;
  std::vector<std::size_t> c3d_markers;
  if (!opt.out_c3d_path.empty()) {
    protocol::ResultsC3dSpec spec;
    const bool prefixed =
        std::any_of(trial_file->labels.begin(), trial_file->labels.end(),
                    [](const std::string& l) { return l.find(':') != std::string::npos; });
    spec.subject = subject;
    spec.prefix_labels = prefixed;
    std::set<std::string> seen;
    for (std::size_t i : protocol::c3d_marker_points(*trial_file)) {
      if (!seen.insert(trial_file->names[i]).second) continue;  // another subject's marker
      c3d_markers.push_back(i);
      spec.marker_labels.push_back(trial_file->names[i]);
    }
    spec.rate_hz = trial_file->rate_hz;
    spec.first_frame = trial_file->first_frame;
    spec.measurements = measures;
    spec.head_offset_rad = pipeline.calibration()->head_offset_rad;
    spec.head_offset_applied = pipeline.calibration()->head_offset_applied;
    spec.processor = opt.c3d_format;
    spec.version = std::string(clients::version());
    auto sink = clients::C3dFileSink::create(opt.out_c3d_path);
    if (!sink) return fail(sink.status().message(), kIoError);
    c3d_sink = std::move(*sink);
    auto w = protocol::C3dStreamWriter::open(protocol::results_layout(spec), *c3d_sink);
    if (!w) return fail(opt.out_c3d_path + ": " + w.status().message(), kIoError);
    c3d.emplace(std::move(*w));
  }
  std::vector<protocol::C3dPoint> c3d_marker_row, c3d_row;
  // `index`: the frame's index in `chunk` (the reader's chunk of the trial's points).
  const auto add_c3d_frame = [&](const protocol::C3dFile& chunk, std::size_t index,
                                 const core::Kinematics* kin) {
    const std::size_t np = chunk.point_count();
    c3d_marker_row.clear();
    for (std::size_t i : c3d_markers) {
      const std::size_t idx = index * np + i;
      c3d_marker_row.push_back({static_cast<float>(chunk.xyz[idx * 3]),
                                static_cast<float>(chunk.xyz[idx * 3 + 1]),
                                static_cast<float>(chunk.xyz[idx * 3 + 2]), chunk.valid[idx] != 0});
    }
    protocol::results_points(c3d_marker_row, kin, c3d_row);
    return c3d->add_frame(c3d_row);
  };

  protocol::PartsFilter parts;
  parts.nexus_bones = opt.nexus_bones;
  std::string line;
  protocol::encode_calibration(subject, *pipeline.calibration(), pipeline.progression(), line);
  line.push_back('\n');
  out << line;
  std::size_t written = 0;
  bool c3d_failed = false;
  const core::Status read = for_each_frame(
      **trial_reader,
      [&](const core::MarkerFrame& f, const protocol::C3dFile& chunk, std::size_t index) {
        const bool processed = pipeline.process(f, k).processed;
        if (c3d) {
          if (auto st = add_c3d_frame(chunk, index, processed ? &k : nullptr); !st.ok()) {
            c3d_failed = true;
            return st;
          }
        }
        if (!processed) return core::Status::Ok();
        line.clear();
        protocol::encode_kinematics(subject, k, std::nullopt, parts, line);
        line.push_back('\n');
        out << line;
        ++written;
        return core::Status::Ok();
      });
  if (c3d_failed) return fail(opt.out_c3d_path + ": " + read.message(), 1);
  if (!read.ok()) return fail(read.message(), code_of(read));
  out.flush();
  if (!out)
    return fail("write failed" + (opt.out_path.empty() ? std::string() : " on " + opt.out_path),
                kIoError);
  if (c3d) {
    core::Status st = c3d->finish();
    if (st.ok()) st = c3d_sink->close();
    if (!st.ok()) return fail(opt.out_c3d_path + ": " + st.message(), kIoError);
    spdlog::info("{}: {} frames written to {}", subject, c3d->frames(), opt.out_c3d_path);
  }
  const auto& c = pipeline.counters();
  spdlog::info("{}: {} kinematics frames written ({} late, {} lost)", subject, written, c.late,
               c.lost);
  return 0;
}
