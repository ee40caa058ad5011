// The per-subject pipeline: states, calibration, progression policies and frame
// sequencing (docs/model.md) around compute_kinematics().
#include "pigstream/core/pipeline.hpp"

#include "pigstream/core/gaps.hpp"
#include "pigstream/core/model.hpp"
#include "pigstream/core/rotation.hpp"

#include <algorithm>
#include <cstdio>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <cmath>
#include <limits>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace pigstream::core {
namespace {

// Marker groups of the calibration's quality and limits (RBAK and the pelvis are
// optional and in no group).
constexpr Marker kHeadMarkers[] = {Marker::LFHD, Marker::RFHD, Marker::LBHD, Marker::RBHD};
constexpr Marker kThoraxMarkers[] = {Marker::C7, Marker::T10, Marker::CLAV, Marker::STRN};
constexpr Marker kArmMarkers[] = {Marker::LSHO, Marker::RSHO, Marker::LELB, Marker::RELB,
                                  Marker::LWRA, Marker::LWRB, Marker::RWRA, Marker::RWRB,
                                  Marker::LFIN, Marker::RFIN};

struct MarkerGroup {
  std::span<const Marker> markers;
  const char* name;  // "head" ...
};
constexpr MarkerGroup kHead{kHeadMarkers, "head"};
constexpr MarkerGroup kThorax{kThoraxMarkers, "thorax"};
constexpr MarkerGroup kArms{kArmMarkers, "arm"};
constexpr MarkerGroup kGroups[] = {kHead, kThorax, kArms};

// What the outputs lose when a marker is missing, for the marker_missing sentence.
const char* needed_by(Marker m) {
  switch (m) {
    case Marker::LFHD:
    case Marker::RFHD:
    case Marker::LBHD:
    case Marker::RBHD:
      return "the head";
    case Marker::C7:
    case Marker::T10:
    case Marker::CLAV:
    case Marker::STRN:
      return "the thorax and everything attached to it";
    case Marker::LFIN:
      return "the left hand";
    case Marker::RFIN:
      return "the right hand";
    default:
      return (name(m).front() == 'L') ? "the left arm" : "the right arm";
  }
}

// a += b, stopping at the maximum instead of wrapping.
void saturating_add(std::uint64_t& a, std::uint64_t b) {
  a = (a > std::numeric_limits<std::uint64_t>::max() - b)
          ? std::numeric_limits<std::uint64_t>::max()
          : a + b;
}

bool usable(const MarkerFrame& f, Marker m) {
  if (!f.has(m)) return false;
  const Vec3& p = f.at(m);
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z());
}

// Running mean and scatter of one marker's positions (Welford).
struct Scatter {
  std::uint64_t n = 0;
  Vec3 mean = Vec3::Zero();
  Vec3 m2 = Vec3::Zero();
  void add(const Vec3& p) {
    ++n;
    const Vec3 d = p - mean;
    mean += d / static_cast<double>(n);
    m2 += d.cwiseProduct(p - mean);
  }
  // RMS distance from the mean position.
  double rms() const { return n ? std::sqrt(m2.sum() / static_cast<double>(n)) : 0.0; }
};

// Running mean and variance of a scalar (Welford).
struct ScalarScatter {
  std::uint64_t n = 0;
  double mean = 0.0, m2 = 0.0;
  void add(double v) {
    ++n;
    const double d = v - mean;
    mean += d / static_cast<double>(n);
    m2 += d * (v - mean);
  }
  double rms() const { return n ? std::sqrt(m2 / static_cast<double>(n)) : 0.0; }
};

// What a calibration keeps per static frame: the horizontal thorax facing.
struct FacingSample {
  float x = 0, y = 0;
  bool valid = false;
};

std::string fmt(const char* format, double v) {
  char buf[48];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}
std::string fmt_mm(double v) { return fmt("%.1f", v); }

// The group's marker with the largest RMS motion and that motion (mm); none when no marker
// of the group was seen.
struct Moved {
  Marker marker;
  double rms_mm;
};
std::optional<Moved> most_moved(const MarkerGroup& g, const CalibrationQuality& q) {
  std::optional<Moved> worst;
  for (const Marker& m : g.markers) {
    const auto& rms = q.markers[static_cast<std::size_t>(m)].rms_motion_mm;
    if (rms && (!worst || *rms > worst->rms_mm)) worst = Moved{m, *rms};
  }
  return worst;
}

// Quality warnings of a static (thresholds: Pipeline::k...Warning, docs/model.md).
void add_warnings(CalibrationQuality& q, bool head_offset_needed) {
  auto warn = [&](CalibrationWarningCode code, std::string message) {
    q.warnings.push_back(CalibrationWarning{code, std::move(message)});
  };
  if (q.frames_used < Pipeline::kFewFramesWarning) {
    warn(CalibrationWarningCode::FewFrames, "only " + std::to_string(q.frames_used) +
                                                " static frame" + (q.frames_used == 1 ? "" : "s") +
                                                " (fewer than " +
                                                std::to_string(Pipeline::kFewFramesWarning) +
                                                "): the calibration rests on little data");
  }
  struct GroupWarning {
    const MarkerGroup& group;
    double threshold;
    CalibrationWarningCode code;
    const char* consequence;
  };
  const GroupWarning group_warnings[] = {
      {kHead, Pipeline::kHeadMotionWarningMm, CalibrationWarningCode::HeadMotion,
       "the head offset averages over that motion"},
      {kThorax, Pipeline::kThoraxMotionWarningMm, CalibrationWarningCode::ThoraxMotion,
       "the facing direction averages over that motion"},
      {kArms, Pipeline::kArmMotionWarningMm, CalibrationWarningCode::ArmMotion,
       "no locked value depends on the arms, but the subject did not hold still"},
  };
  for (const auto& g : group_warnings) {
    const auto m = most_moved(g.group, q);
    if (!m || !(m->rms_mm > g.threshold)) continue;
    warn(g.code, std::string(g.group.name) + " marker " + std::string(name(m->marker)) + " moved " +
                     fmt_mm(m->rms_mm) + " mm RMS about its mean (over " + fmt_mm(g.threshold) +
                     " mm): " + g.consequence);
  }
  for (const MarkerGroup& g : kGroups) {
    for (Marker m : g.markers) {
      const auto missing = q.markers[static_cast<std::size_t>(m)].frames_missing;
      if (missing == 0) continue;
      warn(CalibrationWarningCode::MarkerMissing,
           std::string(name(m)) + " is missing in " + std::to_string(missing) + " of " +
               std::to_string(q.frames_used) + " static frames (" + needed_by(m) +
               " outputs are null where it is missing)");
    }
  }
  if (q.head_offset_spread_rad &&
      *q.head_offset_spread_rad > Pipeline::kHeadOffsetSpreadWarningRad) {
    warn(CalibrationWarningCode::HeadOffsetSpread,
         "the per-frame head offset spreads " + fmt("%.4f", *q.head_offset_spread_rad) +
             " rad RMS (over " + fmt("%.4f", Pipeline::kHeadOffsetSpreadWarningRad) +
             " rad): the head moved during the static");
  }
  if (!q.head_offset_spread_rad && !head_offset_needed) {
    warn(CalibrationWarningCode::NoHead,
         "no static frame has LFHD RFHD LBHD RBHD: the head offset could not be computed "
         "(reported as null)");
  }
}

// The first limit `q` breaks, as a lock refusal; ok when none.
Status check_limits(const CalibrationLimits& limits, const CalibrationQuality& q) {
  if (limits.min_frames && q.frames_used < *limits.min_frames) {
    return Status::Error("only " + std::to_string(q.frames_used) +
                         " static frames (the subject's limits need at least " +
                         std::to_string(*limits.min_frames) + ")");
  }
  const std::pair<const MarkerGroup*, std::optional<double>> motion[] = {
      {&kHead, limits.max_head_motion_mm},
      {&kThorax, limits.max_thorax_motion_mm},
      {&kArms, limits.max_arm_motion_mm}};
  for (const auto& [group, limit] : motion) {
    if (!limit) continue;
    const auto m = most_moved(*group, q);
    if (m && m->rms_mm > *limit) {
      return Status::Error("the subject moved during calibration (" + std::string(group->name) +
                           " marker " + std::string(name(m->marker)) + " RMS motion " +
                           fmt_mm(m->rms_mm) + " mm > limit " + fmt_mm(*limit) + " mm)");
    }
  }
  return Status::Ok();
}

// Each of the 42 components of `now` moved by one turn towards `before` when it is more
// than 180 deg away (now - 360 above, now + 360 below: a - (-360) is exactly a + 360);
// returns the largest |now - before| after. The moved values are also written to `copy`.
// Two components per SSE2 instruction, no branches.
double unwrap_one_turn(std::array<Vec3, kAngleCount>& now_angles,
                       const std::array<Vec3, kAngleCount>& before_angles,
                       std::array<Vec3, kAngleCount>& copy) {
  constexpr std::size_t n = 3 * kAngleCount;
  static_assert(sizeof(now_angles) == n * sizeof(double), "angles are 42 packed doubles");
  double* now = now_angles[0].data();
  const double* before = before_angles[0].data();
  double* copied = copy[0].data();
#if defined(__SSE2__)
  static_assert(n % 2 == 0, "pairs");
  const __m128d sign = _mm_set1_pd(-0.0), half_turn = _mm_set1_pd(180.0),
                minus_half_turn = _mm_set1_pd(-180.0), turn = _mm_set1_pd(360.0),
                minus_turn = _mm_set1_pd(-360.0);
  __m128d worst = _mm_setzero_pd();
  for (std::size_t i = 0; i < n; i += 2) {
    const __m128d a = _mm_loadu_pd(now + i), b = _mm_loadu_pd(before + i);
    const __m128d d = _mm_sub_pd(a, b);
    const __m128d shift = _mm_or_pd(_mm_and_pd(_mm_cmpgt_pd(d, half_turn), turn),
                                    _mm_and_pd(_mm_cmplt_pd(d, minus_half_turn), minus_turn));
    const __m128d moved = _mm_sub_pd(a, shift);
    _mm_storeu_pd(now + i, moved);
    _mm_storeu_pd(copied + i, moved);
    worst = _mm_max_pd(worst, _mm_andnot_pd(sign, _mm_sub_pd(moved, b)));
  }
  return std::max(_mm_cvtsd_f64(worst), _mm_cvtsd_f64(_mm_unpackhi_pd(worst, worst)));
#else
  double worst = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double d = now[i] - before[i];
    now[i] = d > 180.0 ? now[i] - 360.0 : d < -180.0 ? now[i] + 360.0 : now[i];
    copied[i] = now[i];
    worst = std::max(worst, std::abs(now[i] - before[i]));
  }
  return worst;
#endif
}

}  // namespace

std::optional<Axis> travel_axis(const Vec3& first, const Vec3& last) {
  const double dx = last.x() - first.x(), dy = last.y() - first.y();
  if (!(std::hypot(dx, dy) > kProgressionTravelMm)) return std::nullopt;
  return snap_to_axis(Vec3(dx, dy, 0));
}

std::optional<Axis> progression_from_trial(std::span<const MarkerFrame> frames) {
  TrialProgression p(frames.size());
  for (const auto& f : frames) p.add(f);
  return p.result();
}

MiddleFacing::MiddleFacing(std::size_t n) : n_(n) {
  if (n == 0) return;
  const std::size_t count = std::max<std::size_t>(1, (n + 5) / 10);
  first_ = (n - count) / 2;
  end_ = first_ + count;
}

void MiddleFacing::add(std::size_t i, const Vec3& facing) {
  if (i < n_) all_ += facing;
  if (i >= first_ && i < end_) {
    middle_ += facing;
    ++middle_used_;
  }
}

std::optional<Axis> MiddleFacing::result() const {
  if (n_ == 0) return std::nullopt;
  return snap_to_axis(middle_used_ > 0 ? middle_ : all_);
}

TrialProgression::TrialProgression(std::size_t frame_count) : facing_(frame_count) {}

void TrialProgression::add(const MarkerFrame& frame) {
  const std::size_t i = added_++;
  if (usable(frame, Marker::C7)) {
    if (!c7_first_) c7_first_ = frame.at(Marker::C7);
    c7_last_ = frame.at(Marker::C7);
  }
  if (auto f = thorax_facing(frame)) facing_.add(i, *f);
}

std::optional<Axis> TrialProgression::result() const {
  if (c7_first_ && c7_last_) {
    if (auto a = travel_axis(*c7_first_, *c7_last_)) return a;
  }
  return facing_.result();
}

struct Pipeline::Impl {
  SubjectConfig config;
  FixedValues fixed;
  State state = State::Uncalibrated;
  std::optional<Calibration> calibration;
  std::optional<double> computed_head_offset;  // as computed at lock (policies off and auto)

  // Calibration being collected.
  std::vector<FacingSample> cal_facing;
  std::size_t cal_frames = 0;
  std::array<std::uint64_t, kMarkerCount> cal_present{};
  std::array<Scatter, kMarkerCount> cal_scatter{};
  ScalarScatter cal_head_angle;         // per-frame head offset angles
  std::uint64_t cal_thorax_frames = 0;  // frames with C7 T10 CLAV STRN
  std::optional<Vec3> cal_c7_first, cal_c7_last;
  ClusterShapeMean cal_clusters;  // the gap filler's reference shapes

  // Sequencing and live progression.
  std::int64_t max_frame_jump = Pipeline::kDefaultMaxFrameJump;
  bool sequence_pending = true;
  std::int64_t last_frame = 0;
  std::optional<Vec3> seq_c7_first;
  std::optional<Axis> seq_travel;
  std::optional<Axis> seq_facing;  // thorax facing of the sequence's first frame with one

  // Angle continuity within the sequence: the last triple written per angle, in one of two
  // buffers: the fast path writes the frame's triples to the other as it unwraps them and
  // then switches to it (no copy).
  std::array<std::array<Vec3, kAngleCount>, 2> prev_buffers{};
  std::size_t prev_at = 0;
  std::bitset<kAngleCount> prev_valid;
  std::optional<Axis> last_progression;
  std::optional<Axis> offline_progression;

  PipelineCounters counters;

  void new_sequence() { sequence_pending = true; }

  void clear_collection() {
    cal_frames = 0;
    std::vector<FacingSample>().swap(cal_facing);  // no calibration storage kept when idle
    cal_present.fill(0);
    cal_scatter.fill(Scatter{});
    cal_head_angle = ScalarScatter{};
    cal_thorax_frames = 0;
    cal_c7_first.reset();
    cal_c7_last.reset();
    cal_clusters.clear();
  }

  void refresh_fixed() {
    fixed = fixed_values(calibration ? calibration->config.measurements : config.measurements);
  }

  std::optional<Axis> progression_now() const {
    switch (config.progression) {
      case ProgressionPolicy::PosX:
        return Axis::PosX;
      case ProgressionPolicy::NegX:
        return Axis::NegX;
      case ProgressionPolicy::PosY:
        return Axis::PosY;
      case ProgressionPolicy::NegY:
        return Axis::NegY;
      case ProgressionPolicy::Facing:
        return calibration ? calibration->facing : std::nullopt;
      case ProgressionPolicy::Travel:
        return seq_travel;
      case ProgressionPolicy::Auto:
        // Live: the sequence's own facing from its first frames, the axis of travel once
        // known (announced when it differs), the calibration's facing before either.
        if (!calibration) return std::nullopt;
        if (offline_progression) return offline_progression;
        if (seq_travel) return seq_travel;
        if (seq_facing) return seq_facing;
        return calibration->facing;
    }
    return std::nullopt;
  }

  ModelParams params() const {
    ModelParams p;
    p.state = state;
    p.progression = progression_now();
    switch (config.head_offset.mode) {
      case HeadOffsetPolicy::Mode::Off:
        break;
      case HeadOffsetPolicy::Mode::Given:
        p.head_offset_rad = config.head_offset.given_rad;
        break;
      case HeadOffsetPolicy::Mode::Auto:
        p.head_needs_offset = true;
        if (calibration) p.head_offset_rad = calibration->head_offset_rad;
        break;
    }
    return p;
  }

  void collect(const MarkerFrame& in) {
    if (cal_frames >= kMaxCalibrationFrames) return;
    ++cal_frames;
    for (std::size_t i = 0; i < kMarkerCount; ++i) {
      const Marker m = static_cast<Marker>(i);
      if (usable(in, m)) {
        ++cal_present[i];
        cal_scatter[i].add(in.at(m));
      }
    }
    if (auto a = head_offset_angle(in)) cal_head_angle.add(*a);
    if (usable(in, Marker::C7) && usable(in, Marker::T10) && usable(in, Marker::CLAV) &&
        usable(in, Marker::STRN)) {
      ++cal_thorax_frames;
    }
    if (usable(in, Marker::C7)) {
      if (!cal_c7_first) cal_c7_first = in.at(Marker::C7);
      cal_c7_last = in.at(Marker::C7);
    }
    FacingSample s;
    if (auto f = thorax_facing(in)) {
      s.x = static_cast<float>(f->x());
      s.y = static_cast<float>(f->y());
      s.valid = true;
    }
    cal_facing.push_back(s);  // capacity reserved by start_calibration()
    cal_clusters.add(in);
  }

  // Sequencing of one frame; false when it is late and dropped. A jump of more than
  // max_frame_jump either way starts a new sequence, so that one forged frame number can
  // neither make the real frames after it late nor count more than max_frame_jump lost.
  bool sequence(const MarkerFrame& in, FrameOutcome& o) {
    if (!sequence_pending) {
      const auto jump_limit = static_cast<std::uint64_t>(max_frame_jump);
      if (in.frame <= last_frame) {
        const auto back =
            static_cast<std::uint64_t>(last_frame) - static_cast<std::uint64_t>(in.frame);
        if (back <= jump_limit) {
          saturating_add(counters.late, 1);
          return false;
        }
        sequence_pending = true;
      } else {
        const auto gap =
            static_cast<std::uint64_t>(in.frame) - static_cast<std::uint64_t>(last_frame) - 1;
        if (gap >= jump_limit) {
          sequence_pending = true;
        } else {
          o.lost = static_cast<std::int64_t>(gap);
          saturating_add(counters.lost, gap);
        }
      }
    }
    if (sequence_pending) {
      sequence_pending = false;
      o.new_sequence = true;
      saturating_add(counters.sequences, 1);
      seq_c7_first.reset();
      seq_travel.reset();
      seq_facing.reset();
      prev_valid.reset();
    }
    last_frame = in.frame;
    return true;
  }

  void track_progression(const MarkerFrame& in) {
    if (!seq_facing) {
      if (auto f = thorax_facing(in)) seq_facing = snap_to_axis(*f);
    }
    if (seq_travel || !usable(in, Marker::C7)) return;
    if (!seq_c7_first) {
      seq_c7_first = in.at(Marker::C7);
      return;
    }
    seq_travel = travel_axis(*seq_c7_first, in.at(Marker::C7));
  }

  CalibrationQuality quality() const {
    CalibrationQuality q;
    q.frames_used = static_cast<std::int64_t>(cal_frames);
    for (std::size_t i = 0; i < kMarkerCount; ++i) {
      q.markers[i].frames_missing = static_cast<std::int64_t>(cal_frames - cal_present[i]);
      if (cal_scatter[i].n) q.markers[i].rms_motion_mm = cal_scatter[i].rms();
    }
    if (cal_head_angle.n) q.head_offset_spread_rad = cal_head_angle.rms();
    add_warnings(q, config.head_offset.mode == HeadOffsetPolicy::Mode::Auto);
    return q;
  }

  // Nexus's head offset: the head frame built from each head marker's mean position
  // over the static frames where it is present; nullopt without a frame with all four.
  std::optional<double> head_offset_from_means() const {
    if (cal_head_angle.n == 0) return std::nullopt;
    MarkerFrame means;
    for (Marker m : kHeadMarkers) means.set(m, cal_scatter[static_cast<std::size_t>(m)].mean);
    return head_offset_angle(means);
  }

  Result<Calibration> lock(bool force) {
    if (state != State::Calibrating) {
      return Status::Error("no calibration in progress (start one first)");
    }
    if (cal_frames == 0) return Status::Error("no static frames were collected");
    if (cal_thorax_frames == 0) {
      return Status::Error(
          "lock: no static frame has C7 T10 CLAV STRN (the facing direction needs them)");
    }
    const std::optional<double> head = head_offset_from_means();
    if (config.head_offset.mode == HeadOffsetPolicy::Mode::Auto && !head) {
      return Status::Error(
          "lock: head offset policy auto needs static frames with LFHD RFHD LBHD RBHD");
    }
    CalibrationQuality q = quality();
    if (!force) {
      if (Status st = check_limits(config.limits, q); !st.ok()) return st;
    }
    Calibration c;
    c.config = config;
    computed_head_offset = head;
    c.frames_used = static_cast<std::int64_t>(cal_frames);
    c.quality = std::move(q);
    c.cluster_shapes = cal_clusters.shapes();
    if (cal_c7_first && cal_c7_last) c.facing = travel_axis(*cal_c7_first, *cal_c7_last);
    if (!c.facing) {
      MiddleFacing facing(cal_facing.size());
      for (std::size_t i = 0; i < cal_facing.size(); ++i) {
        const FacingSample& s = cal_facing[i];
        if (s.valid) facing.add(i, Vec3(s.x, s.y, 0.0));
      }
      c.facing = facing.result();
    }
    calibration = std::move(c);
    apply_policies();
    state = State::Tracking;
    refresh_fixed();
    clear_collection();
    new_sequence();
    return *calibration;
  }

  // Angle continuity (continuous_angle_deg) against the sequence's last written triples.
  // Head and Thorax restart from the principal solution when the progression changes.
  void continue_angles(Kinematics& out, bool progression_changed) {
    if (progression_changed) {
      for (Angle a : {Angle::LHead, Angle::RHead, Angle::LThorax, Angle::RThorax}) {
        prev_valid.reset(static_cast<std::size_t>(a));
      }
    }
    std::array<Vec3, kAngleCount>& prev_angles = prev_buffers[prev_at];
    const std::bitset<kAngleCount> both = out.angle_valid & prev_valid;
    if (both == out.angle_valid) {
      // Fast path, every valid angle has a previous triple: the null ones take their
      // previous values (theirs is unspecified), then one vectorised pass unwraps all 42
      // components by 360 deg towards the previous ones; when none is then more than
      // 90 deg away, the unwrapped principal is the answer (continuous_angle_deg).
      for (auto missing = ~out.angle_valid.to_ulong() & ((1ul << kAngleCount) - 1); missing;
           missing &= missing - 1) {
        const auto i = static_cast<std::size_t>(__builtin_ctzl(missing));
        out.angles_deg[i] = prev_angles[i];
      }
      // One turn at most here; larger steps take the full path, which unwraps again from
      // these (same rotation) values.
      const double worst = unwrap_one_turn(out.angles_deg, prev_angles, prev_buffers[prev_at ^ 1]);
      if (worst <= 90.0) {
        prev_at ^= 1;  // the copy of out.angles_deg
        return;
      }
    }
    for (std::size_t i = 0; i < kAngleCount; ++i) {
      Vec3& v = out.angles_deg[i];
      if (both.test(i)) v = continuous_angle_deg(static_cast<Angle>(i), v, prev_angles[i]);
      if (out.angle_valid.test(i)) prev_angles[i] = v;
    }
    prev_valid |= out.angle_valid;
  }

  // The calibration's head offset and policies follow the configured policies.
  void apply_policies() {
    if (!calibration) return;
    calibration->config.head_offset = config.head_offset;
    calibration->config.progression = config.progression;
    calibration->config.limits = config.limits;
    const auto mode = config.head_offset.mode;
    calibration->head_offset_rad =
        mode == HeadOffsetPolicy::Mode::Given ? config.head_offset.given_rad : computed_head_offset;
    calibration->head_offset_applied = mode != HeadOffsetPolicy::Mode::Off;
  }
};

Pipeline::Pipeline(SubjectConfig config) : impl_(std::make_unique<Impl>()) {
  impl_->config = config;
  impl_->refresh_fixed();
}
Pipeline::~Pipeline() = default;
Pipeline::Pipeline(Pipeline&&) noexcept = default;
Pipeline& Pipeline::operator=(Pipeline&&) noexcept = default;

void Pipeline::configure(const SubjectConfig& config) {
  impl_->config = config;
  impl_->apply_policies();
  impl_->refresh_fixed();
}

const SubjectConfig& Pipeline::config() const { return impl_->config; }
State Pipeline::state() const { return impl_->state; }

void Pipeline::start_calibration() {
  impl_->calibration.reset();
  impl_->clear_collection();
  impl_->cal_facing.reserve(kMaxCalibrationFrames);
  impl_->state = State::Calibrating;
  impl_->refresh_fixed();
  impl_->new_sequence();
}

Result<Calibration> Pipeline::lock(bool force) { return impl_->lock(force); }

void Pipeline::reset() {
  impl_->calibration.reset();
  impl_->offline_progression.reset();
  impl_->clear_collection();
  impl_->state = State::Uncalibrated;
  impl_->refresh_fixed();
  impl_->new_sequence();
}

Status check_importable(const Calibration& c) {
  if (c.head_offset_rad && !head_offset_in_range(*c.head_offset_rad)) {
    return Status::Error("calibration: head offset is not a finite angle in [-pi, pi]");
  }
  for (std::size_t i = 0; i < kMeasureCount; ++i) {
    const auto v = c.config.measurements.mm[i];
    if (v && (!std::isfinite(*v) || *v < 0)) {
      return Status::Error("calibration: measurement " +
                           std::string(name(static_cast<Measure>(i))) +
                           " is negative or not finite");
    }
  }
  if (c.frames_used < 0) return Status::Error("calibration: negative frame count");
  if (auto e = cluster_shapes_error(c.cluster_shapes); !e.empty()) {
    return Status::Error("calibration: " + e);
  }
  return Status::Ok();
}

Status Pipeline::import_calibration(const Calibration& c) {
  if (Status st = check_importable(c); !st.ok()) return st;
  impl_->config = c.config;
  impl_->calibration = c;
  impl_->computed_head_offset = c.head_offset_rad;
  impl_->clear_collection();
  impl_->state = State::Tracking;
  impl_->refresh_fixed();
  impl_->new_sequence();
  return Status::Ok();
}

const std::optional<Calibration>& Pipeline::calibration() const { return impl_->calibration; }

std::optional<Axis> Pipeline::progression() const { return impl_->progression_now(); }

void Pipeline::set_offline_progression(std::optional<Axis> axis) {
  impl_->offline_progression = axis;
}

FrameOutcome Pipeline::process(const MarkerFrame& in, Kinematics& out) {
  Impl& s = *impl_;
  FrameOutcome o;
  ++s.counters.frames_in;
  if (!s.sequence(in, o)) return o;
  s.track_progression(in);
  if (s.state == State::Calibrating) s.collect(in);
  compute_kinematics(in, s.fixed, s.params(), out);
  ++s.counters.frames_processed;
  for (auto absent = ~in.present.to_ulong() & ((1ul << kMarkerCount) - 1); absent;
       absent &= absent - 1) {
    ++s.counters.occlusions[static_cast<std::size_t>(__builtin_ctzl(absent))];
  }
  o.processed = true;
  o.progression_changed = out.progression != s.last_progression;
  s.last_progression = out.progression;
  s.continue_angles(out, o.progression_changed);
  return o;
}

const PipelineCounters& Pipeline::counters() const { return impl_->counters; }

void Pipeline::set_max_frame_jump(std::int64_t frames) {
  impl_->max_frame_jump = std::max<std::int64_t>(1, frames);
}

}  // namespace pigstream::core
