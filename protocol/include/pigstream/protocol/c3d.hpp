// C3D reader (pure function over bytes): header, parameter section, 3D points.
// Handles float and int16 storage, Intel/DEC/MIPS processor formats, "Subject:" label
// prefixes and invalid (negative-residual) points; rejects truncated or corrupt input
// with a clear message. The result owns its data; it is an immutable value.
#pragma once

#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"
#include "pigstream/protocol/labels.hpp"

#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::protocol {

inline constexpr std::size_t kMaxC3dBytes = std::size_t{1} << 31;  // 2 GiB

struct C3dParameter {
  std::int8_t type = 0;  // -1 char, 1 byte, 2 int16, 4 float
  std::vector<std::uint8_t> dims;
  std::vector<double> numbers;       // numeric values, column-major as stored
  std::vector<std::string> strings;  // char values split by the first dimension, trimmed
};

struct C3dFile {
  double rate_hz = 0;
  std::int64_t first_frame = 1;  // C3D frame number of frame index 0
  std::size_t frame_count = 0;
  std::vector<std::string> labels;    // as stored, trimmed ("Test:LSHO")
  std::vector<std::string> names;     // labels with any "Subject:" prefix removed
  std::vector<std::string> subjects;  // distinct prefixes, or SUBJECTS:NAMES
  // xyz[(frame * point_count + point) * 3 + k], the stored float32 (or int16 x scale)
  // widened to double; valid[] false for invalid points (negative residual, all zero).
  std::vector<double> xyz;
  std::vector<std::uint8_t> valid;
  // parameters[GROUP][NAME], upper-case names.
  std::map<std::string, std::map<std::string, C3dParameter>> parameters;
  // Where and how the frames are stored (for decode_c3d_frames): the data section's byte
  // offset, bytes per frame (points and analog words), POINT:SCALE (< 0: float storage) and
  // the processor type (84 Intel, 85 DEC, 86 MIPS).
  std::uint64_t data_offset = 0;
  std::size_t frame_bytes = 0;
  double point_scale = -1;
  std::uint8_t processor = 84;

  std::size_t point_count() const { return labels.size(); }
  std::optional<std::size_t> point_index(std::string_view name) const;  // by stripped name
  const C3dParameter* parameter(std::string_view group, std::string_view name) const;
};

core::Result<C3dFile> parse_c3d(std::span<const std::uint8_t> bytes);

// Reading a file in pieces (bounded memory): parse_c3d_head takes the file's first
// min(file_size, kC3dHeadBytes) bytes and its size and returns everything but the points
// (xyz and valid empty; frame_count checked against file_size, with parse_c3d's errors);
// decode_c3d_frames then decodes whole frames of the data section (`rows`: bytes from
// data_offset + i * frame_bytes, a multiple of frame_bytes) into `xyz` and `valid`, laid
// out as C3dFile's for those frames. parse_c3d is the two over the whole file.
inline constexpr std::size_t kC3dHeadBytes = 256 * 1024;  // header + the largest parameters
core::Result<C3dFile> parse_c3d_head(std::span<const std::uint8_t> bytes, std::uint64_t file_size);
void decode_c3d_frames(const C3dFile& head, std::span<const std::uint8_t> rows,
                       std::vector<double>& xyz, std::vector<std::uint8_t>& valid);

// The frames of the file as model input, each point mapped by labels.hpp's rule (an
// exact name is preferred to a case-folded one when a file holds both); C3D frame
// numbers, time = frame / rate, so that frame 695 at 120 Hz is at 5.7917 s.
std::vector<core::MarkerFrame> marker_frames(const C3dFile& file, const LabelMap& map = {});

// Subject measurements from the PROCESSING group (e.g. LShoulderOffset, MarkerDiameter);
// absent ones stay absent, a 0 is a value. HeadOffset, when present, into `head_offset_rad`.
core::Measurements measurements_from_processing(const C3dFile& file,
                                                std::optional<double>* head_offset_rad = nullptr);

}  // namespace pigstream::protocol
