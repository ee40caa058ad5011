// Pacing of a replay on the steady clock, and the reconnect backoff. Plain values with
// no shared state; not thread-safe (one owner each).
#pragma once

#include <chrono>
#include <optional>

namespace pigstream::clients {

// Sends frames at source time / speed after an anchor: wait(t) sleeps until
// anchor + (t - t0) / speed with sleep_until, so timing errors do not accumulate.
// speed <= 0 (--max) never sleeps.
class Pacer {
 public:
  using Clock = std::chrono::steady_clock;
  explicit Pacer(double speed) : speed_(speed) {}
  // Sleeps until source time `t` (seconds) is due; the first call anchors.
  void wait(double t);
  // The next wait() re-anchors at now (after a stall, e.g. a reconnect, or a new take).
  void rebase() { anchor_.reset(); }
  // Due time of source time t (the anchor if none yet).
  Clock::time_point due(double t) const;

 private:
  double speed_;
  std::optional<Clock::time_point> anchor_;
  double t0_ = 0;
};

// Exponential backoff for reconnects: 100 ms doubling to 5 s; reset() after a success.
class Backoff {
 public:
  explicit Backoff(std::chrono::milliseconds initial = std::chrono::milliseconds(100),
                   std::chrono::milliseconds max = std::chrono::milliseconds(5000))
      : initial_(initial), max_(max), next_(initial) {}
  // The delay to wait before the next attempt (and doubles the one after).
  std::chrono::milliseconds next();
  void reset() {
    next_ = initial_;
    attempts_ = 0;
  }
  int attempts() const { return attempts_; }

 private:
  std::chrono::milliseconds initial_, max_, next_;
  int attempts_ = 0;
};

}  // namespace pigstream::clients
