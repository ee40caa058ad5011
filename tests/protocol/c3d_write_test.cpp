// The C3D writer (protocol/c3d_write.hpp): what it writes reads back with pigstream's reader
// to the same values in every processor format; the streaming writer leaves a valid file
// after every checkpoint; the format's limits are errors.
#include "pigstream/protocol/c3d_write.hpp"

#include "pigstream/protocol/c3d.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>

namespace pigstream::protocol {
namespace {

std::string numbered(int i) {
  std::string s = std::to_string(i);
  s.insert(s.begin(), 'P');
  return s;
}

C3dLayout results_layout(C3dProcessor proc = C3dProcessor::Intel) {
  C3dLayout l;
  l.processor = proc;
  l.rate_hz = 120;
  l.first_frame = 695;
  l.labels = {"Test:LFHD", "Test:LSJC", "Test:LShoulderAngles", "Test:HEDO"};
  l.groups = {{"ANGLES", "ANGLE", "deg", {"Test:LShoulderAngles"}},
              {"MODELED_MARKERS", "MODELED_MARKER", "mm", {"Test:LSJC"}}};
  l.processing = {{"LShoulderOffset", 50}, {"HeadOffset", 0.25}};
  l.subjects = {"Test"};
  l.version = "1.2.3";
  return l;
}

// frames × points with random values, every 7th point invalid.
std::vector<C3dPoint> random_points(std::size_t frames, std::size_t points, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> v(-3000.0f, 3000.0f);
  std::vector<C3dPoint> out(frames * points);
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i] = {v(rng), v(rng), v(rng), i % 7 != 3};
  }
  return out;
}

void expect_points(const C3dFile& f, const std::vector<C3dPoint>& want) {
  ASSERT_EQ(f.xyz.size(), want.size() * 3);
  for (std::size_t i = 0; i < want.size(); ++i) {
    ASSERT_EQ(f.valid[i] != 0, want[i].valid) << "point " << i;
    if (!want[i].valid) continue;
    ASSERT_EQ(f.xyz[i * 3 + 0], static_cast<double>(want[i].x)) << "point " << i;
    ASSERT_EQ(f.xyz[i * 3 + 1], static_cast<double>(want[i].y)) << "point " << i;
    ASSERT_EQ(f.xyz[i * 3 + 2], static_cast<double>(want[i].z)) << "point " << i;
  }
}

class C3dWriteFormats : public ::testing::TestWithParam<C3dProcessor> {};

TEST_P(C3dWriteFormats, ReadsBackToTheSameValuesLabelsGroupsAndParameters) {
  const C3dLayout l = results_layout(GetParam());
  const auto points = random_points(50, l.labels.size(), 1);
  auto bytes = write_c3d(l, points);
  ASSERT_TRUE(bytes.ok()) << bytes.status().message();
  EXPECT_EQ(bytes->size() % 512, 0u);
  auto f = parse_c3d(*bytes);
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->rate_hz, 120.0);
  EXPECT_EQ(f->first_frame, 695);
  EXPECT_EQ(f->frame_count, 50u);
  EXPECT_EQ(f->labels, l.labels);
  EXPECT_EQ(f->names, (std::vector<std::string>{"LFHD", "LSJC", "LShoulderAngles", "HEDO"}));
  EXPECT_EQ(f->subjects, std::vector<std::string>{"Test"});
  expect_points(*f, points);
  const C3dParameter* angles = f->parameter("POINT", "ANGLES");
  ASSERT_NE(angles, nullptr);
  EXPECT_EQ(angles->strings, std::vector<std::string>{"Test:LShoulderAngles"});
  const C3dParameter* units = f->parameter("POINT", "ANGLE_UNITS");
  ASSERT_NE(units, nullptr);
  EXPECT_EQ(units->strings, std::vector<std::string>{"deg"});
  const C3dParameter* groups = f->parameter("POINT", "TYPE_GROUPS");
  ASSERT_NE(groups, nullptr);
  EXPECT_EQ(groups->dims, (std::vector<std::uint8_t>{20, 2, 2}));
  EXPECT_EQ(groups->strings,
            (std::vector<std::string>{"ANGLES", "ANGLE", "MODELED_MARKERS", "MODELED_MARKER"}));
  std::optional<double> head;
  const core::Measurements m = measurements_from_processing(*f, &head);
  EXPECT_EQ(m.get(core::Measure::LShoulderOffset), 50.0);
  ASSERT_TRUE(head);
  EXPECT_EQ(*head, static_cast<double>(0.25f));
  const C3dParameter* software = f->parameter("MANUFACTURER", "SOFTWARE");
  ASSERT_NE(software, nullptr);
  EXPECT_EQ(software->strings, std::vector<std::string>{"pigstream"});
}

INSTANTIATE_TEST_SUITE_P(Processors, C3dWriteFormats,
                         ::testing::Values(C3dProcessor::Intel, C3dProcessor::Dec,
                                           C3dProcessor::Mips),
                         [](const auto& p) {
                           switch (p.param) {
                             case C3dProcessor::Intel:
                               return std::string("Intel");
                             case C3dProcessor::Dec:
                               return std::string("Dec");
                             default:
                               return std::string("Mips");
                           }
                         });

TEST(C3dWrite, AValidPointWithANonFiniteCoordinateIsWrittenInvalid) {
  C3dLayout l = results_layout();
  std::vector<C3dPoint> p(l.labels.size(), C3dPoint{1, 2, 3, true});
  p[1].y = std::numeric_limits<float>::quiet_NaN();
  p[2].z = std::numeric_limits<float>::infinity();
  auto f = parse_c3d(*write_c3d(l, p));
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(f->valid, (std::vector<std::uint8_t>{1, 0, 0, 1}));
}

TEST(C3dWrite, AValidPointAtTheOriginStaysValidNudgedByTheSmallestFloat) {
  C3dLayout l = results_layout();
  std::vector<C3dPoint> p(l.labels.size(), C3dPoint{0, 0, 0, true});
  p[3].valid = false;
  for (C3dProcessor proc : {C3dProcessor::Intel, C3dProcessor::Dec, C3dProcessor::Mips}) {
    l.processor = proc;
    auto f = parse_c3d(*write_c3d(l, p));
    ASSERT_TRUE(f.ok());
    EXPECT_EQ(f->valid, (std::vector<std::uint8_t>{1, 1, 1, 0}));
    EXPECT_EQ(f->xyz[0], 0.0);
    EXPECT_EQ(f->xyz[2], static_cast<double>(kValidOrigin));
  }
}

TEST(C3dWrite, InvalidPointsCarryResidualMinusOne) {
  C3dLayout l = results_layout();
  l.labels = {"A"};
  l.groups.clear();
  auto bytes = write_c3d(l, std::vector<C3dPoint>{C3dPoint{5, 6, 7, false}});
  ASSERT_TRUE(bytes.ok());
  const std::size_t data = (bytes->at(512 + 2) + 1) * 512;  // after header and parameters
  float resid;
  std::memcpy(&resid, bytes->data() + data + 12, 4);
  EXPECT_EQ(resid, -1.0f);
  float x;
  std::memcpy(&x, bytes->data() + data, 4);
  EXPECT_EQ(x, 0.0f);
}

TEST(C3dWrite, TheHeadHasTheSameSizeForAnyFrameCount) {
  const C3dLayout l = results_layout();
  const auto a = encode_c3d_head(l, 0), b = encode_c3d_head(l, 1), c = encode_c3d_head(l, 100000);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_EQ(a->size(), b->size());
  EXPECT_EQ(a->size(), c->size());
}

TEST(C3dWrite, FrameNumbersBeyondTheHeadersSixteenBitsReadBackFromTheTrialGroup) {
  C3dLayout l = results_layout();
  l.first_frame = 60000;
  const auto points = random_points(10000, l.labels.size(), 2);
  auto f = parse_c3d(*write_c3d(l, points));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->first_frame, 60000);
  EXPECT_EQ(f->frame_count, 10000u);
  expect_points(*f, points);
}

TEST(C3dWrite, MoreThan255LabelsGoOnInLabels2) {
  C3dLayout l = results_layout();
  l.groups.clear();
  l.labels.clear();
  for (int i = 0; i < 600; ++i) l.labels.push_back(numbered(i));
  const auto points = random_points(3, l.labels.size(), 3);
  auto f = parse_c3d(*write_c3d(l, points));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->labels, l.labels);
  ASSERT_NE(f->parameter("POINT", "LABELS3"), nullptr);
  expect_points(*f, points);
}

TEST(C3dWrite, AnEmptyRecordingIsAValidFileOfNoFrames) {
  auto f = parse_c3d(*write_c3d(results_layout(), {}));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->frame_count, 0u);
  EXPECT_EQ(f->labels.size(), 4u);
}

TEST(C3dStreamWriter, TheFileIsValidAfterEveryCheckpointAndHoldsTheFramesCheckpointed) {
  const C3dLayout l = results_layout();
  const auto points = random_points(200, l.labels.size(), 4);
  C3dBytesSink sink;
  auto w = C3dStreamWriter::open(l, sink);
  ASSERT_TRUE(w.ok());
  ASSERT_TRUE(parse_c3d(sink.bytes).ok());  // already a valid file of no frames
  const std::size_t n = l.labels.size();
  for (std::size_t fr = 0; fr < 200; ++fr) {
    ASSERT_TRUE(w->add_frame(std::span(points).subspan(fr * n, n)).ok());
    if (fr % 37 == 0) {
      ASSERT_TRUE(w->checkpoint().ok());
      // What a reader sees if the writer stopped here (frames after it still buffered).
      auto f = parse_c3d(sink.bytes);
      ASSERT_TRUE(f.ok()) << f.status().message();
      ASSERT_EQ(f->frame_count, fr + 1);
      expect_points(*f, std::vector<C3dPoint>(points.begin(),
                                              points.begin() + static_cast<long>((fr + 1) * n)));
    }
  }
  ASSERT_TRUE(w->finish().ok());
  auto f = parse_c3d(sink.bytes);
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(f->frame_count, 200u);
  expect_points(*f, points);
  EXPECT_FALSE(w->add_frame(std::span(points).subspan(0, n)).ok());  // closed
}

TEST(C3dStreamWriter, BuffersAtMostItsBufferBeforeAppending) {
  C3dLayout l = results_layout();
  C3dBytesSink sink;
  auto w = C3dStreamWriter::open(l, sink);
  ASSERT_TRUE(w.ok());
  const std::vector<C3dPoint> frame(l.labels.size(), C3dPoint{1, 2, 3, true});
  const std::size_t head = sink.bytes.size();
  for (int i = 0; i < 20000; ++i) {
    ASSERT_TRUE(w->add_frame(frame).ok());
    const std::size_t written = head + static_cast<std::size_t>(i + 1) * l.labels.size() * 16;
    ASSERT_LE(written - sink.bytes.size(), C3dStreamWriter::kBufferBytes);
  }
}

TEST(C3dStreamWriter, ARateLearntLaterIsWrittenByTheNextCheckpoint) {
  C3dBytesSink sink;
  auto w = C3dStreamWriter::open(results_layout(), sink);
  ASSERT_TRUE(w.ok());
  w->set_rate_hz(250);
  ASSERT_TRUE(w->finish().ok());
  EXPECT_EQ(parse_c3d(sink.bytes)->rate_hz, 250.0);
}

TEST(C3dStreamWriter, ProcessingLearntLaterFitsTheRoomKeptForItAndNoMore) {
  C3dLayout l = results_layout();
  l.processing.clear();
  l.min_parameter_blocks = 8;
  C3dBytesSink sink;
  auto w = C3dStreamWriter::open(l, sink);
  ASSERT_TRUE(w.ok());
  w->set_processing({{"LShoulderOffset", 40}, {"HeadOffset", 0.3}});
  ASSERT_TRUE(w->checkpoint().ok());
  auto f = parse_c3d(sink.bytes);
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(measurements_from_processing(*f).get(core::Measure::LShoulderOffset), 40.0);
  std::vector<std::pair<std::string, double>> lots;
  for (int i = 0; i < 400; ++i) lots.emplace_back(numbered(i), i);
  w->set_processing(lots);
  EXPECT_FALSE(w->checkpoint().ok());
}

class FailingSink final : public C3dSink {
 public:
  int appends_left = 1;
  core::Status append(std::span<const std::uint8_t>) override {
    return appends_left-- > 0 ? core::Status::Ok() : core::Status::Error("disk full");
  }
  core::Status write_at(std::uint64_t, std::span<const std::uint8_t>) override {
    return core::Status::Ok();
  }
};

TEST(C3dStreamWriter, ASinkErrorIsReportedAndTheWriterRefusesFurtherFrames) {
  C3dLayout l = results_layout();
  FailingSink sink;
  auto w = C3dStreamWriter::open(l, sink);
  ASSERT_TRUE(w.ok());
  const std::vector<C3dPoint> frame(l.labels.size());
  ASSERT_TRUE(w->add_frame(frame).ok());
  const core::Status st = w->checkpoint();
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.message(), "disk full");
  EXPECT_FALSE(w->add_frame(frame).ok());
}

TEST(C3dWrite, FramesOfTheWrongSizeAreRefused) {
  C3dBytesSink sink;
  auto w = C3dStreamWriter::open(results_layout(), sink);
  ASSERT_TRUE(w.ok());
  EXPECT_FALSE(w->add_frame(std::vector<C3dPoint>(3)).ok());
  EXPECT_FALSE(write_c3d(results_layout(), std::vector<C3dPoint>(5)).ok());
}

struct BadLayout {
  const char* name;
  void (*spoil)(C3dLayout&);
  const char* message;
};

class C3dWriteLimits : public ::testing::TestWithParam<BadLayout> {};

TEST_P(C3dWriteLimits, AreClearErrors) {
  C3dLayout l = results_layout();
  GetParam().spoil(l);
  const core::Status st = check_c3d_layout(l);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find(GetParam().message), std::string::npos) << st.message();
  EXPECT_FALSE(encode_c3d_head(l, 0).ok());
}

INSTANTIATE_TEST_SUITE_P(
    Layouts, C3dWriteLimits,
    ::testing::Values(
        BadLayout{"ZeroRate", [](C3dLayout& l) { l.rate_hz = 0; }, "rate"},
        BadLayout{"NanRate", [](C3dLayout& l) { l.rate_hz = std::nan(""); }, "rate"},
        BadLayout{"NegativeFirstFrame", [](C3dLayout& l) { l.first_frame = -1; }, "first frame"},
        BadLayout{"EmptyLabel", [](C3dLayout& l) { l.labels.push_back(""); }, "bad label"},
        BadLayout{"LabelWithASpace", [](C3dLayout& l) { l.labels.push_back("L SJC"); },
                  "bad label"},
        BadLayout{"LongLabel", [](C3dLayout& l) { l.labels.push_back(std::string(65, 'A')); },
                  "bad label"},
        BadLayout{"DuplicateLabel", [](C3dLayout& l) { l.labels.push_back(l.labels[0]); },
                  "duplicate"},
        BadLayout{"GroupNamingAnUnknownLabel",
                  [](C3dLayout& l) { l.groups[0].labels.push_back("Nope"); }, "not a point"},
        BadLayout{"GroupGivenTwice", [](C3dLayout& l) { l.groups.push_back(l.groups[0]); },
                  "twice"},
        BadLayout{"TooManyPoints",
                  [](C3dLayout& l) {
                    l.groups.clear();
                    l.labels.clear();
                    for (int i = 0; i < 65536; ++i) l.labels.push_back(numbered(i));
                  },
                  "limit"}),
    [](const auto& p) { return std::string(p.param.name); });

}  // namespace
}  // namespace pigstream::protocol
