// A file as the sink of protocol::C3dStreamWriter (POSIX file descriptor; appends at the
// end, rewrites the header in place). Owns the descriptor; one thread at a time.
#pragma once

#include "pigstream/core/types.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/c3d_write.hpp"

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace pigstream::clients {

class C3dFileSink final : public protocol::C3dSink {
 public:
  // Creates or truncates `path`.
  static core::Result<std::unique_ptr<C3dFileSink>> create(const std::string& path);
  ~C3dFileSink() override;
  C3dFileSink(const C3dFileSink&) = delete;
  C3dFileSink& operator=(const C3dFileSink&) = delete;

  core::Status append(std::span<const std::uint8_t> bytes) override;
  core::Status write_at(std::uint64_t offset, std::span<const std::uint8_t> bytes) override;
  core::Status close();  // flushes to disk (fsync) and closes; errors are reported once

 private:
  C3dFileSink(int fd, std::string path) : fd_(fd), path_(std::move(path)) {}
  int fd_;
  std::string path_;
  std::uint64_t size_ = 0;
};

// A C3D file read frame by frame (pigstream-process): open() reads and checks the head
// (protocol::parse_c3d_head: every error parse_c3d gives for the file), next() decodes the
// next frames into a chunk of at most `chunk_frames`, so memory does not grow with the
// file's length. Errors: IOError when the file cannot be read, Error for bad content (each
// message names the file). Owns its descriptor; one thread at a time.
class C3dFrameReader {
 public:
  static constexpr std::size_t kDefaultChunkFrames = 1024;
  static core::Result<std::unique_ptr<C3dFrameReader>> open(
      const std::filesystem::path& path, std::size_t chunk_frames = kDefaultChunkFrames);
  ~C3dFrameReader();
  C3dFrameReader(const C3dFrameReader&) = delete;
  C3dFrameReader& operator=(const C3dFrameReader&) = delete;

  // Everything but the points (xyz and valid empty).
  const protocol::C3dFile& head() const { return head_; }
  // Reads the next chunk: true when it holds frames, false at the end of the file.
  core::Result<bool> next();
  // Back to the first frame.
  void rewind() { next_frame_ = 0; }
  // The chunk last read: its points laid out as a C3dFile's (first_frame and frame_count
  // of the chunk; no parameters), its index of the first frame in the file, and its frames
  // as model input (protocol::marker_frames).
  const protocol::C3dFile& chunk() const { return chunk_; }
  std::size_t chunk_start() const { return chunk_start_; }
  const std::vector<core::MarkerFrame>& frames() const { return frames_; }

 private:
  C3dFrameReader(int fd, std::string path, std::size_t chunk_frames)
      : fd_(fd), path_(std::move(path)), chunk_frames_(chunk_frames) {}
  int fd_;
  std::string path_;
  std::size_t chunk_frames_;
  protocol::C3dFile head_, chunk_;
  std::size_t next_frame_ = 0, chunk_start_ = 0;
  std::vector<std::uint8_t> bytes_;
  std::vector<core::MarkerFrame> frames_;
};

}  // namespace pigstream::clients
