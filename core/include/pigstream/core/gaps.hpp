// Short-gap filling: a marker of a rigid cluster (head: LFHD RFHD LBHD RBHD; thorax: C7 T10
// CLAV STRN) that is missing for at most `max_gap_s` is reconstructed from the cluster's
// other markers (at least three present), by the rigid transform (least squares, Kabsch)
// that carries the cluster's reference shape onto them. The reference shape is the locked
// calibration's (Calibration::cluster_shapes: the mean of the static frames, computed by
// the pipeline with ClusterShapeMean and saved with the calibration); without one (no
// calibration, or a state file written before the shapes were kept) the last frame with
// the whole cluster present is used. Beyond max_gap_s since the marker was last seen
// nothing is filled (docs/biofeedback.md, "Short gaps").
//
// Ownership: one GapFiller per subject, owning a copy of its reference and per-marker state.
// Thread safety: none (the server runs it on the subject's strand). No allocation.
#pragma once

#include "pigstream/core/types.hpp"

#include <array>
#include <bitset>
#include <optional>
#include <string>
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
  static constexpr std::size_t kClusterSize = kRigidClusterSize;
  static constexpr std::size_t kClusters = kRigidClusters;  // head, thorax

  void configure(const GapConfig& config) { config_ = config; }
  const GapConfig& config() const { return config_; }
  // The locked calibration's shapes (a cluster without one, or all after a reset: the
  // running reference, the last complete frame). Takes effect from the next frame.
  void set_reference(const ClusterShapes& shapes) { static_ref_ = shapes; }
  const ClusterShapes& reference() const { return static_ref_; }
  // Fills what it may in `frame` (when enabled) at time `t_s` (seconds, any origin);
  // returns the markers filled. Always tracks when each marker was last seen.
  std::bitset<kMarkerCount> fill(MarkerFrame& frame, double t_s);

 private:
  GapConfig config_;
  ClusterShapes static_ref_{};                                        // from the locked static
  std::array<std::optional<ClusterShape>, kClusters> running_ref_{};  // last complete frame
  std::array<std::optional<double>, kMarkerCount> last_seen_s_{};
};

// The static's cluster shapes: the mean position of each cluster marker over the frames
// that have the whole cluster (present and finite). The pipeline feeds it its static
// frames and puts shapes() in the calibration it locks. No allocation; not thread-safe.
class ClusterShapeMean {
 public:
  ClusterShapeMean() { clear(); }
  void add(const MarkerFrame& frame);
  // nullopt for a cluster never complete, or whose mean breaks cluster_shapes_error's rule.
  ClusterShapes shapes() const;
  void clear();

 private:
  std::array<ClusterShape, kRigidClusters> sum_;  // zeroed by clear()
  std::array<std::int64_t, kRigidClusters> count_{};
};

// Coordinates accepted in a cluster shape (mm): finite, |x| at most this.
inline constexpr double kMaxClusterCoordinateMm = 1e6;
// Every three markers of an accepted shape span a triangle of at least this area (mm^2),
// so that any three of them orient the cluster.
inline constexpr double kMinClusterTriangleMm2 = 1.0;
// Empty when every shape is usable (the rule above), else one line naming the cluster.
std::string cluster_shapes_error(const ClusterShapes& shapes);
std::string cluster_shape_error(std::size_t cluster, const ClusterShape& shape);  // one of them

// The markers of the two clusters, in cluster order, and the clusters' names.
extern const std::array<std::array<Marker, GapFiller::kClusterSize>, GapFiller::kClusters>
    kGapClusters;
inline constexpr std::array<std::string_view, kRigidClusters> kGapClusterNames{"head", "thorax"};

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
