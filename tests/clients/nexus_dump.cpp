// nexus_dump NEXUS.c3d [SUBJECT]: Nexus's own outputs in a Nexus-processed C3D, read with
// pigstream's reader and written to stdout as pigstream kinematics JSON Lines (one line per
// frame), so that pigcheck.py can compare them with a C3D pigstream wrote. Nexus's bones are
// turned into pigstream's segment frames by the relations of core/nexus.hpp (the inverse of
// what the C3D writer applies); joints are CLO/HUO/RAO; angles are the ...Angles points.
#include "pigstream/core/nexus.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/messages.hpp"

#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <optional>
#include <string>

using namespace pigstream;

namespace {

struct Reader {
  const protocol::C3dFile& f;
  std::optional<core::Vec3> at(std::size_t frame, const std::string& label) const {
    const auto i = f.point_index(label);
    if (!i) return std::nullopt;
    const std::size_t idx = frame * f.point_count() + *i;
    if (!f.valid[idx]) return std::nullopt;
    return core::Vec3(f.xyz[idx * 3], f.xyz[idx * 3 + 1], f.xyz[idx * 3 + 2]);
  }
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: nexus_dump NEXUS.c3d [SUBJECT] > nexus.jsonl\n";
    return 2;
  }
  std::ifstream in(argv[1], std::ios::binary);
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                        std::istreambuf_iterator<char>());
  auto file = protocol::parse_c3d(bytes);
  if (!file) {
    std::cerr << "nexus_dump: " << argv[1] << ": " << file.status().message() << "\n";
    return 1;
  }
  const std::string subject = argc > 2 ? argv[2] : "nexus";
  const Reader r{*file};
  constexpr std::pair<core::Joint, const char*> kJoints[] = {
      {core::Joint::LSJC, "LCLO"}, {core::Joint::RSJC, "RCLO"}, {core::Joint::LEJC, "LHUO"},
      {core::Joint::REJC, "RHUO"}, {core::Joint::LWJC, "LRAO"}, {core::Joint::RWJC, "RRAO"}};
  std::string line;
  for (std::size_t fr = 0; fr < file->frame_count; ++fr) {
    core::Kinematics k;
    k.frame = file->first_frame + static_cast<std::int64_t>(fr);
    k.state = core::State::Tracking;
    for (auto [j, label] : kJoints) {
      if (auto p = r.at(fr, label)) {
        k.joints[static_cast<std::size_t>(j)] = *p;
        k.joint_valid.set(static_cast<std::size_t>(j));
      }
    }
    for (std::size_t si = 0; si < core::kSegmentCount; ++si) {
      const auto s = static_cast<core::Segment>(si);
      if (s == core::Segment::Pelvis) continue;
      const std::string code(core::nexus::bone_code(s));
      const auto O = r.at(fr, code + "O"), A = r.at(fr, code + "A"), L = r.at(fr, code + "L"),
                 P = r.at(fr, code + "P");
      if (!(O && A && L && P)) continue;
      core::Mat3 R_lab_bone;
      R_lab_bone << (*A - *O).normalized(), (*L - *O).normalized(), (*P - *O).normalized();
      core::SegmentPose pose;
      pose.R_lab_segment = core::nexus::R_lab_segment_from_bone(s, R_lab_bone);
      if (s == core::Segment::Head) {
        const auto lf = r.at(fr, "LFHD"), rf = r.at(fr, "RFHD");
        if (!(lf && rf)) continue;
        pose.origin = core::nexus::head_origin(*lf, *rf);
      } else if (s == core::Segment::LHand || s == core::Segment::RHand) {
        const auto wjc = r.at(fr, s == core::Segment::LHand ? "LRAO" : "RRAO");
        if (!wjc) continue;
        pose.origin = core::nexus::hand_origin_from_bone(*O, *wjc);
      } else {
        pose.origin = *O;
      }
      k.segments[si] = pose;
      k.segment_valid.set(si);
    }
    for (std::size_t ai = 0; ai < core::kAngleCount; ++ai) {
      if (auto v = r.at(fr, std::string(core::name(static_cast<core::Angle>(ai))))) {
        k.angles_deg[ai] = *v;
        k.angle_valid.set(ai);
      }
    }
    line.clear();
    protocol::encode_kinematics(subject, k, std::nullopt, protocol::PartsFilter{}, line);
    line.push_back('\n');
    std::fwrite(line.data(), 1, line.size(), stdout);
  }
  return std::fflush(stdout) == 0 ? 0 : 1;
}
