// protocol::parse_c3d (C3D files replayed or processed) and what the clients read from a
// parsed file: marker frames, PROCESSING measurements, which points are markers.
#include "fuzz.hpp"

#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/c3d_results.hpp"

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto file = protocol::parse_c3d({data, size});
  if (!file.ok()) return 0;
  fuzz::check(file->xyz.size() == file->frame_count * file->point_count() * 3 &&
                  file->valid.size() == file->frame_count * file->point_count(),
              "point storage matches frames x points");
  const auto frames = protocol::marker_frames(*file);
  fuzz::check(frames.size() == file->frame_count, "one marker frame per C3D frame");
  if (!file->subjects.empty()) {
    (void)protocol::marker_frames(*file, protocol::LabelMap{{}, file->subjects.front()});
  }
  std::optional<double> head_offset;
  (void)protocol::measurements_from_processing(*file, &head_offset);
  for (std::size_t i : protocol::c3d_marker_points(*file)) {
    fuzz::check(i < file->point_count(), "marker point indices are in range");
  }
  (void)file->point_index("LFHD");
  return 0;
}
