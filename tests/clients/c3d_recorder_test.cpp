// C3dRecorder (clients/c3d_recorder.hpp) without a server: markers and kinematics paired by
// frame whatever their order, missing frames filled invalid, late messages dropped, a new
// take appended, other subjects ignored, the rate learnt, PROCESSING from the calibration.
#include "pigstream/clients/c3d_recorder.hpp"

#include "pigstream/protocol/c3d.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>

namespace pigstream::clients {
namespace {

namespace fs = std::filesystem;

class C3dRecorderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = fs::temp_directory_path() /
            ("pigstream-c3d-recorder-" + std::to_string(::getpid()) + "-" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".c3d");
  }
  void TearDown() override { fs::remove(path_); }

  std::unique_ptr<C3dRecorder> make(std::string subject = "S01",
                                    std::optional<double> rate = 100.0) {
    auto r = C3dRecorder::create({path_.string(), std::move(subject), rate, "test"});
    EXPECT_TRUE(r.ok()) << r.status().message();
    return r.ok() ? std::move(*r) : nullptr;
  }
  protocol::C3dFile read() const {
    std::ifstream in(path_, std::ios::binary);
    const std::vector<std::uint8_t> b((std::istreambuf_iterator<char>(in)),
                                      std::istreambuf_iterator<char>());
    auto f = protocol::parse_c3d(b);
    EXPECT_TRUE(f.ok()) << f.status().message();
    return f.ok() ? std::move(*f) : protocol::C3dFile{};
  }
  static protocol::MarkerMessage markers(std::int64_t frame, std::string subject = "S01") {
    protocol::MarkerMessage m;
    m.subject = std::move(subject);
    m.frame.frame = frame;
    m.frame.time = static_cast<double>(frame - 1) / 250.0;
    m.frame.set(core::Marker::LFHD, core::Vec3(static_cast<double>(frame), 2, 3));
    return m;
  }
  static protocol::KinematicsMessage kinematics(std::int64_t frame, std::string subject = "S01") {
    protocol::KinematicsMessage k;
    k.subject = std::move(subject);
    k.kinematics.frame = frame;
    k.kinematics.time = static_cast<double>(frame - 1) / 250.0;
    k.kinematics.joints[0] = core::Vec3(static_cast<double>(frame), 0, 1);
    k.kinematics.joint_valid.set(0);
    return k;
  }
  // Point `label` of C3D frame `i`: its x, or nullopt when invalid.
  static std::optional<double> x_of(const protocol::C3dFile& f, std::size_t i,
                                    std::string_view label) {
    const auto p = f.point_index(label);
    if (!p || !f.valid[i * f.point_count() + *p]) return std::nullopt;
    return f.xyz[(i * f.point_count() + *p) * 3];
  }

  fs::path path_;
};

TEST_F(C3dRecorderTest, PairsMarkersAndKinematicsOfAFrameWhateverTheirOrder) {
  auto r = make();
  ASSERT_TRUE(r->markers(markers(10)).ok());
  ASSERT_TRUE(r->kinematics(kinematics(10)).ok());
  ASSERT_TRUE(r->kinematics(kinematics(11)).ok());  // kinematics first this time
  ASSERT_TRUE(r->markers(markers(11)).ok());
  ASSERT_TRUE(r->finish().ok());
  const auto f = read();
  ASSERT_EQ(f.frame_count, 2u);
  EXPECT_EQ(f.first_frame, 10);
  EXPECT_EQ(f.rate_hz, 100.0);
  EXPECT_EQ(f.labels.front(), "S01:LFHD");
  EXPECT_EQ(x_of(f, 1, "LFHD"), 11.0);
  EXPECT_EQ(x_of(f, 1, "LSJC"), 11.0);
  EXPECT_FALSE(x_of(f, 1, "C7"));  // occluded
  EXPECT_EQ(r->counters().frames, 2u);
}

TEST_F(C3dRecorderTest, FramesTheStreamNeverSentAreInvalidFrames) {
  auto r = make();
  for (std::int64_t fr : {1, 2, 5}) {
    ASSERT_TRUE(r->markers(markers(fr)).ok());
    ASSERT_TRUE(r->kinematics(kinematics(fr)).ok());
  }
  ASSERT_TRUE(r->finish().ok());
  const auto f = read();
  ASSERT_EQ(f.frame_count, 5u);
  EXPECT_FALSE(x_of(f, 2, "LFHD") || x_of(f, 3, "LSJC"));
  EXPECT_EQ(x_of(f, 4, "LFHD"), 5.0);
  EXPECT_EQ(r->counters().filled, 2u);
}

TEST_F(C3dRecorderTest, AHalfFrameWaitsAtMostThePairWindowThenIsWrittenAsItIs) {
  auto r = make();
  ASSERT_TRUE(r->markers(markers(1)).ok());  // its kinematics never come
  for (std::int64_t fr = 2; fr <= C3dRecorder::kPairWindow; ++fr) {
    ASSERT_TRUE(r->markers(markers(fr)).ok());
    ASSERT_TRUE(r->kinematics(kinematics(fr)).ok());
  }
  EXPECT_EQ(r->counters().frames, 0u);  // frame 1 still waits, and the later ones behind it
  ASSERT_TRUE(r->markers(markers(C3dRecorder::kPairWindow + 1)).ok());
  EXPECT_EQ(r->counters().frames, static_cast<std::uint64_t>(C3dRecorder::kPairWindow));
  ASSERT_TRUE(r->finish().ok());
  const auto f = read();
  EXPECT_EQ(x_of(f, 0, "LFHD"), 1.0);
  EXPECT_FALSE(x_of(f, 0, "LSJC"));
}

TEST_F(C3dRecorderTest, LateMessagesAreDroppedAndANewTakeIsAppended) {
  auto r = make();
  for (std::int64_t fr = 100; fr < 200; ++fr) {
    ASSERT_TRUE(r->markers(markers(fr)).ok());
    ASSERT_TRUE(r->kinematics(kinematics(fr)).ok());
  }
  ASSERT_TRUE(r->kinematics(kinematics(190)).ok());  // late: dropped
  EXPECT_EQ(r->counters().late, 1u);
  for (std::int64_t fr = 1; fr <= 10; ++fr) {  // the source starts again
    ASSERT_TRUE(r->markers(markers(fr)).ok());
    ASSERT_TRUE(r->kinematics(kinematics(fr)).ok());
  }
  ASSERT_TRUE(r->finish().ok());
  const auto f = read();
  ASSERT_EQ(f.frame_count, 110u);
  EXPECT_EQ(x_of(f, 99, "LFHD"), 199.0);
  EXPECT_EQ(x_of(f, 100, "LFHD"), 1.0);
  EXPECT_EQ(r->counters().sequences, 2u);
}

TEST_F(C3dRecorderTest, OtherSubjectsAreIgnoredAndTheFirstSubjectIsAdopted) {
  auto r = make("");
  ASSERT_TRUE(r->markers(markers(1, "A")).ok());
  ASSERT_TRUE(r->kinematics(kinematics(1, "B")).ok());
  ASSERT_TRUE(r->kinematics(kinematics(1, "A")).ok());
  ASSERT_TRUE(r->finish().ok());
  EXPECT_EQ(r->subject(), "A");
  EXPECT_EQ(r->counters().other_subject, 1u);
  const auto f = read();
  EXPECT_EQ(f.subjects, std::vector<std::string>{"A"});
  EXPECT_EQ(f.labels.front(), "A:LFHD");
  EXPECT_EQ(x_of(f, 0, "LSJC"), 1.0);
}

TEST_F(C3dRecorderTest, TheRateIsLearntFromFrameNumbersAndTimes) {
  auto r = make("S01", std::nullopt);
  for (std::int64_t fr = 1; fr <= 50; ++fr) {
    ASSERT_TRUE(r->markers(markers(fr)).ok());
    ASSERT_TRUE(r->kinematics(kinematics(fr)).ok());
  }
  ASSERT_TRUE(r->finish().ok());
  EXPECT_EQ(read().rate_hz, 250.0);
}

TEST_F(C3dRecorderTest, TheCalibrationGoesToProcessingEvenWhenItComesLate) {
  auto r = make();
  ASSERT_TRUE(r->markers(markers(1)).ok());
  ASSERT_TRUE(r->kinematics(kinematics(1)).ok());
  ASSERT_TRUE(r->checkpoint().ok());
  core::Measurements m;
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) m.set(static_cast<core::Measure>(i), 40);
  r->calibration("S01", m, 0.29, true);
  r->calibration("Other", core::Measurements{}, 1.0, false);  // not ours
  ASSERT_TRUE(r->finish().ok());
  const auto f = read();
  std::optional<double> head;
  const auto back = protocol::measurements_from_processing(f, &head);
  EXPECT_EQ(back.get(core::Measure::RHandThickness), 40.0);
  EXPECT_EQ(back.get(core::Measure::MarkerDiameter), 40.0);
  ASSERT_TRUE(head);
  EXPECT_NEAR(*head, 0.29, 1e-7);
}

TEST_F(C3dRecorderTest, ARecordingOfNothingIsAValidEmptyFile) {
  auto r = make();
  ASSERT_TRUE(r->finish().ok());
  EXPECT_EQ(read().frame_count, 0u);
  EXPECT_TRUE(r->finish().ok());  // idempotent
}

TEST_F(C3dRecorderTest, CheckpointsLeaveAFileOfTheFramesWrittenSoFar) {
  auto r = make();
  for (std::int64_t fr = 1; fr <= 20; ++fr) {
    ASSERT_TRUE(r->markers(markers(fr)).ok());
    ASSERT_TRUE(r->kinematics(kinematics(fr)).ok());
  }
  ASSERT_TRUE(r->checkpoint().ok());
  EXPECT_EQ(read().frame_count, 20u);         // without finish(): what a killed recorder leaves
  ASSERT_TRUE(r->markers(markers(21)).ok());  // half a frame: flush writes it
  ASSERT_TRUE(r->flush().ok());
  EXPECT_EQ(read().frame_count, 21u);
}

TEST(C3dRecorder, AnUnwritablePathFailsAtCreate) {
  auto r = C3dRecorder::create({"/nonexistent/dir/x.c3d", "S", std::nullopt, ""});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("/nonexistent/dir/x.c3d"), std::string::npos);
}

}  // namespace
}  // namespace pigstream::clients
