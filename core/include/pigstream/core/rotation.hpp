// Rotations and Cardan (Tait-Bryan) angles used by the model, as pure inline functions.
// Convention: R = R_a(alpha) * R_b(beta) * R_c(gamma) for the intrinsic sequence "abc";
// angles in radians; beta is taken from an arcsine, so beta is in [-pi/2, pi/2] and
// alpha, gamma in (-pi, pi]. Stateless, thread-safe, no allocation.
#pragma once

#include "pigstream/core/types.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>

namespace pigstream::core {

inline Mat3 rotation_x(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 R;
  R << 1, 0, 0, 0, c, -s, 0, s, c;
  return R;
}
inline Mat3 rotation_y(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 R;
  R << c, 0, s, 0, 1, 0, -s, 0, c;
  return R;
}
inline Mat3 rotation_z(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Mat3 R;
  R << c, -s, 0, s, c, 0, 0, 0, 1;
  return R;
}

// Angles (alpha, beta, gamma) with R = Rx(alpha) * Ry(beta) * Rz(gamma).
inline Vec3 cardan_xyz(const Mat3& R) {
  const double beta = std::asin(std::clamp(R(0, 2), -1.0, 1.0));
  return {std::atan2(-R(1, 2), R(2, 2)), beta, std::atan2(-R(0, 1), R(0, 0))};
}
// Angles (alpha, beta, gamma) with R = Ry(alpha) * Rx(beta) * Rz(gamma).
inline Vec3 cardan_yxz(const Mat3& R) {
  const double beta = std::asin(std::clamp(-R(1, 2), -1.0, 1.0));
  return {std::atan2(R(0, 2), R(2, 2)), beta, std::atan2(R(1, 0), R(1, 1))};
}
// Angles (alpha, beta, gamma) with R = Rz(alpha) * Rx(beta) * Ry(gamma).
inline Vec3 cardan_zxy(const Mat3& R) {
  const double beta = std::asin(std::clamp(R(2, 1), -1.0, 1.0));
  return {std::atan2(-R(0, 1), R(1, 1)), beta, std::atan2(-R(2, 0), R(2, 2))};
}

inline Mat3 rotation_cardan_xyz(const Vec3& a) {
  return rotation_x(a.x()) * rotation_y(a.y()) * rotation_z(a.z());
}
inline Mat3 rotation_cardan_yxz(const Vec3& a) {
  return rotation_y(a.x()) * rotation_x(a.y()) * rotation_z(a.z());
}
inline Mat3 rotation_cardan_zxy(const Vec3& a) {
  return rotation_z(a.x()) * rotation_x(a.y()) * rotation_y(a.z());
}

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kDegPerRad = 180.0 / kPi;

// Wraps degrees to (-180, 180].
inline double wrap_deg(double d) {
  if (d > -180.0 && d <= 180.0) return d;
  if (d > 180.0 && d <= 540.0) return d - 360.0;  // one turn off: no fmod on the hot path
  if (d <= -180.0 && d > -540.0) return d + 360.0;
  double w = std::fmod(d + 180.0, 360.0);
  if (w < 0) w += 360.0;
  w -= 180.0;
  return w == -180.0 ? 180.0 : w;
}

}  // namespace pigstream::core
