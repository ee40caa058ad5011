// Short-gap filling: a marker of a rigid cluster (head: LFHD RFHD LBHD RBHD; thorax: C7 T10
// CLAV STRN) that is missing for at most `max_gap_s` is reconstructed from the cluster's
// other markers (at least three present), by the rigid transform (least squares, Kabsch)
// that carries the cluster's reference shape onto them. The reference shape is the mean
// of the static frames seen while calibrating (add_static_frame, then lock_reference);
// without one (e.g. a calibration restored at start-up) the last frame with the whole
// cluster present is used. Beyond max_gap_s since the marker was last seen nothing is
// filled (docs/biofeedback.md, "Short gaps").
//
// Ownership: one GapFiller per subject, owning its reference and per-marker state.
// Thread safety: none (the server runs it on the subject's strand). No allocation.
#pragma once

#include "pigstream/core/types.hpp"

#include <array>
#include <bitset>
#include <optional>
#include <string_view>

namespace pigstream::core {

inline constexpr double kDefaultMaxGapS = 0.1;

struct GapConfig {
  bool enabled = false;
  double max_gap_s = kDefaultMaxGapS;  // > 0, finite
  friend bool operator==(const GapConfig&, const GapConfig&) = default;
};

class GapFiller {
 public:
  static constexpr std::size_t kClusterSize = 4;
  static constexpr std::size_t kClusters = 2;  // head, thorax

  void configure(const GapConfig& config) { config_ = config; }
  const GapConfig& config() const { return config_; }
  // Calibration: accumulates the static's marker positions (frames with whole clusters).
  void start_static();
  void add_static_frame(const MarkerFrame& frame);
  // The mean of the static frames becomes the reference shape of each cluster that had
  // a complete frame.
  void lock_reference();
  void clear_reference();  // reset: back to the running (last complete frame) reference
  // Fills what it may in `frame` (when enabled) at time `t_s` (seconds, any origin);
  // returns the markers filled. Always tracks when each marker was last seen.
  std::bitset<kMarkerCount> fill(MarkerFrame& frame, double t_s);

 private:
  using Shape = std::array<Vec3, kClusterSize>;
  static std::array<Shape, kClusters> zero_shapes() {
    std::array<Shape, kClusters> z;
    for (auto& s : z) s.fill(Vec3::Zero());
    return z;
  }
  GapConfig config_;
  std::array<std::optional<Shape>, kClusters> static_ref_{};   // from the locked static
  std::array<std::optional<Shape>, kClusters> running_ref_{};  // last complete frame
  std::array<Shape, kClusters> static_sum_ = zero_shapes();
  std::array<std::int64_t, kClusters> static_count_{};
  std::array<std::optional<double>, kMarkerCount> last_seen_s_{};
};

// The markers of the two clusters, in cluster order.
extern const std::array<std::array<Marker, GapFiller::kClusterSize>, GapFiller::kClusters>
    kGapClusters;

// Calls fn(name) for every output (joint, segment, angle name) computed from any of
// `markers` (the model's dependencies, conservatively: a thorax marker reaches every
// output but the head's and the pelvis's).
template <class Fn>
void for_each_output_using(const std::bitset<kMarkerCount>& markers, Fn&& fn);

// ---------------------------------------------------------------- implementation

namespace gaps_detail {
bool uses_head(const std::bitset<kMarkerCount>& markers);
bool uses_thorax(const std::bitset<kMarkerCount>& markers);
}  // namespace gaps_detail

template <class Fn>
void for_each_output_using(const std::bitset<kMarkerCount>& markers, Fn&& fn) {
  const bool head = gaps_detail::uses_head(markers);
  const bool thorax = gaps_detail::uses_thorax(markers);
  if (!head && !thorax) return;
  if (thorax) {
    for (std::size_t j = 0; j < kJointCount; ++j) fn(name(static_cast<Joint>(j)));
  }
  for (std::size_t s = 0; s < kSegmentCount; ++s) {
    const auto seg = static_cast<Segment>(s);
    if (seg == Segment::Pelvis) continue;
    if (seg == Segment::Head ? head : thorax) fn(name(seg));
  }
  for (std::size_t a = 0; a < kAngleCount; ++a) {
    const auto ang = static_cast<Angle>(a);
    const bool head_angle = ang == Angle::LHead || ang == Angle::RHead;
    const bool neck = ang == Angle::LNeck || ang == Angle::RNeck;
    if ((head_angle && head) || (!head_angle && thorax) || (neck && head)) fn(name(ang));
  }
}

}  // namespace pigstream::core
