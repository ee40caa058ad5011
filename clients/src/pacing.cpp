#include "pigstream/clients/pacing.hpp"

#include <algorithm>
#include <thread>

namespace pigstream::clients {

Pacer::Clock::time_point Pacer::due(double t) const {
  if (!anchor_) return Clock::now();
  if (speed_ <= 0) return *anchor_;
  const auto offset = std::chrono::duration<double>((t - t0_) / speed_);
  return *anchor_ + std::chrono::duration_cast<Clock::duration>(offset);
}

void Pacer::wait(double t) {
  if (!anchor_) {
    anchor_ = Clock::now();
    t0_ = t;
    return;
  }
  if (speed_ <= 0) return;
  std::this_thread::sleep_until(due(t));
}

std::chrono::milliseconds Backoff::next() {
  const auto d = next_;
  next_ = std::min(max_, next_ * 2);
  ++attempts_;
  return d;
}

}  // namespace pigstream::clients
