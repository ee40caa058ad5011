// pigstream-fuzz-seeds REFDATA_DIR OUT_DIR: seed corpora for the fuzz targets, made at test
// time from the Nexus reference files (which never enter the repository): OUT_DIR/<target>/
// gets small C3D files (the original header and parameter section; the first frames written
// again in each processor format), marker lines, a JSON Lines recording with a calibration
// and kinematics, state files, and the VSK files. The committed seeds (tests/fuzz/seeds/)
// hold the small samples of the tests. Prints what it wrote; exit 1 on an unreadable file.
#include "pigstream/core/pipeline.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/c3d_write.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pigstream/protocol/vsk.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace pigstream;

namespace {

std::size_t written = 0;

std::vector<std::uint8_t> read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

template <class Bytes>
void write_seed(const fs::path& dir, const std::string& name, const Bytes& bytes) {
  fs::create_directories(dir);
  std::ofstream out(dir / name, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
  ++written;
}

// The header block and parameter section of the original file, with no frames after them.
void c3d_head_seed(const std::vector<std::uint8_t>& bytes, const fs::path& out,
                   const std::string& stem) {
  if (bytes.size() < 1024) return;
  const std::size_t pstart = (static_cast<std::size_t>(bytes[0]) - 1) * 512;
  if (pstart + 4 > bytes.size() || bytes[pstart + 3] != 84) return;  // Intel: words little-endian
  const std::size_t dstart = bytes[16] | (static_cast<std::size_t>(bytes[17]) << 8);
  const std::size_t head = dstart >= 2 ? (dstart - 1) * 512 : 0;
  if (head == 0 || head > bytes.size()) return;
  write_seed(out / "c3d", stem + "_head.c3d",
             std::vector<std::uint8_t>(bytes.begin(), bytes.begin() + head));
}

// The first frames written again by the protocol's writer, in each processor format.
void c3d_rewritten_seeds(const protocol::C3dFile& file, const fs::path& out,
                         const std::string& stem) {
  const std::size_t frames = std::min<std::size_t>(file.frame_count, 3);
  protocol::C3dLayout layout;
  layout.rate_hz = file.rate_hz > 0 ? file.rate_hz : 100;
  layout.first_frame = std::max<std::int64_t>(file.first_frame, 0);
  layout.labels = file.labels;
  layout.subjects = file.subjects;
  const core::Measurements m = protocol::measurements_from_processing(file);
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    if (m.mm[i]) layout.processing.emplace_back("M" + std::to_string(i), *m.mm[i]);
  }
  std::vector<protocol::C3dPoint> points;
  for (std::size_t f = 0; f < frames; ++f) {
    for (std::size_t p = 0; p < file.point_count(); ++p) {
      const std::size_t idx = f * file.point_count() + p;
      points.push_back({static_cast<float>(file.xyz[idx * 3]),
                        static_cast<float>(file.xyz[idx * 3 + 1]),
                        static_cast<float>(file.xyz[idx * 3 + 2]), file.valid[idx] != 0});
    }
  }
  for (auto proc :
       {protocol::C3dProcessor::Intel, protocol::C3dProcessor::Dec, protocol::C3dProcessor::Mips}) {
    layout.processor = proc;
    auto bytes = protocol::write_c3d(layout, points);
    if (!bytes.ok()) {
      std::fprintf(stderr, "pigstream-fuzz-seeds: %s: not rewritten: %s\n", stem.c_str(),
                   bytes.status().message().c_str());
      return;
    }
    write_seed(out / "c3d", stem + "_" + std::to_string(static_cast<int>(proc)) + ".c3d", *bytes);
  }
}

// Marker lines, a recording (markers, calibration, kinematics) and the state file of a lock
// on the first frames of the take.
void stream_seeds(const protocol::C3dFile& file, const fs::path& vsk, const fs::path& out,
                  const std::string& stem) {
  const auto frames = protocol::marker_frames(file);
  if (frames.empty()) return;
  core::SubjectConfig cfg;
  cfg.measurements = protocol::measurements_from_processing(file);
  if (!vsk.empty()) {
    const auto xml = read_bytes(vsk);
    if (auto v = protocol::parse_vsk(std::string(xml.begin(), xml.end())); v.ok()) {
      for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
        if (v->measurements.mm[i]) cfg.measurements.mm[i] = v->measurements.mm[i];
      }
    }
  }
  const std::string subject = "S01";
  std::string recording;
  for (std::size_t i : {std::size_t{0}, frames.size() / 2}) {
    std::string line;
    protocol::encode_markers(subject, frames[i], line);
    write_seed(out / "markers", stem + "_" + std::to_string(i) + ".json", line);
    recording += line + "\n";
  }
  core::Pipeline pipeline(cfg);
  pipeline.start_calibration();
  core::Kinematics k;
  const std::size_t statics = std::min<std::size_t>(frames.size(), 20);
  for (std::size_t i = 0; i < statics; ++i) (void)pipeline.process(frames[i], k);
  auto cal = pipeline.lock(true);
  if (!cal.ok()) {
    std::fprintf(stderr, "pigstream-fuzz-seeds: %s: no lock (%s): no state seed\n", stem.c_str(),
                 cal.status().message().c_str());
    write_seed(out / "jsonl", stem + ".jsonl", recording);
    return;
  }
  const core::InputConvention input;
  write_seed(out / "state", stem + ".calibration.json",
             protocol::encode_calibration_state(subject, *cal, &input));
  write_seed(out / "state", stem + "_old.calibration.json",
             protocol::encode_calibration_state(subject, *cal));
  // As written before the gap filler's cluster shapes were kept (no "cluster_shapes").
  core::Calibration no_shapes = *cal;
  no_shapes.cluster_shapes = {};
  std::string pre_shapes = protocol::encode_calibration_state(subject, no_shapes);
  const std::string field = ",\"cluster_shapes\":{\"head\":null,\"thorax\":null}";
  if (const auto at = pre_shapes.find(field); at != std::string::npos) {
    pre_shapes.erase(at, field.size());
    write_seed(out / "state", stem + "_noshapes.calibration.json", pre_shapes);
  }
  std::string line;
  protocol::encode_calibration(subject, *cal, pipeline.progression(), line);
  recording += line + "\n";
  for (std::size_t i = statics; i < std::min(frames.size(), statics + 3); ++i) {
    if (!pipeline.process(frames[i], k).processed) continue;
    line.clear();
    protocol::encode_kinematics(subject, k, 1200, {}, line);
    write_seed(out / "jsonl", stem + "_kinematics_" + std::to_string(i) + ".json", line);
    recording += line + "\n";
  }
  write_seed(out / "jsonl", stem + ".jsonl", recording);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: pigstream-fuzz-seeds REFDATA_DIR OUT_DIR\n");
    return 2;
  }
  const fs::path refdata = argv[1], out = argv[2];
  std::vector<fs::path> files;
  for (const auto& e : fs::recursive_directory_iterator(refdata)) {
    if (e.is_regular_file()) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& p : files) {
    std::string ext = p.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return std::tolower(c); });
    const std::string stem = p.parent_path().filename().string() + "_" + p.stem().string();
    if (ext == ".vsk") {
      write_seed(out / "vsk", stem + ".vsk", read_bytes(p));
    } else if (ext == ".c3d") {
      const auto bytes = read_bytes(p);
      auto file = protocol::parse_c3d(bytes);
      if (!file.ok()) {
        std::fprintf(stderr, "pigstream-fuzz-seeds: %s: %s\n", p.c_str(),
                     file.status().message().c_str());
        return 1;
      }
      fs::path vsk;
      for (const auto& q : files) {
        if (q.parent_path() == p.parent_path() && q.extension() == ".vsk") vsk = q;
      }
      c3d_head_seed(bytes, out, stem);
      c3d_rewritten_seeds(*file, out, stem);
      stream_seeds(*file, vsk, out, stem);
    }
  }
  std::printf("pigstream-fuzz-seeds: %zu seeds from %zu files under %s\n", written, files.size(),
              refdata.c_str());
  return 0;
}
