// write_synthetic_c3d (synthetic.hpp): a synthetic take streamed into a C3D file.
#include "pigstream/clients/c3d_file.hpp"
#include "pigstream/clients/synthetic.hpp"
#include "pigstream/protocol/c3d_write.hpp"

#include <utility>
#include <vector>

namespace pigstream::clients {

core::Status write_synthetic_c3d(const std::string& path, const SyntheticSubject& subject,
                                 SyntheticTake take, std::size_t frames) {
  protocol::C3dLayout layout;
  layout.rate_hz = subject.options().rate_hz;
  layout.first_frame = 1;
  for (std::size_t m = 0; m < core::kMarkerCount; ++m)
    layout.labels.emplace_back(core::name(static_cast<core::Marker>(m)));
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    const auto measure = static_cast<core::Measure>(i);
    if (auto v = subject.options().measurements.get(measure))
      layout.processing.emplace_back(std::string(core::name(measure)), *v);
  }
  auto sink = C3dFileSink::create(path);
  if (!sink) return sink.status();
  auto writer = protocol::C3dStreamWriter::open(layout, **sink);
  if (!writer) return writer.status();
  std::vector<protocol::C3dPoint> row(core::kMarkerCount);
  const std::size_t static_count = subject.static_frame_count();
  for (std::size_t i = 0; i < frames; ++i) {
    const SyntheticPose pose = take == SyntheticTake::Static
                                   ? subject.static_pose(static_count ? i % static_count : 0)
                                   : subject.trial_pose(i);
    const core::MarkerFrame f = subject.markers(pose);
    for (std::size_t m = 0; m < core::kMarkerCount; ++m) {
      const auto marker = static_cast<core::Marker>(m);
      const core::Vec3& p = f.at(marker);
      row[m] = {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()),
                f.has(marker)};
    }
    if (core::Status st = writer->add_frame(row); !st.ok()) return st;
  }
  if (core::Status st = writer->finish(); !st.ok()) return st;
  return (*sink)->close();
}

}  // namespace pigstream::clients
