// Test support: sample values shared by the protocol tests.
#pragma once

#include "pigstream/core/types.hpp"

namespace pigstream::testing {

// A kinematics frame with every output valid and distinct values.
inline core::Kinematics full_kinematics() {
  core::Kinematics k;
  k.frame = 695;
  k.time = 5.791666666666667;
  k.state = core::State::Tracking;
  k.progression = core::Axis::NegX;
  for (std::size_t i = 0; i < core::kJointCount; ++i) {
    k.joints[i] = core::Vec3(100.0 + static_cast<double>(i), -2.5, 0.1);
    k.joint_valid.set(i);
  }
  for (std::size_t i = 0; i < core::kSegmentCount; ++i) {
    k.segments[i].origin = core::Vec3(static_cast<double>(i), 1.0 / 3.0, 1500.0);
    core::Mat3 R;
    R << 0.0, -1.0, 0.0,  //
        1.0, 0.0, 0.0,    //
        0.0, 0.0, 1.0;    // X axis = lab +Y, Y axis = lab -X, Z axis = lab Z
    k.segments[i].R_lab_segment = R;
    k.segment_valid.set(i);
  }
  for (std::size_t i = 0; i < core::kAngleCount; ++i) {
    k.angles_deg[i] = core::Vec3(static_cast<double>(i) + 0.125, -90.0, 179.99);
    k.angle_valid.set(i);
  }
  return k;
}

}  // namespace pigstream::testing
