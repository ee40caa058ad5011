// Test support: a tiny C3D writer, so that tests can build valid files in any storage
// (float or int16) and processor format (Intel, DEC, MIPS), then corrupt them.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace pigstream::testing {

struct C3dSpec {
  int proc = 84;       // 84 Intel, 85 DEC, 86 MIPS (big endian)
  bool int16 = false;  // int16 storage (x POINT:SCALE) instead of float
  float scale = 0.1f;  // POINT:SCALE magnitude for int16 storage
  float rate = 100.0f;
  int first_frame = 1;  // header first frame
  std::vector<std::string> labels;
  // frames[f][point] = {x, y, z, residual}; a negative residual marks an invalid point.
  std::vector<std::vector<std::array<float, 4>>> frames;
  int analog_words = 0;  // analog words per frame (written as a ramp, must be skipped)
  std::size_t labels_per_param = 255;                     // labels in LABELS, then LABELS2, ...
  std::vector<std::pair<std::string, float>> processing;  // PROCESSING floats
  std::vector<std::string> subject_names;                 // SUBJECTS:NAMES
  std::optional<std::pair<int, int>> actual_fields;       // TRIAL:ACTUAL_START/END_FIELD
  // More frames than the header holds: the header says 65535, POINT:LONG_FRAMES the count.
  bool long_frames = false;
};

std::vector<std::uint8_t> write_c3d(const C3dSpec& spec);

}  // namespace pigstream::testing
