// Causal smoothing of marker positions before the model: a second-order critically damped
// low-pass (two identical first-order stages, each at cutoff_hz / 0.6436 so that the pair
// is -3 dB at cutoff_hz; Robertson & Dowling 2003). No overshoot on a step, and a delay
// that does not depend on the speed of the motion: 2 / (2 pi f_stage) = 0.2049 / cutoff_hz
// at low frequencies, less one sample (33 ms at 6 Hz and 1 kHz, 24 ms at 100 Hz; measured in
// tests/core/filter_test.cpp, documented in docs/biofeedback.md). Each stage is discretised per
// sample from the frame's time step, so any frame rate (and jitter) works; a marker that
// disappears, or a time step that is not in (0, kMaxStepS], restarts the marker's filter at its
// next position.
//
// Ownership: one MarkerSmoother per subject (per marker state). Thread safety: none.
// No allocation.
#pragma once

#include "pigstream/core/types.hpp"

#include <array>
#include <optional>

namespace pigstream::core {

inline constexpr double kDefaultSmoothingCutoffHz = 6.0;
// The correction of a cascade of two first-order stages: each stage's cutoff is the
// cascade's divided by sqrt(2^(1/2) - 1).
inline constexpr double kCriticallyDampedStageFactor = 0.643594252905582;

struct SmoothingConfig {
  bool enabled = false;
  double cutoff_hz = kDefaultSmoothingCutoffHz;  // finite, in (0, 1000]
  friend bool operator==(const SmoothingConfig&, const SmoothingConfig&) = default;
};

// One scalar (or vector) critically damped second-order low-pass, variable time step.
class CriticallyDamped {
 public:
  static constexpr double kMaxStepS = 0.5;
  // Filters `x` observed `dt_s` after the previous sample; the first sample (or after
  // reset) passes through unchanged.
  Vec3 step(const Vec3& x, double dt_s, double cutoff_hz);
  void reset() { primed_ = false; }

 private:
  Vec3 y1_ = Vec3::Zero(), y2_ = Vec3::Zero();
  bool primed_ = false;
};

// The low-frequency delay of the filter at a sample rate, seconds: the continuous group
// delay 0.2049 / cutoff_hz less one sample (each stage takes the newest sample over the
// whole step); measured in tests/core/filter_test.cpp.
double critically_damped_delay_s(double cutoff_hz, double rate_hz);

class MarkerSmoother {
 public:
  void configure(const SmoothingConfig& config);
  const SmoothingConfig& config() const { return config_; }
  // Smooths the present markers of `frame` in place at time `t_s` (seconds); occluded
  // markers restart. Does nothing when disabled.
  void smooth(MarkerFrame& frame, double t_s);
  void reset();

 private:
  SmoothingConfig config_;
  std::array<CriticallyDamped, kMarkerCount> filters_{};
  std::optional<double> last_t_;
};

}  // namespace pigstream::core
