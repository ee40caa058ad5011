#include "pigstream/core/gaps.hpp"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>

#include <cmath>

namespace pigstream::core {

const std::array<std::array<Marker, GapFiller::kClusterSize>, GapFiller::kClusters> kGapClusters{{
    {Marker::LFHD, Marker::RFHD, Marker::LBHD, Marker::RBHD},
    {Marker::C7, Marker::T10, Marker::CLAV, Marker::STRN},
}};

namespace gaps_detail {
namespace {
bool any_of(const std::bitset<kMarkerCount>& markers, std::size_t cluster) {
  for (Marker m : kGapClusters[cluster]) {
    if (markers.test(static_cast<std::size_t>(m))) return true;
  }
  return false;
}
}  // namespace
bool uses_head(const std::bitset<kMarkerCount>& markers) { return any_of(markers, 0); }
bool uses_thorax(const std::bitset<kMarkerCount>& markers) { return any_of(markers, 1); }
}  // namespace gaps_detail

namespace {

bool complete(const MarkerFrame& f, std::size_t cluster) {
  for (Marker m : kGapClusters[cluster]) {
    if (!f.has(m) || !f.at(m).allFinite()) return false;
  }
  return true;
}

// The rigid transform (R, t) minimising sum |R ref_i + t - cur_i|^2 over the markers in
// `use` (Kabsch; a reflection is turned into the nearest rotation).
void fit_rigid(const std::array<Vec3, GapFiller::kClusterSize>& ref,
               const std::array<Vec3, GapFiller::kClusterSize>& cur,
               const std::bitset<GapFiller::kClusterSize>& use, Mat3& R, Vec3& t) {
  Vec3 ref_mean = Vec3::Zero(), cur_mean = Vec3::Zero();
  double n = 0;
  for (std::size_t i = 0; i < GapFiller::kClusterSize; ++i) {
    if (!use.test(i)) continue;
    ref_mean += ref[i];
    cur_mean += cur[i];
    n += 1;
  }
  ref_mean /= n;
  cur_mean /= n;
  Mat3 H = Mat3::Zero();
  for (std::size_t i = 0; i < GapFiller::kClusterSize; ++i) {
    if (!use.test(i)) continue;
    H += (ref[i] - ref_mean) * (cur[i] - cur_mean).transpose();
  }
  Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 D = Mat3::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) D(2, 2) = -1;
  R = svd.matrixV() * D * svd.matrixU().transpose();
  t = cur_mean - R * ref_mean;
}

}  // namespace

void ClusterShapeMean::clear() {
  for (auto& shape : sum_) {
    for (auto& p : shape) p.setZero();
  }
  count_ = {};
}

void ClusterShapeMean::add(const MarkerFrame& frame) {
  for (std::size_t c = 0; c < kRigidClusters; ++c) {
    if (!complete(frame, c)) continue;
    for (std::size_t i = 0; i < kRigidClusterSize; ++i) sum_[c][i] += frame.at(kGapClusters[c][i]);
    ++count_[c];
  }
}

std::string cluster_shape_error(std::size_t cluster, const ClusterShape& s) {
  const std::string name(kGapClusterNames[cluster]);
  for (const Vec3& p : s) {
    if (!p.allFinite() || p.cwiseAbs().maxCoeff() > kMaxClusterCoordinateMm) {
      return "the " + name + " cluster shape has a coordinate that is not finite or beyond 1e6 mm";
    }
  }
  for (std::size_t skip = 0; skip < kRigidClusterSize; ++skip) {
    std::array<Vec3, 3> tri;
    std::size_t n = 0;
    for (std::size_t i = 0; i < kRigidClusterSize; ++i) {
      if (i != skip) tri[n++] = s[i];
    }
    if (0.5 * (tri[1] - tri[0]).cross(tri[2] - tri[0]).norm() < kMinClusterTriangleMm2) {
      return "the " + name + " cluster shape is degenerate (three of its markers on one line)";
    }
  }
  return {};
}

std::string cluster_shapes_error(const ClusterShapes& shapes) {
  for (std::size_t c = 0; c < kRigidClusters; ++c) {
    if (!shapes[c]) continue;
    if (auto e = cluster_shape_error(c, *shapes[c]); !e.empty()) return e;
  }
  return {};
}

ClusterShapes ClusterShapeMean::shapes() const {
  ClusterShapes out{};
  for (std::size_t c = 0; c < kRigidClusters; ++c) {
    if (count_[c] == 0) continue;
    ClusterShape s;
    for (std::size_t i = 0; i < kRigidClusterSize; ++i) {
      s[i] = sum_[c][i] / static_cast<double>(count_[c]);
    }
    if (cluster_shape_error(c, s).empty()) out[c] = s;
  }
  return out;
}

std::bitset<kMarkerCount> GapFiller::fill(MarkerFrame& frame, double t_s) {
  std::bitset<kMarkerCount> filled;
  for (std::size_t c = 0; c < kClusters; ++c) {
    const auto& cluster = kGapClusters[c];
    std::bitset<kClusterSize> present;
    ClusterShape cur;
    for (std::size_t i = 0; i < kClusterSize; ++i) {
      if (!frame.has(cluster[i])) continue;
      present.set(i);
      cur[i] = frame.at(cluster[i]);
      last_seen_s_[static_cast<std::size_t>(cluster[i])] = t_s;
    }
    if (present.all()) {
      running_ref_[c] = cur;
      continue;
    }
    const std::optional<ClusterShape>& ref = static_ref_[c] ? static_ref_[c] : running_ref_[c];
    if (!config_.enabled || present.count() < 3 || !ref) continue;
    Mat3 R;
    Vec3 t;
    bool fitted = false;
    for (std::size_t i = 0; i < kClusterSize; ++i) {
      if (present.test(i)) continue;
      const auto& seen = last_seen_s_[static_cast<std::size_t>(cluster[i])];
      // Never across a gap longer than the limit (nor one that began before we knew it).
      if (!seen || t_s < *seen || t_s - *seen > config_.max_gap_s + 1e-9) continue;
      if (!fitted) {
        fit_rigid(*ref, cur, present, R, t);
        fitted = true;
      }
      frame.set(cluster[i], R * (*ref)[i] + t);
      filled.set(static_cast<std::size_t>(cluster[i]));
    }
  }
  return filled;
}

}  // namespace pigstream::core
