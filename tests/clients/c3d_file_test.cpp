// clients::C3dFrameReader and write_synthetic_c3d: a file read chunk by chunk gives the same
// head, points and marker frames as protocol::parse_c3d of the whole file, across chunk
// boundaries and for more frames than the header's 16-bit count holds; errors name the file.
#include "pigstream/clients/c3d_file.hpp"
#include "pigstream/clients/cli.hpp"
#include "pigstream/clients/synthetic.hpp"
#include "pigstream/protocol/c3d.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

using namespace pigstream;

namespace {

namespace fs = std::filesystem;

fs::path temp_file(const std::string& name) {
  return fs::temp_directory_path() /
         ("pigstream-c3d-file-test-" + std::to_string(::getpid()) + "-" + name);
}

protocol::C3dFile parse_whole(const fs::path& p) {
  auto bytes = clients::read_file(p);
  EXPECT_TRUE(bytes.ok());
  auto f = protocol::parse_c3d(
      std::span(reinterpret_cast<const std::uint8_t*>(bytes->data()), bytes->size()));
  EXPECT_TRUE(f.ok()) << f.status().message();
  return f.ok() ? std::move(f).value() : protocol::C3dFile{};
}

// Every frame read in chunks of `chunk` equals the whole file's, points and model input.
void expect_same_frames(const fs::path& path, std::size_t chunk) {
  const protocol::C3dFile whole = parse_whole(path);
  const auto whole_frames = protocol::marker_frames(whole);
  auto reader = clients::C3dFrameReader::open(path, chunk);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  const protocol::C3dFile& head = (*reader)->head();
  EXPECT_EQ(head.frame_count, whole.frame_count);
  EXPECT_EQ(head.first_frame, whole.first_frame);
  EXPECT_EQ(head.rate_hz, whole.rate_hz);
  EXPECT_EQ(head.labels, whole.labels);
  EXPECT_TRUE(head.xyz.empty());
  const std::size_t np = whole.point_count();
  std::size_t seen = 0, chunks = 0;
  for (int pass = 0; pass < 2; ++pass) {  // rewind() reads the same frames again
    (*reader)->rewind();
    seen = 0;
    chunks = 0;
    for (;;) {
      auto more = (*reader)->next();
      ASSERT_TRUE(more.ok()) << more.status().message();
      if (!*more) break;
      ++chunks;
      const auto& c = (*reader)->chunk();
      const auto& frames = (*reader)->frames();
      ASSERT_EQ((*reader)->chunk_start(), seen);
      ASSERT_LE(frames.size(), chunk);
      ASSERT_EQ(frames.size(), c.frame_count);
      for (std::size_t i = 0; i < frames.size(); ++i, ++seen) {
        const auto& a = frames[i];
        const auto& b = whole_frames[seen];
        ASSERT_EQ(a.frame, b.frame) << seen;
        ASSERT_EQ(a.time, b.time) << seen;
        ASSERT_EQ(a.present, b.present) << seen;
        for (std::size_t m = 0; m < core::kMarkerCount; ++m) {
          if (b.present.test(m)) {
            ASSERT_EQ(a.p_lab[m], b.p_lab[m]) << seen;
          }
        }
        for (std::size_t p = 0; p < np; ++p) {
          const std::size_t w = seen * np + p, r = i * np + p;
          ASSERT_EQ(c.valid[r], whole.valid[w]);
          for (int k = 0; k < 3; ++k) {
            if (whole.valid[w]) {
              ASSERT_EQ(c.xyz[r * 3 + k], whole.xyz[w * 3 + k]);
            }
          }
        }
      }
    }
    EXPECT_EQ(seen, whole.frame_count);
    EXPECT_EQ(chunks, (whole.frame_count + chunk - 1) / chunk);
  }
}

TEST(C3dFrameReader, ChunksGiveTheWholeFilesFramesAcrossChunkBoundaries) {
  const clients::SyntheticSubject subject;
  const fs::path path = temp_file("trial.c3d");
  ASSERT_TRUE(
      clients::write_synthetic_c3d(path.string(), subject, clients::SyntheticTake::Trial, 1000)
          .ok());
  expect_same_frames(path, 7);     // 142 full chunks and a partial one
  expect_same_frames(path, 1000);  // one chunk
  expect_same_frames(path, 4096);  // one chunk, larger than the file
  fs::remove(path);
}

TEST(C3dFrameReader, MoreFramesThanTheHeadersSixteenBitCountAreAllRead) {
  const clients::SyntheticSubject subject;
  const fs::path path = temp_file("long.c3d");
  ASSERT_TRUE(
      clients::write_synthetic_c3d(path.string(), subject, clients::SyntheticTake::Trial, 70000)
          .ok());
  expect_same_frames(path, 4096);
  fs::remove(path);
}

TEST(C3dFrameReader, SyntheticStaticRepeatsTheStandingPoseAndCarriesTheMeasurements) {
  const clients::SyntheticSubject subject;
  const fs::path path = temp_file("static.c3d");
  const std::size_t n = subject.static_frame_count() + 10;
  ASSERT_TRUE(
      clients::write_synthetic_c3d(path.string(), subject, clients::SyntheticTake::Static, n).ok());
  const protocol::C3dFile whole = parse_whole(path);
  EXPECT_EQ(whole.frame_count, n);
  const auto m = protocol::measurements_from_processing(whole);
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    const auto measure = static_cast<core::Measure>(i);
    ASSERT_TRUE(m.get(measure)) << core::name(measure);
    EXPECT_NEAR(*m.get(measure), *subject.options().measurements.get(measure), 1e-4)
        << core::name(measure);
  }
  const auto frames = protocol::marker_frames(whole);
  // Frame static_frame_count() is the first pose again (float32 as stored).
  const auto first = subject.markers(subject.static_pose(0));
  const auto& again = frames[subject.static_frame_count()];
  for (std::size_t k = 0; k < core::kMarkerCount; ++k) {
    ASSERT_TRUE(again.present.test(k));
    for (int c = 0; c < 3; ++c)
      EXPECT_EQ(again.p_lab[k][c], static_cast<double>(static_cast<float>(first.p_lab[k][c])));
  }
  fs::remove(path);
}

TEST(C3dFrameReader, ErrorsNameTheFileAndSayWhetherItCouldNotBeRead) {
  auto missing = clients::C3dFrameReader::open("/nonexistent/trial.c3d");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), core::StatusCode::IOError);
  EXPECT_NE(missing.status().message().find("/nonexistent/trial.c3d"), std::string::npos);
  auto dir = clients::C3dFrameReader::open(fs::temp_directory_path());
  ASSERT_FALSE(dir.ok());
  EXPECT_EQ(dir.status().code(), core::StatusCode::IOError);

  const fs::path bad = temp_file("bad.c3d");
  std::ofstream(bad) << "not a C3D file";
  auto corrupt = clients::C3dFrameReader::open(bad);
  ASSERT_FALSE(corrupt.ok());
  EXPECT_NE(corrupt.status().code(), core::StatusCode::IOError);
  EXPECT_NE(corrupt.status().message().find(bad.string()), std::string::npos);

  // Truncated: the same error as parse_c3d of the whole file.
  const clients::SyntheticSubject subject;
  const fs::path cut = temp_file("cut.c3d");
  ASSERT_TRUE(
      clients::write_synthetic_c3d(cut.string(), subject, clients::SyntheticTake::Trial, 100).ok());
  fs::resize_file(cut, fs::file_size(cut) - 2048);
  auto bytes = clients::read_file(cut);
  auto whole = protocol::parse_c3d(
      std::span(reinterpret_cast<const std::uint8_t*>(bytes->data()), bytes->size()));
  auto streamed = clients::C3dFrameReader::open(cut);
  ASSERT_FALSE(whole.ok());
  ASSERT_FALSE(streamed.ok());
  EXPECT_EQ(streamed.status().message(), cut.string() + ": " + whole.status().message());
  fs::remove(bad);
  fs::remove(cut);
}

}  // namespace
