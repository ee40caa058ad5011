#include "pigstream/core/filter.hpp"

#include <cmath>
#include <numbers>

namespace pigstream::core {

Vec3 CriticallyDamped::step(const Vec3& x, double dt_s, double cutoff_hz) {
  if (!primed_ || !(dt_s > 0) || dt_s > kMaxStepS) {
    y1_ = y2_ = x;
    primed_ = true;
    return x;
  }
  const double w_stage = 2 * std::numbers::pi * cutoff_hz / kCriticallyDampedStageFactor;
  // Exact discretisation of dy/dt = w (x - y) with x held over the step.
  const double alpha = 1 - std::exp(-w_stage * dt_s);
  y1_ += alpha * (x - y1_);
  y2_ += alpha * (y1_ - y2_);
  return y2_;
}

double critically_damped_delay_s(double cutoff_hz, double rate_hz) {
  return 2 * kCriticallyDampedStageFactor / (2 * std::numbers::pi * cutoff_hz) - 1 / rate_hz;
}

void MarkerSmoother::configure(const SmoothingConfig& config) {
  if (config == config_) return;
  config_ = config;
  reset();
}

void MarkerSmoother::reset() {
  for (auto& f : filters_) f.reset();
  last_t_.reset();
}

void MarkerSmoother::smooth(MarkerFrame& frame, double t_s) {
  if (!config_.enabled) return;
  const double dt = last_t_ ? t_s - *last_t_ : 0.0;
  last_t_ = t_s;
  for (std::size_t m = 0; m < kMarkerCount; ++m) {
    if (!frame.present.test(m)) {
      filters_[m].reset();
      continue;
    }
    frame.p_lab[m] = filters_[m].step(frame.p_lab[m], dt, config_.cutoff_hz);
  }
}

}  // namespace pigstream::core
