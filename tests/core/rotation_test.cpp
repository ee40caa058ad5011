// Property tests of the Cardan decompositions used by the angles (cardan_xyz, cardan_yxz,
// cardan_zxy): angles -> matrix -> angles and matrix -> angles -> matrix round trips.
#include "pigstream/core/rotation.hpp"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>

namespace pigstream::core {
namespace {

struct Sequence {
  const char* name;
  Vec3 (*angles)(const Mat3&);
  Mat3 (*matrix)(const Vec3&);
};
const Sequence kSequences[] = {
    {"cardan_xyz", cardan_xyz, rotation_cardan_xyz},
    {"cardan_yxz", cardan_yxz, rotation_cardan_yxz},
    {"cardan_zxy", cardan_zxy, rotation_cardan_zxy},
};

TEST(Rotation, AnglesRoundTripThroughMatrixForEverySequence) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> outer(-kPi + 1e-6, kPi - 1e-6);
  std::uniform_real_distribution<double> middle(-kPi / 2 + 1e-3, kPi / 2 - 1e-3);
  for (const auto& s : kSequences) {
    for (int i = 0; i < 20000; ++i) {
      const Vec3 a(outer(rng), middle(rng), outer(rng));
      const Vec3 back = s.angles(s.matrix(a));
      ASSERT_NEAR(back.x(), a.x(), 1e-9) << s.name << " alpha " << a.transpose();
      ASSERT_NEAR(back.y(), a.y(), 1e-9) << s.name << " beta " << a.transpose();
      ASSERT_NEAR(back.z(), a.z(), 1e-9) << s.name << " gamma " << a.transpose();
    }
  }
}

TEST(Rotation, MatrixRoundTripsThroughAnglesIncludingGimbalLock) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g;
  for (const auto& s : kSequences) {
    for (int i = 0; i < 20000; ++i) {
      Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
      q.normalize();
      const Mat3 R = q.toRotationMatrix();
      ASSERT_LT((s.matrix(s.angles(R)) - R).cwiseAbs().maxCoeff(), 1e-9) << s.name;
    }
    // beta exactly +-90 deg: alpha and gamma are not unique, the matrix still is.
    for (double beta : {kPi / 2, -kPi / 2}) {
      const Mat3 R = s.matrix(Vec3(0.3, beta, -1.1));
      ASSERT_LT((s.matrix(s.angles(R)) - R).cwiseAbs().maxCoeff(), 1e-9) << s.name;
    }
  }
}

TEST(Rotation, BetaStaysOnTheArcsineBranch) {
  // Rx(170 deg) Ry(10 deg) Rz(-170 deg) equals Rx(-10) Ry(170) Rz(10); the decomposition
  // must give the branch with beta in [-90, 90].
  const Vec3 a(170 / kDegPerRad, 10 / kDegPerRad, -170 / kDegPerRad);
  const Vec3 back = cardan_xyz(rotation_cardan_xyz(a));
  EXPECT_NEAR(back.y(), a.y(), 1e-12);
  EXPECT_NEAR(back.x(), a.x(), 1e-12);
}

TEST(Rotation, ElementaryRotationsTurnAxesCounterClockwise) {
  const double q = kPi / 2;
  EXPECT_LT((rotation_x(q) * Vec3::UnitY() - Vec3::UnitZ()).norm(), 1e-15);
  EXPECT_LT((rotation_y(q) * Vec3::UnitZ() - Vec3::UnitX()).norm(), 1e-15);
  EXPECT_LT((rotation_z(q) * Vec3::UnitX() - Vec3::UnitY()).norm(), 1e-15);
}

TEST(Rotation, FastAtan2AgreesWithLibmInEveryQuadrant) {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-1, 1);
  std::uniform_real_distribution<double> e(-30, 30);
  double worst = 0;
  for (int i = 0; i < 2000000; ++i) {
    const double y = u(rng) * std::pow(10.0, e(rng) / 10), x = u(rng) * std::pow(10.0, e(rng) / 10);
    worst = std::max(worst, std::abs(fast_atan2(y, x) - std::atan2(y, x)));
  }
  EXPECT_LT(worst, 5e-16);
  for (double y : {0.0, -0.0, 1.0, -1.0}) {
    for (double x : {0.0, -0.0, 1.0, -1.0}) {
      EXPECT_EQ(fast_atan2(y, x), std::atan2(y, x)) << y << " " << x;
      EXPECT_EQ(std::signbit(fast_atan2(y, x)), std::signbit(std::atan2(y, x))) << y << " " << x;
    }
  }
  EXPECT_TRUE(std::isnan(fast_atan2(std::nan(""), 1.0)));
}

// The model solves a frame's arctangents in one packed batch: every lane must be
// fast_atan2's value bit for bit (same sign of zero, NaN for NaN), so that the outputs do
// not depend on the batching.
TEST(Rotation, FastAtan2BatchIsFastAtan2BitForBit) {
  const auto same = [](double a, double b) {
    return std::memcmp(&a, &b, sizeof a) == 0 || (std::isnan(a) && std::isnan(b));
  };
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  std::uniform_real_distribution<double> e(-30, 30);
  constexpr std::size_t kBatch = 10;
  double y[kBatch], x[kBatch], out[kBatch];
  long mismatches = 0;
  for (int round = 0; round < 200000; ++round) {
    for (std::size_t i = 0; i < kBatch; ++i) {
      y[i] = u(rng) * std::pow(10.0, e(rng) / 10);
      x[i] = u(rng) * std::pow(10.0, e(rng) / 10);
    }
    // Now and then a zero pair among the others (the batch then redoes every lane).
    if (round % 97 == 0) y[round % kBatch] = x[round % kBatch] = round % 2 ? 0.0 : -0.0;
    // And a NaN beside a zero x (the other input whose reduction divides by zero).
    if (round % 89 == 0) {
      y[(round + 3) % kBatch] = std::nan("");
      x[(round + 3) % kBatch] = round % 2 ? 0.0 : -0.0;
    }
    fast_atan2_batch(y, x, out);
    for (std::size_t i = 0; i < kBatch; ++i) mismatches += !same(out[i], fast_atan2(y[i], x[i]));
  }
  EXPECT_EQ(mismatches, 0);
  // Every pairing of the edge cases: signed zeros, both reductions' boundaries (|y| = |x|,
  // |y| = 0.66 |x|), axes, infinities, NaN, subnormals.
  const double inf = std::numeric_limits<double>::infinity(), nan = std::nan("");
  const double special[] = {0.0,    -0.0,    1.0,   -1.0,   0.66, -0.66, 0.6600000000000001,
                            1e-310, -1e-310, 1e300, -1e300, inf,  -inf,  nan};
  for (double a : special) {
    for (double b : special) {
      double py[2] = {a, b}, px[2] = {b, a}, po[2];
      fast_atan2_batch(py, px, po);
      EXPECT_TRUE(same(po[0], fast_atan2(a, b))) << a << " " << b;
      EXPECT_TRUE(same(po[1], fast_atan2(b, a))) << b << " " << a;
    }
  }
}

TEST(Rotation, WrapDegMapsIntoHalfOpenInterval) {
  EXPECT_EQ(wrap_deg(180.0), 180.0);
  EXPECT_EQ(wrap_deg(-180.0), 180.0);
  EXPECT_DOUBLE_EQ(wrap_deg(190.0), -170.0);
  EXPECT_DOUBLE_EQ(wrap_deg(-190.0), 170.0);
  EXPECT_DOUBLE_EQ(wrap_deg(540.0), 180.0);
  EXPECT_DOUBLE_EQ(wrap_deg(-725.0), -5.0);
  EXPECT_EQ(wrap_deg(12.5), 12.5);
}

}  // namespace
}  // namespace pigstream::core
