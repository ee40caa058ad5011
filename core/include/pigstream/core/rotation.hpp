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

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kDegPerRad = 180.0 / kPi;

// atan2 for the hot path: same quadrants and signed zeros as std::atan2, within 2e-16 rad
// of it (tests/core/rotation_test.cpp), without libm's call and error handling.
// Rational approximation of atan on [0, 1] (Cephes atan.c coefficients).
[[gnu::always_inline]] inline double fast_atan2(double y, double x) {
  constexpr double kPio2 = 1.57079632679489661923, kPio4 = 0.78539816339744830962;
  constexpr double kMoreBits = 6.123233995736765886130e-17;  // pi/2 - kPio2
  const double ax = std::abs(x), ay = std::abs(y);
  if (ax == 0.0 && ay == 0.0) return std::signbit(x) ? std::copysign(kPi, y) : y;
  const bool swap = ay > ax;
  const double num = swap ? ax : ay, den = swap ? ay : ax;  // atan(num / den) in [0, pi/4]
  double t, base = 0.0, more = 0.0;
  if (num > 0.66 * den) {  // reduce about pi/4: (t - 1) / (t + 1) with t = num / den
    base = kPio4;
    more = 0.5 * kMoreBits;
    t = (num - den) / (num + den);
  } else {
    t = num / den;
  }
  const double z = t * t;
  const double p = (((-8.750608600031904122785e-1 * z - 1.615753718733365076637e1) * z -
                     7.500855792314704667340e1) *
                        z -
                    1.228866684490136173410e2) *
                       z -
                   6.485021904942025371773e1;
  const double q = ((((z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2) * z +
                     4.328810604912902668951e2) *
                        z +
                    4.853903996359136964868e2) *
                       z +
                   1.945506571482613964425e2;
  double r = base + (t * (z * p / q) + t + more);
  if (swap) r = (kPio2 - r) + kMoreBits;
  if (std::signbit(x)) r = (kPio2 - r) + kMoreBits + kPio2;
  return std::copysign(r, y);
}

// The decompositions read R through R(i, j) only, so `M` may be a Mat3 or a lazy view
// such as RelativeRotation (no full product computed).

// Angles (alpha, beta, gamma) with R = Rx(alpha) * Ry(beta) * Rz(gamma).
template <class M>
[[gnu::always_inline]] inline Vec3 cardan_xyz(const M& R) {
  return {fast_atan2(-R(1, 2), R(2, 2)), std::asin(std::clamp(R(0, 2), -1.0, 1.0)),
          fast_atan2(-R(0, 1), R(0, 0))};
}
// Angles (alpha, beta, gamma) with R = Ry(alpha) * Rx(beta) * Rz(gamma).
template <class M>
[[gnu::always_inline]] inline Vec3 cardan_yxz(const M& R) {
  return {fast_atan2(R(0, 2), R(2, 2)), std::asin(std::clamp(-R(1, 2), -1.0, 1.0)),
          fast_atan2(R(1, 0), R(1, 1))};
}
// Angles (alpha, beta, gamma) with R = Rz(alpha) * Rx(beta) * Ry(gamma).
template <class M>
[[gnu::always_inline]] inline Vec3 cardan_zxy(const M& R) {
  return {fast_atan2(-R(0, 1), R(1, 1)), std::asin(std::clamp(R(2, 1), -1.0, 1.0)),
          fast_atan2(-R(2, 0), R(2, 2))};
}

// R_a_b = R_lab_a^T * R_lab_b (frame b relative to frame a), element by element on demand.
struct RelativeRotation {
  const Mat3& R_lab_a;
  const Mat3& R_lab_b;
  double operator()(int i, int j) const { return R_lab_a.col(i).dot(R_lab_b.col(j)); }
};

inline Mat3 rotation_cardan_xyz(const Vec3& a) {
  return rotation_x(a.x()) * rotation_y(a.y()) * rotation_z(a.z());
}
inline Mat3 rotation_cardan_yxz(const Vec3& a) {
  return rotation_y(a.x()) * rotation_x(a.y()) * rotation_z(a.z());
}
inline Mat3 rotation_cardan_zxy(const Vec3& a) {
  return rotation_z(a.x()) * rotation_x(a.y()) * rotation_y(a.z());
}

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
