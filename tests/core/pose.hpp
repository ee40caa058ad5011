// A synthetic upper-body marker frame with hand-derivable joint centres (tests/core,
// tests/bench): thorax axes = lab axes, arms hanging with the forearms pointing forward,
// head pitched, pelvis tilted. The right side mirrors the left (y -> -y).
// Measurements: ShoulderOffset 50, ElbowWidth 66, WristWidth 46, HandThickness 26, md 14,
// so the shoulder/elbow/wrist/hand offsets are 57, 40, 30, 20 mm.
#pragma once

#include "pigstream/core/types.hpp"

namespace pigstream::testpose {

using core::Marker;
using core::Measure;
using core::Vec3;

inline Vec3 mirror(const Vec3& p) { return {p.x(), -p.y(), p.z()}; }

// Known points of the left side (see model_test.cpp for the derivations).
inline const Vec3 kThoraxOrigin{-7, 0, 1500};
inline const Vec3 kLSJC{-7, 60.8, 1454.4};  // 57-76-95 triangle below LSHO
inline const Vec3 kLEJC{-7, 60.8, 1154.4};  // 300 mm below the SJC

inline core::Measurements measurements() {
  core::Measurements m;
  m.set(Measure::LShoulderOffset, 50);
  m.set(Measure::RShoulderOffset, 50);
  m.set(Measure::LElbowWidth, 66);
  m.set(Measure::RElbowWidth, 66);
  m.set(Measure::LWristWidth, 46);
  m.set(Measure::RWristWidth, 46);
  m.set(Measure::LHandThickness, 26);
  m.set(Measure::RHandThickness, 26);
  return m;
}

inline core::MarkerFrame frame(std::int64_t number = 1) {
  core::MarkerFrame f;
  f.frame = number;
  f.set(Marker::C7, {-100, 0, 1500});
  f.set(Marker::T10, {-100, 0, 1300});
  f.set(Marker::CLAV, {0, 0, 1500});
  f.set(Marker::STRN, {0, 0, 1300});
  f.set(Marker::RBAK, {-100, -60, 1400});
  f.set(Marker::LFHD, {50, 80, 1700});
  f.set(Marker::RFHD, {50, -80, 1700});
  f.set(Marker::LBHD, {-100, 70, 1720});
  f.set(Marker::RBHD, {-100, -70, 1720});
  const Vec3 lsho{-7, 95, 1500};
  const Vec3 lelb = kLEJC + Vec3(0, 40, 0);
  const Vec3 lwri = lelb + Vec3(250, 0, 0);
  const Vec3 lwra = lwri + Vec3(0, 0, 25);
  const Vec3 lwrb = lwri - Vec3(0, 0, 25);
  const Vec3 lfin = lwri + Vec3(90, 0, -10);
  f.set(Marker::LSHO, lsho);
  f.set(Marker::LELB, lelb);
  f.set(Marker::LWRA, lwra);
  f.set(Marker::LWRB, lwrb);
  f.set(Marker::LFIN, lfin);
  f.set(Marker::RSHO, mirror(lsho));
  f.set(Marker::RELB, mirror(lelb));
  f.set(Marker::RWRA, mirror(lwra));
  f.set(Marker::RWRB, mirror(lwrb));
  f.set(Marker::RFIN, mirror(lfin));
  f.set(Marker::LASI, {50, 120, 1000});
  f.set(Marker::RASI, {50, -120, 1000});
  f.set(Marker::SACR, {-150, 0, 1020});
  return f;
}

// The same frame moved rigidly: p -> R p + t.
inline core::MarkerFrame moved(const core::MarkerFrame& in, const core::Mat3& R, const Vec3& t) {
  core::MarkerFrame out = in;
  for (auto& p : out.p_lab) p = R * p + t;
  return out;
}

}  // namespace pigstream::testpose
