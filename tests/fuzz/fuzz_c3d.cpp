// protocol::parse_c3d (C3D files replayed or processed) and what the clients read from a
// parsed file: marker frames, PROCESSING measurements, which points are markers; and the
// chunked reader (parse_c3d_head, then decode_c3d_frames a few frames at a time, as
// clients::C3dFrameReader reads a file) against parse_c3d over the same bytes.
#include "fuzz.hpp"

#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/c3d_results.hpp"

#include <algorithm>
#include <cstring>

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto file = protocol::parse_c3d({data, size});
  // A head cut short of the parameters must fail cleanly, never read past what it was given.
  (void)protocol::parse_c3d_head({data, size / 2}, size);
  auto head = protocol::parse_c3d_head({data, std::min(size, protocol::kC3dHeadBytes)}, size);
  if (size <= protocol::kC3dHeadBytes) {
    fuzz::check(head.ok() == file.ok(), "parse_c3d_head accepts what parse_c3d accepts");
  }
  if (head.ok() && file.ok()) {
    fuzz::check(head->frame_count == file->frame_count && head->labels == file->labels &&
                    head->frame_bytes == file->frame_bytes &&
                    head->data_offset == file->data_offset,
                "the head describes the frames parse_c3d read");
    fuzz::check(head->xyz.empty() && head->valid.empty(), "the head holds no points");
    std::vector<double> xyz, chunk_xyz;
    std::vector<std::uint8_t> valid, chunk_valid;
    constexpr std::size_t kChunkFrames = 3;  // several chunks for the seeds' frame counts
    for (std::size_t f = 0; f < head->frame_count && head->frame_bytes > 0; f += kChunkFrames) {
      const std::size_t n = std::min(kChunkFrames, head->frame_count - f);
      const std::uint64_t at = head->data_offset + f * head->frame_bytes;
      if (at + n * head->frame_bytes > size) break;  // parse_c3d checked this: not reached
      protocol::decode_c3d_frames(*head, {data + at, n * head->frame_bytes}, chunk_xyz,
                                  chunk_valid);
      xyz.insert(xyz.end(), chunk_xyz.begin(), chunk_xyz.end());
      valid.insert(valid.end(), chunk_valid.begin(), chunk_valid.end());
    }
    fuzz::check(xyz.size() == file->xyz.size() && valid == file->valid &&
                    (xyz.empty() ||
                     std::memcmp(xyz.data(), file->xyz.data(), xyz.size() * sizeof(double)) == 0),
                "the chunked frames are parse_c3d's, bit for bit");
  }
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
