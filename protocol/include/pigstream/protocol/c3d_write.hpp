// C3D writer (docs/formats.md, "C3D results"): float storage in the Intel, DEC or MIPS
// processor format, point type groups as Nexus writes them (POINT:ANGLES with
// POINT:TYPE_GROUPS), PROCESSING values, "Subject:" labels. Pure functions over bytes, and a
// streaming writer that drives a caller-owned sink (clients/ gives it a file) with bounded
// memory. Not thread-safe: one writer per thread.
#pragma once

#include "pigstream/core/status.hpp"

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace pigstream::protocol {

enum class C3dProcessor : std::uint8_t { Intel = 84, Dec = 85, Mips = 86 };

// Limits of the format as this writer uses it.
inline constexpr std::size_t kMaxC3dWritePoints = 65535;         // header word
inline constexpr std::size_t kMaxC3dLabelChars = 64;             // one label or group name
inline constexpr std::size_t kMaxC3dParameterBlocks = 255;       // the section's block count byte
inline constexpr std::uint64_t kMaxC3dWriteFrames = 0xFFFFFFFF;  // TRIAL:ACTUAL_END_FIELD
inline constexpr std::int64_t kMaxC3dFirstFrame = 0x7FFFFFFF;

// A POINT type group as Nexus writes them: POINT:<parameter> lists the labels of the
// group, POINT:<type>_UNITS its units, and POINT:TYPE_GROUPS pairs parameter and type.
struct C3dPointGroup {
  std::string parameter;            // "ANGLES"
  std::string type;                 // "ANGLE"
  std::string units;                // "deg"
  std::vector<std::string> labels;  // full labels of the group's points
};

struct C3dLayout {
  C3dProcessor processor = C3dProcessor::Intel;
  double rate_hz = 100;
  std::int64_t first_frame = 1;     // C3D frame number of the first frame (>= 0)
  std::vector<std::string> labels;  // full point labels ("Test:LSHO"), unique
  std::vector<C3dPointGroup> groups;
  std::string units = "mm";                                // POINT:UNITS
  std::vector<std::pair<std::string, double>> processing;  // PROCESSING floats
  std::vector<std::string> subjects;                       // SUBJECTS:NAMES
  std::string software = "pigstream", version;             // MANUFACTURER
  // The parameter section is padded to at least this many blocks (room for values that a
  // streaming writer learns later, such as PROCESSING).
  std::size_t min_parameter_blocks = 0;
};

// One point of one frame. An invalid point is written as (0, 0, 0) with residual -1, as
// is a valid one with a non-finite coordinate. Readers (pigstream's, pigcheck.py, many
// others) take an all-zero point for invalid, so a valid (0, 0, 0) is written with z =
// kValidOrigin, the smallest normal float (1.2e-38).
inline constexpr float kValidOrigin = 1.17549435e-38f;
struct C3dPoint {
  float x = 0, y = 0, z = 0;
  bool valid = false;
};

// The layout against the limits above: labels present, unique, not too long; groups name
// existing labels; a positive finite rate.
core::Status check_c3d_layout(const C3dLayout& layout);

// The header block and parameter section for `frame_count` frames. Its size depends only on
// the layout, so a streaming writer rewrites it in place once the count is known.
core::Result<std::vector<std::uint8_t>> encode_c3d_head(const C3dLayout& layout,
                                                        std::uint64_t frame_count);

// Appends one frame (layout.labels.size() points) in the layout's processor format.
void append_c3d_frame(const C3dLayout& layout, std::span<const C3dPoint> points,
                      std::vector<std::uint8_t>& out);

// Bytes a sink receives from a C3dStreamWriter. append() adds at the end; write_at()
// overwrites bytes already appended (the header fix-up).
class C3dSink {
 public:
  virtual ~C3dSink() = default;
  virtual core::Status append(std::span<const std::uint8_t> bytes) = 0;
  virtual core::Status write_at(std::uint64_t offset, std::span<const std::uint8_t> bytes) = 0;
};

// Writes a C3D file frame by frame. open() writes a head that says 0 frames; frames are
// buffered (at most kBufferBytes) and appended; checkpoint() appends the buffer and then
// rewrites the head with the frames written, so that the file is a valid C3D of those frames
// from then on; finish() checkpoints and pads the data to a whole block. The sink is borrowed
// and must outlive the writer. After a sink error the writer refuses further frames.
class C3dStreamWriter {
 public:
  static constexpr std::size_t kBufferBytes = 256 * 1024;

  static core::Result<C3dStreamWriter> open(C3dLayout layout, C3dSink& sink);

  core::Status add_frame(std::span<const C3dPoint> points);  // layout.labels.size() points
  core::Status checkpoint();
  core::Status finish();
  // Values learnt after open() (live streams), written by the next checkpoint. The head must
  // keep its size (see C3dLayout::min_parameter_blocks), or that checkpoint fails.
  void set_rate_hz(double rate_hz) { layout_.rate_hz = rate_hz; }
  void set_processing(std::vector<std::pair<std::string, double>> processing) {
    layout_.processing = std::move(processing);
  }

  std::uint64_t frames() const { return frames_; }
  const C3dLayout& layout() const { return layout_; }

 private:
  C3dStreamWriter(C3dLayout layout, C3dSink& sink) : layout_(std::move(layout)), sink_(&sink) {}
  core::Status flush_buffer();

  C3dLayout layout_;
  C3dSink* sink_;
  std::vector<std::uint8_t> buffer_;
  std::uint64_t frames_ = 0, data_bytes_ = 0;
  std::size_t head_bytes_ = 0;
  bool failed_ = false, finished_ = false;
};

// A sink in memory (tests, small files).
class C3dBytesSink final : public C3dSink {
 public:
  std::vector<std::uint8_t> bytes;
  core::Status append(std::span<const std::uint8_t> b) override;
  core::Status write_at(std::uint64_t offset, std::span<const std::uint8_t> b) override;
};

// A whole file in memory: `frames` holds frame_count × labels.size() points, frame-major.
core::Result<std::vector<std::uint8_t>> write_c3d(const C3dLayout& layout,
                                                  std::span<const C3dPoint> frames);

}  // namespace pigstream::protocol
