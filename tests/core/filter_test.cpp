// The causal smoothing filter (core/filter.hpp): a step and a sine through it, its delay
// measured against the documented 0.2049 / cutoff_hz, no overshoot, restart on gaps.
#include "pigstream/core/filter.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

namespace pigstream::core {
namespace {

struct DelayCase {
  double rate_hz, cutoff_hz;
};
std::string case_name(const ::testing::TestParamInfo<DelayCase>& i) {
  return std::to_string(static_cast<int>(i.param.rate_hz)) + "Hz_cutoff" +
         std::to_string(static_cast<int>(i.param.cutoff_hz)) + "Hz";
}

class FilterDelay : public ::testing::TestWithParam<DelayCase> {};

// A unit step: the output rises monotonically to 1 without overshoot, and the time at
// which it crosses one half (the step's delay) is near the low-frequency group delay.
TEST_P(FilterDelay, StepRisesWithoutOvershootAndHalfwayNearTheDelay) {
  const auto [rate, fc] = GetParam();
  CriticallyDamped f;
  const double dt = 1 / rate;
  f.step(Vec3::Zero(), dt, fc);
  double prev = 0, half_at = -1, max = 0;
  for (int i = 1; i <= static_cast<int>(rate); ++i) {
    const double y = f.step(Vec3::Ones(), dt, fc).x();
    EXPECT_GE(y, prev - 1e-15) << "monotonic";
    prev = y;
    max = std::max(max, y);
    if (half_at < 0 && y >= 0.5) half_at = i * dt;
  }
  EXPECT_LE(max, 1.0 + 1e-12) << "no overshoot";
  EXPECT_GT(prev, 0.999) << "settles within a second";
  const double delay = critically_damped_delay_s(fc, rate) + dt;  // continuous group delay
  std::printf("step %g Hz, cutoff %g Hz: 50%% at %.1f ms (group delay %.1f ms)\n", rate, fc,
              half_at * 1e3, delay * 1e3);
  // The median of a step through two identical first-order stages is at 1.678/w = 0.84 x
  // the continuous group delay (2/w); the first sample that sees it, within one sample.
  EXPECT_NEAR(half_at, 0.839 * delay, dt + 1e-3);
}

// A slow sine (well below the cutoff) comes out delayed by critically_damped_delay_s and
// barely attenuated; the delay is measured by the cross-correlation peak.
TEST_P(FilterDelay, SlowSineIsDelayedByTheGroupDelay) {
  const auto [rate, fc] = GetParam();
  const double f_sig = fc / 6;
  const double dt = 1 / rate;
  CriticallyDamped f;
  const int n = static_cast<int>(rate * 10);
  std::vector<double> x(n), y(n);
  for (int i = 0; i < n; ++i) {
    x[i] = std::sin(2 * std::numbers::pi * f_sig * i * dt);
    y[i] = f.step(Vec3::Constant(x[i]), dt, fc).x();
  }
  // Lag (in samples, with sub-sample parabolic refinement) of the best match y[i] ~ x[i-lag].
  const int skip = static_cast<int>(rate * 2);
  auto corr = [&](int lag) {
    double s = 0;
    for (int i = skip; i < n; ++i) s += y[i] * x[i - lag];
    return s;
  };
  int best = 0;
  for (int lag = 1; lag < static_cast<int>(rate * 0.2); ++lag) {
    if (corr(lag) > corr(best)) best = lag;
  }
  const double c0 = corr(best - 1), c1 = corr(best), c2 = corr(best + 1);
  const double lag = best + 0.5 * (c0 - c2) / (c0 - 2 * c1 + c2);
  const double measured = lag * dt;
  double amp = 0;
  for (int i = skip; i < n; ++i) amp = std::max(amp, std::fabs(y[i]));
  const double delay = critically_damped_delay_s(fc, rate);
  std::printf(
      "sine %.2f Hz at %g Hz, cutoff %g Hz: delay %.1f ms (documented %.1f ms), "
      "gain %.3f\n",
      f_sig, rate, fc, measured * 1e3, delay * 1e3, amp);
  EXPECT_NEAR(measured, delay, 0.05 * delay);
  EXPECT_GT(amp, 0.95);
}

INSTANTIATE_TEST_SUITE_P(Rates, FilterDelay,
                         ::testing::Values(DelayCase{100, 6}, DelayCase{120, 6}, DelayCase{1000, 6},
                                           DelayCase{1000, 10}),
                         case_name);

TEST(FilterCutoff, IsMinus3dBAtTheCutoff) {
  const double rate = 1000, fc = 6, dt = 1 / rate;
  CriticallyDamped f;
  double amp = 0;
  for (int i = 0; i < 5000; ++i) {
    const double y =
        f.step(Vec3::Constant(std::sin(2 * std::numbers::pi * fc * i * dt)), dt, fc).x();
    if (i > 2000) amp = std::max(amp, std::fabs(y));
  }
  EXPECT_NEAR(amp, std::sqrt(0.5), 0.01);
}

TEST(MarkerSmoother, OffByDefaultAndRestartsAMarkerAfterAGap) {
  MarkerSmoother s;
  MarkerFrame fr;
  fr.set(Marker::C7, Vec3(0, 0, 0));
  s.smooth(fr, 0.0);
  fr.set(Marker::C7, Vec3(100, 0, 0));
  s.smooth(fr, 0.01);
  EXPECT_EQ(fr.at(Marker::C7).x(), 100) << "disabled: unchanged";

  s.configure({true, 6});
  fr.set(Marker::C7, Vec3(0, 0, 0));
  s.smooth(fr, 0.0);
  fr.set(Marker::C7, Vec3(100, 0, 0));
  s.smooth(fr, 0.01);
  EXPECT_GT(fr.at(Marker::C7).x(), 0);
  EXPECT_LT(fr.at(Marker::C7).x(), 50);
  fr.clear(Marker::C7);
  s.smooth(fr, 0.02);
  fr.set(Marker::C7, Vec3(500, 0, 0));
  s.smooth(fr, 0.03);
  EXPECT_EQ(fr.at(Marker::C7).x(), 500) << "no smoothing across a gap";
}

}  // namespace
}  // namespace pigstream::core
