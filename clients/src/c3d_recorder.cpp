#include "pigstream/clients/c3d_recorder.hpp"

#include "pigstream/protocol/c3d_results.hpp"

#include <spdlog/spdlog.h>

#include <cmath>

namespace pigstream::clients {

using core::Status;

namespace {

constexpr double kPlaceholderRateHz = 100;

// A learnt rate, snapped to a whole number of Hz when within 0.5% of one (camera rates are).
double snap_rate(double r) {
  const double whole = std::round(r);
  return whole > 0 && std::abs(r - whole) <= 0.005 * whole ? whole : r;
}

}  // namespace

core::Result<std::unique_ptr<C3dRecorder>> C3dRecorder::create(Options options) {
  auto sink = C3dFileSink::create(options.path);
  if (!sink) return sink.status();
  return std::unique_ptr<C3dRecorder>(new C3dRecorder(std::move(options), std::move(*sink)));
}

bool C3dRecorder::adopt(const std::string& subject) {
  if (subject_.empty() && !writer_) {
    subject_ = subject;
    spdlog::info("C3D: recording subject {} to {}", subject_, options_.path);
    if (auto it = candidates_.find(subject_); it != candidates_.end()) calibration_ = it->second;
    candidates_.clear();
  }
  if (subject == subject_) return true;
  if (counters_.other_subject++ == 0) {
    spdlog::warn("C3D: {} holds subject {} only; ignoring {} (and any other)", options_.path,
                 subject_, subject);
  }
  return false;
}

std::optional<double> C3dRecorder::rate_hz() const {
  if (options_.rate_hz) return options_.rate_hz;
  if (first_time_ && last_time_) {
    const double df = static_cast<double>(last_time_->first - first_time_->first);
    const double dt = last_time_->second - first_time_->second;
    if (df >= 1 && dt > 0) return snap_rate(df / dt);
  }
  if (first_seen_ && last_seen_) {
    const double df = static_cast<double>(last_seen_->first - first_seen_->first);
    const double dt =
        std::chrono::duration<double>(last_seen_->second - first_seen_->second).count();
    if (df >= 10 && dt >= 1.0) return snap_rate(df / dt);
  }
  return earlier_rate_hz_;
}

void C3dRecorder::learn_rate(std::int64_t frame, std::optional<double> time,
                             Clock::time_point now) {
  if (time && std::isfinite(*time)) {
    if (!first_time_) first_time_.emplace(frame, *time);
    if (frame > first_time_->first) last_time_.emplace(frame, *time);
  }
  if (!first_seen_) first_seen_.emplace(frame, now);
  if (frame > first_seen_->first) last_seen_.emplace(frame, now);
}

template <class Set>
Status C3dRecorder::take(const std::string& subject, std::int64_t frame, std::optional<double> time,
                         Clock::time_point now, Set&& set) {
  if (finished_ || !adopt(subject)) return Status::Ok();
  auto accepted = accept(frame);
  if (!accepted || !*accepted) return accepted.status();
  learn_rate(frame, time, now);
  set(pending_[frame]);
  return after_insert(frame);
}

Status C3dRecorder::markers(const protocol::MarkerMessage& m, Clock::time_point now) {
  return take(m.subject, m.frame.frame, m.frame.time, now,
              [&](Pending& p) { p.markers = m.frame; });
}

Status C3dRecorder::kinematics(const protocol::KinematicsMessage& k, Clock::time_point now) {
  return take(k.subject, k.kinematics.frame, k.kinematics.time, now,
              [&](Pending& p) { p.kinematics = k.kinematics; });
}

void C3dRecorder::calibration(const std::string& subject, const core::Measurements& m,
                              std::optional<double> head_offset_rad, bool head_offset_applied) {
  if (finished_) return;
  const Calibration c{m, head_offset_rad, head_offset_applied};
  if (subject_.empty()) {
    if (candidates_.size() < 64 || candidates_.count(subject)) candidates_[subject] = c;
    return;
  }
  if (subject != subject_) return;
  calibration_ = c;
  if (writer_) writer_->set_processing(processing());
}

core::Result<bool> C3dRecorder::accept(std::int64_t frame) {
  if (!next_frame_ || frame >= *next_frame_) return true;
  if (frame >= *next_frame_ - kPairWindow) {
    ++counters_.late;
    return false;
  }
  // The source went back: a new take. Write what waits, then go on from this frame.
  if (Status st = emit_pending(); !st.ok()) return st;
  if (!earlier_rate_hz_) earlier_rate_hz_ = rate_hz();
  first_time_.reset();
  last_time_.reset();
  first_seen_.reset();
  last_seen_.reset();
  spdlog::info("C3D: frame {} after {}: a new sequence, appended to {}", frame, *next_frame_ - 1,
               options_.path);
  ++counters_.sequences;
  next_frame_ = frame;
  return true;
}

Status C3dRecorder::after_insert(std::int64_t frame) {
  // Frames are written in order: the oldest waiting one once it is whole, or once it has
  // waited kPairWindow frames for its other half.
  while (!pending_.empty()) {
    auto it = pending_.begin();
    const bool whole = it->second.markers && it->second.kinematics;
    if (!whole && it->first > frame - kPairWindow) break;
    const Pending p = std::move(it->second);
    const std::int64_t f = it->first;
    pending_.erase(it);
    if (Status st = emit(f, p); !st.ok()) return st;
  }
  return Status::Ok();
}

std::vector<std::pair<std::string, double>> C3dRecorder::processing() const {
  protocol::ResultsC3dSpec spec;
  spec.measurements = calibration_.measurements;
  spec.head_offset_rad = calibration_.head_offset_rad;
  spec.head_offset_applied = calibration_.head_offset_applied;
  return protocol::results_layout(spec).processing;
}

Status C3dRecorder::open_writer(std::int64_t first_frame) {
  protocol::ResultsC3dSpec spec;
  spec.subject = subject_;
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    spec.marker_labels.emplace_back(core::name(static_cast<core::Marker>(i)));
  }
  spec.rate_hz = rate_hz().value_or(kPlaceholderRateHz);
  spec.first_frame = first_frame;
  spec.version = options_.version;
  // Room for every measurement and the head offset, however late the calibration comes.
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    spec.measurements.set(static_cast<core::Measure>(i), 1.0);
  }
  spec.head_offset_rad = 0.0;
  protocol::C3dLayout layout = protocol::results_layout(spec);
  auto full = protocol::encode_c3d_head(layout, 0);
  if (!full) return full.status();
  layout.min_parameter_blocks = full->size() / 512 - 1;
  layout.processing = processing();
  auto w = protocol::C3dStreamWriter::open(std::move(layout), *sink_);
  if (!w) return w.status();
  writer_.emplace(std::move(*w));
  return Status::Ok();
}

Status C3dRecorder::emit(std::int64_t frame, const Pending& p) {
  if (frame < 0 || frame > protocol::kMaxC3dFirstFrame) {
    ++counters_.late;  // not a C3D frame number
    return Status::Ok();
  }
  if (!writer_) {
    if (Status st = open_writer(frame); !st.ok()) return st;
    next_frame_ = frame;
  }
  const std::size_t npoints = writer_->layout().labels.size();
  if (frame > *next_frame_) {
    const std::int64_t gap = frame - *next_frame_;
    if (gap <= kMaxFilledGap) {
      row_.assign(npoints, protocol::C3dPoint{});
      for (std::int64_t i = 0; i < gap; ++i) {
        if (Status st = writer_->add_frame(row_); !st.ok()) return st;
        ++counters_.frames;
        ++counters_.filled;
      }
    } else {
      spdlog::warn("C3D: frame {} follows {}; the C3D goes on without the gap", frame,
                   *next_frame_ - 1);
    }
  }
  markers_row_.assign(core::kMarkerCount, protocol::C3dPoint{});
  if (p.markers) {
    for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
      const core::Vec3& v = p.markers->p_lab[i];
      markers_row_[i] = {static_cast<float>(v.x()), static_cast<float>(v.y()),
                         static_cast<float>(v.z()), p.markers->present.test(i)};
    }
  }
  protocol::results_points(markers_row_, p.kinematics ? &*p.kinematics : nullptr, row_);
  if (Status st = writer_->add_frame(row_); !st.ok()) return st;
  ++counters_.frames;
  next_frame_ = frame + 1;
  return Status::Ok();
}

Status C3dRecorder::checkpoint() {
  if (!writer_ || finished_) return Status::Ok();
  if (!options_.rate_hz) {
    if (auto r = rate_hz()) writer_->set_rate_hz(*r);
  }
  return writer_->checkpoint();
}

Status C3dRecorder::emit_pending() {
  while (!pending_.empty()) {
    auto it = pending_.begin();
    const Pending p = std::move(it->second);
    const std::int64_t f = it->first;
    pending_.erase(it);
    if (Status st = emit(f, p); !st.ok()) return st;
  }
  return Status::Ok();
}

Status C3dRecorder::flush() {
  if (finished_) return Status::Ok();
  if (Status st = emit_pending(); !st.ok()) return st;
  return checkpoint();
}

Status C3dRecorder::finish() {
  if (finished_) return Status::Ok();
  Status st = emit_pending();
  if (st.ok() && !writer_) st = open_writer(1);  // nothing recorded: a valid empty file
  if (st.ok()) st = checkpoint();
  if (st.ok()) st = writer_->finish();
  finished_ = true;
  const Status closed = sink_->close();
  if (st.ok() && !rate_hz()) {
    spdlog::warn("C3D: {}: the stream's rate is unknown; wrote {} Hz (give --c3d-rate)",
                 options_.path, kPlaceholderRateHz);
  }
  return st.ok() ? closed : st;
}

}  // namespace pigstream::clients
