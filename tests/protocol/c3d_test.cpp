#include "pigstream/protocol/c3d.hpp"

#include "c3d_writer.hpp"
#include "refdata.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>

namespace pigstream::protocol {
namespace {

using testing::C3dSpec;
using testing::write_c3d;

std::vector<std::uint8_t> read_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Three points over four frames, values exactly representable in int16 x 0.5.
C3dSpec small_spec() {
  C3dSpec s;
  s.labels = {"LFHD", "C7", "RFIN"};
  s.scale = 0.5f;
  for (int f = 0; f < 4; ++f) {
    std::vector<std::array<float, 4>> row;
    for (int i = 0; i < 3; ++i) {
      row.push_back({100.5f + f + 10 * i, -200.0f - f, 1500.0f + 0.5f * i, 1.0f});
    }
    s.frames.push_back(row);
  }
  return s;
}

core::Result<C3dFile> parse(const std::vector<std::uint8_t>& b) { return parse_c3d(b); }

void expect_small_points(const C3dFile& f) {
  ASSERT_EQ(f.point_count(), 3u);
  ASSERT_EQ(f.frame_count, 4u);
  for (std::size_t fr = 0; fr < 4; ++fr) {
    for (std::size_t i = 0; i < 3; ++i) {
      const std::size_t idx = fr * 3 + i;
      EXPECT_TRUE(f.valid[idx]);
      EXPECT_EQ(f.xyz[idx * 3 + 0],
                100.5 + static_cast<double>(fr) + 10.0 * static_cast<double>(i));
      EXPECT_EQ(f.xyz[idx * 3 + 1], -200.0 - static_cast<double>(fr));
      EXPECT_EQ(f.xyz[idx * 3 + 2], 1500.0 + 0.5 * static_cast<double>(i));
    }
  }
}

TEST(C3dReader, ReadsIntelFloatPointsLabelsAndRate) {
  C3dSpec s = small_spec();
  s.rate = 120.0f;
  s.first_frame = 7;
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->rate_hz, 120.0);
  EXPECT_EQ(f->first_frame, 7);
  EXPECT_EQ(f->labels, (std::vector<std::string>{"LFHD", "C7", "RFIN"}));
  expect_small_points(*f);
  EXPECT_EQ(f->point_index("C7"), 1u);
  EXPECT_EQ(f->point_index("c7"), 1u);
  EXPECT_FALSE(f->point_index("RBAK").has_value());
}

TEST(C3dReader, EveryProcessorAndStorageReadsTheSamePointsAndRate) {
  // 84 Intel, 85 DEC (VAX floats, little-endian integers), 86 MIPS (big endian).
  for (int proc : {84, 85, 86}) {
    for (bool int16 : {false, true}) {
      SCOPED_TRACE("processor " + std::to_string(proc) + (int16 ? " int16" : " float"));
      C3dSpec s = small_spec();
      s.proc = proc;
      s.int16 = int16;
      s.rate = 240.0f;
      auto f = parse(write_c3d(s));
      ASSERT_TRUE(f.ok()) << f.status().message();
      EXPECT_EQ(f->rate_hz, 240.0);
      expect_small_points(*f);
    }
  }
}

TEST(C3dReader, Int16ValueIsStoredIntegerTimesFloat32Scale) {
  C3dSpec s = small_spec();
  s.int16 = true;
  s.scale = 0.1f;  // not exact in binary: the value must be int16 * double(float(0.1))
  s.frames[0][0] = {123.4f, 0.1f, -0.3f, 0.0f};
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->xyz[0], 1234.0 * static_cast<double>(0.1f));
  EXPECT_EQ(f->xyz[1], 1.0 * static_cast<double>(0.1f));
  EXPECT_EQ(f->xyz[2], -3.0 * static_cast<double>(0.1f));
}

TEST(C3dReader, NegativeResidualAllZeroAndNonFinitePointsAreInvalid) {
  C3dSpec s = small_spec();
  s.frames[0][0][3] = -1.0f;                                   // negative residual
  s.frames[1][1] = {0.0f, 0.0f, 0.0f, 0.0f};                   // all zero
  s.frames[2][2][1] = std::numeric_limits<float>::infinity();  // non-finite
  s.frames[3][0][0] = 0.0f;                                    // one zero coordinate: valid
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_FALSE(f->valid[0 * 3 + 0]);
  EXPECT_FALSE(f->valid[1 * 3 + 1]);
  EXPECT_FALSE(f->valid[2 * 3 + 2]);
  EXPECT_TRUE(f->valid[3 * 3 + 0]);
  EXPECT_TRUE(std::isnan(f->xyz[0]));
  const auto frames = marker_frames(*f);
  ASSERT_EQ(frames.size(), 4u);
  EXPECT_FALSE(frames[0].has(core::Marker::LFHD));
  EXPECT_TRUE(frames[0].has(core::Marker::C7));
  EXPECT_FALSE(frames[1].has(core::Marker::C7));
  EXPECT_FALSE(frames[2].has(core::Marker::RFIN));
  EXPECT_TRUE(frames[3].has(core::Marker::LFHD));
}

TEST(C3dReader, SubjectPrefixIsStrippedFromNamesAndListed) {
  C3dSpec s = small_spec();
  s.labels = {"Bob:LFHD", "Bob:C7", "Ann:RFIN"};
  s.subject_names = {"Ignored"};
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->labels[0], "Bob:LFHD");
  EXPECT_EQ(f->names, (std::vector<std::string>{"LFHD", "C7", "RFIN"}));
  EXPECT_EQ(f->subjects, (std::vector<std::string>{"Ann", "Bob"}));
  const auto frames = marker_frames(*f);
  EXPECT_TRUE(frames[0].has(core::Marker::LFHD));
  EXPECT_TRUE(frames[0].has(core::Marker::RFIN));
}

TEST(C3dReader, SubjectsComeFromSubjectsNamesWithoutPrefixes) {
  C3dSpec s = small_spec();
  s.subject_names = {"Jisub"};
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->subjects, (std::vector<std::string>{"Jisub"}));
}

TEST(C3dReader, LabelsContinueInLabels2AndLabels3) {
  C3dSpec s = small_spec();
  s.labels_per_param = 1;
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->labels, (std::vector<std::string>{"LFHD", "C7", "RFIN"}));
  EXPECT_NE(f->parameter("POINT", "LABELS3"), nullptr);
}

TEST(C3dReader, TrialActualFieldsOverrideHeaderFrameRange) {
  C3dSpec s = small_spec();
  s.first_frame = 1;
  s.actual_fields = std::pair{70001, 70004};  // beyond the header's 16-bit range
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->first_frame, 70001);
  EXPECT_EQ(f->frame_count, 4u);
  const auto frames = marker_frames(*f);
  EXPECT_EQ(frames.front().frame, 70001);
  EXPECT_EQ(frames.back().frame, 70004);
}

TEST(C3dReader, LongFramesGivesTheCountBeyondTheHeaders16Bits) {
  C3dSpec s;
  s.labels = {"C7"};
  s.long_frames = true;
  s.frames.assign(70000, {{1.0f, 2.0f, 3.0f, 0.0f}});
  s.frames.back()[0] = {4.0f, 5.0f, 6.0f, 0.0f};
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->frame_count, 70000u);
  const auto frames = marker_frames(*f);
  EXPECT_EQ(frames.back().frame, 70000);
  EXPECT_EQ(frames.back().at(core::Marker::C7), core::Vec3(4, 5, 6));
}

TEST(C3dReader, LabelMapSubjectPicksOneSubjectsMarkers) {
  C3dSpec s = small_spec();
  s.labels = {"Ann:C7", "Bob:C7", "RFIN"};
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  LabelMap bob;
  bob.subject = "Bob";
  const auto frames = marker_frames(*f, bob);
  EXPECT_EQ(frames[0].at(core::Marker::C7).x(), 110.5);             // the second point
  EXPECT_TRUE(frames[0].has(core::Marker::RFIN));                   // unprefixed: anyone's
  EXPECT_EQ(marker_frames(*f)[0].at(core::Marker::C7).x(), 100.5);  // default: first point
}

TEST(C3dReader, AnalogWordsBetweenFramesAreSkipped) {
  for (bool int16 : {false, true}) {
    C3dSpec s = small_spec();
    s.int16 = int16;
    s.analog_words = 13;
    auto f = parse(write_c3d(s));
    ASSERT_TRUE(f.ok()) << f.status().message();
    expect_small_points(*f);
  }
}

TEST(C3dReader, MarkerFramesCarryC3dFrameNumbersAndTimeIsFrameOverRate) {
  C3dSpec s = small_spec();
  s.first_frame = 695;
  s.rate = 120.0f;
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  const auto frames = marker_frames(*f);
  ASSERT_EQ(frames.size(), 4u);
  EXPECT_EQ(frames[0].frame, 695);
  EXPECT_EQ(frames[3].frame, 698);
  ASSERT_TRUE(frames[3].time.has_value());
  EXPECT_EQ(*frames[3].time, 698.0 / 120.0);
  ASSERT_TRUE(frames[0].time.has_value());
  EXPECT_NEAR(*frames[0].time, 5.7917, 5e-5);  // interfaces: frame 695 at 120 Hz
  EXPECT_EQ(frames[2].at(core::Marker::C7), core::Vec3(112.5, -202.0, 1500.5));
  EXPECT_FALSE(frames[0].has(core::Marker::RBAK));
}

TEST(C3dReader, LabelMapExtraMapsOtherLabelsToMarkers) {
  C3dSpec s = small_spec();
  s.labels = {"HeadFrontLeft", "C7", "RFIN"};
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_FALSE(marker_frames(*f)[0].has(core::Marker::LFHD));
  LabelMap map;
  map.extra["HeadFrontLeft"] = "LFHD";
  const auto frames = marker_frames(*f, map);
  EXPECT_TRUE(frames[0].has(core::Marker::LFHD));
  EXPECT_EQ(frames[0].at(core::Marker::LFHD).x(), 100.5);
}

TEST(C3dReader, MeasurementsComeFromProcessingInEitherSpelling) {
  C3dSpec s = small_spec();
  s.processing = {{"LShoulderOffset", 50.0f}, {"RightShoulderOffset", 51.0f},
                  {"LElbowWidth", 96.0f},     {"LeftWristWidth", 0.0f},
                  {"HeadOffset", 0.25f},      {"MarkerDiameter", 16.0f}};
  auto f = parse(write_c3d(s));
  ASSERT_TRUE(f.ok()) << f.status().message();
  std::optional<double> head;
  const auto m = measurements_from_processing(*f, &head);
  EXPECT_EQ(m.get(core::Measure::LShoulderOffset), 50.0);
  EXPECT_EQ(m.get(core::Measure::RShoulderOffset), 51.0);
  EXPECT_EQ(m.get(core::Measure::LElbowWidth), 96.0);
  EXPECT_FALSE(m.has(core::Measure::RElbowWidth));    // not in PROCESSING: absent
  EXPECT_EQ(m.get(core::Measure::LWristWidth), 0.0);  // a zero is a value
  EXPECT_EQ(m.marker_diameter(), 16.0);
  ASSERT_TRUE(head.has_value());
  EXPECT_EQ(*head, 0.25);
}

TEST(C3dReader, NoProcessingGroupLeavesMeasurementsAbsent) {
  auto f = parse(write_c3d(small_spec()));
  ASSERT_TRUE(f.ok());
  std::optional<double> head = 1.0;
  const auto m = measurements_from_processing(*f, &head);
  EXPECT_EQ(m.first_missing(), core::Measure::LShoulderOffset);
  EXPECT_FALSE(head.has_value());
}

// ---------------------------------------------------------------- rejections

// Offsets into write_c3d(small_spec()): header block, then the parameter section whose
// first record is the POINT group (2 + 5 + 2 + 1 bytes), then POINT:USED.
constexpr std::size_t kParams = 512;
constexpr std::size_t kUsedType = kParams + 4 + 10 + 2 + 4 + 2;

struct Corruption {
  const char* what;
  void (*apply)(std::vector<std::uint8_t>&);
  const char* fragment;  // expected in the error message
};

const Corruption kCorruptions[] = {
    {"too short", [](auto& b) { b.resize(700); }, "too short"},
    {"empty", [](auto& b) { b.clear(); }, "too short"},
    {"zeroed key", [](auto& b) { b[1] = b[kParams + 1] = 0; }, "no 0x50 key"},
    {"parameter block 1", [](auto& b) { b[0] = 1; }, "bad parameter block"},
    {"parameter block past the end", [](auto& b) { b[0] = 250; }, "beyond end of file"},
    {"processor 87", [](auto& b) { b[kParams + 3] = 87; }, "unsupported processor type 87"},
    {"parameter section larger than file", [](auto& b) { b[kParams + 2] = 200; },
     "runs past the end of the file"},
    {"data start block 1", [](auto& b) { b[16] = 1, b[17] = 0; }, "bad data start block 1"},
    {"parameter type 3", [](auto& b) { b[kUsedType] = 3; }, "bad type 3"},
    // POINT:USED claims 255 x 255 int16 values.
    {"parameter past its section",
     [](auto& b) { b[kUsedType + 1] = 2, b[kUsedType + 2] = 255, b[kUsedType + 3] = 255; },
     "past the parameter section"},
    // Two whole frames (3 points x 16 bytes) and a bit, of the four in the header.
    {"truncated data",
     [](auto& b) {
       if (b.size() > 512) b.resize(b.size() - 512 + 2 * 3 * 16 + 5);  // last block is data
     },
     "it holds 2 frames, the header says 4"},
};

TEST(C3dReader, RejectsCorruptFilesWithAClearMessage) {
  ASSERT_EQ(write_c3d(small_spec())[kUsedType - 6], 'U');  // the offsets above hold
  for (const Corruption& c : kCorruptions) {
    SCOPED_TRACE(c.what);
    auto b = write_c3d(small_spec());
    c.apply(b);
    auto f = parse_c3d(b);
    ASSERT_FALSE(f.ok());
    EXPECT_NE(f.status().message().find(c.fragment), std::string::npos) << f.status().message();
  }
}

TEST(C3dReader, RandomMutationsNeverCrashAndFailCleanly) {
  std::mt19937 rng(12345);
  const std::vector<C3dSpec> specs = [] {
    std::vector<C3dSpec> v(4, small_spec());
    v[1].int16 = true;
    v[2].proc = 85;
    v[3].proc = 86;
    v[3].analog_words = 3;
    return v;
  }();
  int parsed = 0, rejected = 0;
  for (int iter = 0; iter < 4000; ++iter) {
    auto b = write_c3d(specs[static_cast<std::size_t>(iter) % specs.size()]);
    const int kind = static_cast<int>(rng() % 4);
    if (kind == 0) {
      b.resize(rng() % (b.size() + 1));
    } else {
      const int flips = 1 + static_cast<int>(rng() % 8);
      for (int k = 0; k < flips; ++k) {
        // Mostly the header and parameter blocks, where the structure is.
        const std::size_t limit = (kind == 1) ? std::min<std::size_t>(b.size(), 1024) : b.size();
        b[rng() % limit] = static_cast<std::uint8_t>(rng());
      }
    }
    auto f = parse_c3d(b);
    if (f.ok()) {
      ++parsed;
      EXPECT_EQ(f->xyz.size(), f->frame_count * f->point_count() * 3);
      EXPECT_EQ(f->valid.size(), f->frame_count * f->point_count());
      EXPECT_EQ(marker_frames(*f).size(), f->frame_count);
    } else {
      ++rejected;
      EXPECT_FALSE(f.status().message().empty());
    }
  }
  EXPECT_GT(parsed, 0);
  EXPECT_GT(rejected, 0);
}

// ---------------------------------------------------------------- Nexus files

struct RefExpect {
  const char* file;
  std::int64_t first;
  std::size_t frames;
  double rate;
  std::size_t points;
  std::size_t valid_points;  // counted by pigcheck.py's reader on the same file
  const char* subject;
  double sum_abs, sum_z;  // pigcheck.py: nansum(|xyz|), nansum(z) over every point
};

class C3dRefdata : public ::testing::TestWithParam<RefExpect> {};

TEST_P(C3dRefdata, FrameRangeRateLabelsAndValidityMatchPigcheck) {
  const RefExpect e = GetParam();
  PIGSTREAM_REQUIRE_REFDATA(path, e.file);
  const auto bytes = read_bytes(path);
  auto f = parse_c3d(bytes);
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->first_frame, e.first);
  EXPECT_EQ(f->frame_count, e.frames);
  EXPECT_EQ(f->rate_hz, e.rate);
  EXPECT_EQ(f->point_count(), e.points);
  std::size_t valid = 0;
  for (auto v : f->valid) valid += v;
  EXPECT_EQ(valid, e.valid_points);
  double sum_abs = 0, sum_z = 0;
  for (std::size_t i = 0; i < f->valid.size(); ++i) {
    if (!f->valid[i]) continue;
    for (int k = 0; k < 3; ++k) sum_abs += std::fabs(f->xyz[i * 3 + k]);
    sum_z += f->xyz[i * 3 + 2];
  }
  EXPECT_NEAR(sum_abs, e.sum_abs, 1e-9 * e.sum_abs);  // summation order differs
  EXPECT_NEAR(sum_z, e.sum_z, 1e-9 * std::fabs(e.sum_z));
  EXPECT_EQ(f->subjects, (std::vector<std::string>{e.subject}));
  const auto frames = marker_frames(*f);
  ASSERT_EQ(frames.size(), e.frames);
  EXPECT_EQ(frames.front().frame, e.first);
  EXPECT_EQ(frames.back().frame, e.first + static_cast<std::int64_t>(e.frames) - 1);
  for (auto m : {core::Marker::LFHD, core::Marker::C7, core::Marker::RFIN}) {
    EXPECT_TRUE(frames.front().has(m)) << core::name(m);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Nexus, C3dRefdata,
    ::testing::Values(RefExpect{"cadop-pyCGM/Test_Files/Movement_trial.c3d", 695, 323, 120.0, 239,
                                74462, "Test", 89026061.63878994, 49516917.895641424},
                      RefExpect{"cadop-pyCGM/Test_Files/Static_trial.c3d", 1, 498, 120.0, 179,
                                88649, "Test", 122082249.96108896, 45446427.51589775},
                      RefExpect{"cadop-pyCGM/Sample_2/RoboStatic.c3d", 1, 560, 240.0, 137, 76720,
                                "Jisub", 82800334.3818375, 57543770.42448902},
                      RefExpect{"cadop-pyCGM/ROM/Sample_Static.c3d", 1, 275, 100.0, 141, 38775,
                                "New_Col", 48863408.00509311, 28350191.043806672},
                      RefExpect{"cadop-pyCGM/59993_Frame/59993_Frame_Static.c3d", 1, 371, 100.0,
                                189, 69735, "Jong", 51645191.7953265, 34527936.72828861}));

TEST(C3dReaderNexus, MovementTrialFirstLfhdIsTheStoredFloat) {
  PIGSTREAM_REQUIRE_REFDATA(path, "cadop-pyCGM/Test_Files/Movement_trial.c3d");
  auto f = parse_c3d(read_bytes(path));
  ASSERT_TRUE(f.ok()) << f.status().message();
  const auto frames = marker_frames(*f);
  // pigcheck.py: [902.2787475585938, 188.78268432617188, 2279.947265625]
  EXPECT_EQ(frames[0].at(core::Marker::LFHD),
            core::Vec3(902.2787475585938, 188.78268432617188, 2279.947265625));
}

TEST(C3dReaderNexus, TestFilesProcessingHoldsTheSubjectMeasurements) {
  for (const char* file :
       {"cadop-pyCGM/Test_Files/Static_trial.c3d", "cadop-pyCGM/Test_Files/Movement_trial.c3d"}) {
    PIGSTREAM_REQUIRE_REFDATA(path, file);
    auto f = parse_c3d(read_bytes(path));
    ASSERT_TRUE(f.ok()) << f.status().message();
    std::optional<double> head;
    const auto m = measurements_from_processing(*f, &head);
    using M = core::Measure;
    EXPECT_EQ(m.get(M::LShoulderOffset), 50.0);
    EXPECT_EQ(m.get(M::RShoulderOffset), 50.0);
    EXPECT_EQ(m.get(M::LElbowWidth), 96.0);
    EXPECT_EQ(m.get(M::RElbowWidth), 92.0);
    EXPECT_EQ(m.get(M::LWristWidth), 61.0);
    EXPECT_EQ(m.get(M::RWristWidth), 65.0);
    EXPECT_EQ(m.get(M::LHandThickness), 30.0);
    EXPECT_EQ(m.get(M::RHandThickness), 30.0);
    EXPECT_EQ(m.marker_diameter(), 14.0);
    EXPECT_FALSE(m.first_missing().has_value());
  }
}

TEST(C3dReaderNexus, Sample2ProcessingHasTheHeadOffset) {
  PIGSTREAM_REQUIRE_REFDATA(path, "cadop-pyCGM/Sample_2/RoboStatic.c3d");
  auto f = parse_c3d(read_bytes(path));
  ASSERT_TRUE(f.ok()) << f.status().message();
  std::optional<double> head;
  const auto m = measurements_from_processing(*f, &head);
  ASSERT_TRUE(head.has_value());
  EXPECT_NEAR(*head, 0.2906, 5e-5);
  EXPECT_EQ(m.get(core::Measure::LShoulderOffset), 40.0);
  EXPECT_EQ(m.get(core::Measure::RHandThickness), 17.0);
}

TEST(C3dReaderNexus, TruncatedNexusFileIsRejected) {
  PIGSTREAM_REQUIRE_REFDATA(path, "cadop-pyCGM/Test_Files/Static_trial.c3d");
  auto bytes = read_bytes(path);
  bytes.resize(bytes.size() / 2);
  auto f = parse_c3d(bytes);
  ASSERT_FALSE(f.ok());
  EXPECT_NE(f.status().message().find("the header says 498"), std::string::npos)
      << f.status().message();
}

}  // namespace
}  // namespace pigstream::protocol
