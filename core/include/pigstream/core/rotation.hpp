// Rotations and Cardan (Tait-Bryan) angles used by the model, as pure inline functions.
// Convention: R = R_a(alpha) * R_b(beta) * R_c(gamma) for the intrinsic sequence "abc";
// angles in radians; beta is taken from an arcsine, so beta is in [-pi/2, pi/2] and
// alpha, gamma in (-pi, pi]. Stateless, thread-safe, no allocation.
#pragma once

#include "pigstream/core/types.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstddef>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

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
// Rational approximation of atan on [0, 1] (Cephes atan.c coefficients): atan(t) =
// t + t z P(z) / Q(z), z = t^2, P and Q by Horner from the highest power (Q's is 1).
namespace atan2_detail {
inline constexpr double kPio2 = 1.57079632679489661923, kPio4 = 0.78539816339744830962;
inline constexpr double kMoreBits = 6.123233995736765886130e-17;  // pi/2 - kPio2
inline constexpr double kP[5] = {-8.750608600031904122785e-1, -1.615753718733365076637e1,
                                 -7.500855792314704667340e1, -1.228866684490136173410e2,
                                 -6.485021904942025371773e1};
inline constexpr double kQ[5] = {2.485846490142306297962e1, 1.650270098316988542046e2,
                                 4.328810604912902668951e2, 4.853903996359136964868e2,
                                 1.945506571482613964425e2};
}  // namespace atan2_detail

[[gnu::always_inline]] inline double fast_atan2(double y, double x) {
  using namespace atan2_detail;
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
  const double p = (((kP[0] * z + kP[1]) * z + kP[2]) * z + kP[3]) * z + kP[4];
  const double q = ((((z + kQ[0]) * z + kQ[1]) * z + kQ[2]) * z + kQ[3]) * z + kQ[4];
  double r = base + (t * (z * p / q) + t + more);
  if (swap) r = (kPio2 - r) + kMoreBits;
  if (std::signbit(x)) r = (kPio2 - r) + kMoreBits + kPio2;
  return std::copysign(r, y);
}

// out[i] = fast_atan2(y[i], x[i]) for i < N (N even), bit for bit: the same IEEE operations
// per lane, two lanes per SSE2 instruction, the loop branch-free (both reductions are
// evaluated and selected). Independent pairs overlap in the CPU, so a batch costs little
// more than one. A lane whose larger magnitude is zero (both inputs zero, or a NaN beside a zero)
// is left to fast_atan2 itself: when any lane is one, the whole batch is redone one by one (rare:
// exactly zero rotation-matrix elements), so the packed loop needs no zero cases.
template <std::size_t N>
[[gnu::always_inline]] inline void fast_atan2_batch(const double (&y)[N], const double (&x)[N],
                                                    double (&out)[N]) {
  static_assert(N % 2 == 0, "pairs");
#if defined(__SSE2__)
  using namespace atan2_detail;
  const __m128d sign = _mm_set1_pd(-0.0), zero = _mm_setzero_pd();
  const auto select = [](__m128d mask, __m128d a, __m128d b) {  // mask ? a : b
    return _mm_or_pd(_mm_and_pd(mask, a), _mm_andnot_pd(mask, b));
  };
  const auto c = [](double v) { return _mm_set1_pd(v); };
  __m128d zero_den = zero;
  for (std::size_t i = 0; i < N; i += 2) {
    const __m128d vy = _mm_loadu_pd(y + i), vx = _mm_loadu_pd(x + i);
    const __m128d ax = _mm_andnot_pd(sign, vx), ay = _mm_andnot_pd(sign, vy);
    const __m128d swap = _mm_cmpgt_pd(ay, ax);
    // num = swap ? ax : ay, den = swap ? ay : ax: minpd(a, b) is a < b ? a : b and maxpd(a,
    // b) is a > b ? a : b, the same comparison as swap's (NaN included).
    const __m128d num = _mm_min_pd(ax, ay), den = _mm_max_pd(ay, ax);
    zero_den = _mm_or_pd(zero_den, _mm_cmpeq_pd(den, zero));
    const __m128d reduce = _mm_cmpgt_pd(num, _mm_mul_pd(c(0.66), den));
    // reduce ? (num - den) / (num + den) : num / den. Where reduce is false the masked
    // operand is +0, and num - (+0) is num, den + (+0) is den, for every num, den >= +0 or
    // NaN; where it is true both are finite, so den + num is num + den.
    const __m128d t = _mm_div_pd(_mm_sub_pd(num, _mm_and_pd(reduce, den)),
                                 _mm_add_pd(den, _mm_and_pd(reduce, num)));
    const __m128d base = _mm_and_pd(reduce, c(kPio4)),
                  more = _mm_and_pd(reduce, c(0.5 * kMoreBits));
    const __m128d z = _mm_mul_pd(t, t);
    __m128d p = _mm_add_pd(_mm_mul_pd(c(kP[0]), z), c(kP[1]));
    p = _mm_add_pd(_mm_mul_pd(p, z), c(kP[2]));
    p = _mm_add_pd(_mm_mul_pd(p, z), c(kP[3]));
    p = _mm_add_pd(_mm_mul_pd(p, z), c(kP[4]));
    __m128d q = _mm_add_pd(z, c(kQ[0]));
    q = _mm_add_pd(_mm_mul_pd(q, z), c(kQ[1]));
    q = _mm_add_pd(_mm_mul_pd(q, z), c(kQ[2]));
    q = _mm_add_pd(_mm_mul_pd(q, z), c(kQ[3]));
    q = _mm_add_pd(_mm_mul_pd(q, z), c(kQ[4]));
    const __m128d tail = _mm_div_pd(_mm_mul_pd(z, p), q);
    __m128d r = _mm_add_pd(base, _mm_add_pd(_mm_add_pd(_mm_mul_pd(t, tail), t), more));
    r = select(swap, _mm_add_pd(_mm_sub_pd(c(kPio2), r), c(kMoreBits)), r);
    // x's sign bit, widened to a lane mask (SSE2 has no 64-bit arithmetic shift).
    const __m128d negative_x = _mm_castsi128_pd(
        _mm_shuffle_epi32(_mm_srai_epi32(_mm_castpd_si128(vx), 31), _MM_SHUFFLE(3, 3, 1, 1)));
    r = select(negative_x, _mm_add_pd(_mm_add_pd(_mm_sub_pd(c(kPio2), r), c(kMoreBits)), c(kPio2)),
               r);
    _mm_storeu_pd(out + i, _mm_or_pd(_mm_andnot_pd(sign, r), _mm_and_pd(sign, vy)));  // copysign
  }
  if (_mm_movemask_pd(zero_den) != 0) {
    for (std::size_t i = 0; i < N; ++i) out[i] = fast_atan2(y[i], x[i]);
  }
#else
  for (std::size_t i = 0; i < N; ++i) out[i] = fast_atan2(y[i], x[i]);
#endif
}

// The decompositions read R through R(i, j) only, so `M` may be a Mat3 or a lazy view
// such as RelativeRotation (no full product computed).

// What one decomposition reads of R: alpha = atan2(y_alpha, x_alpha), beta =
// asin(s_beta) (clamped to [-1, 1]), gamma = atan2(y_gamma, x_gamma). The model gathers
// these for every angle of a frame and solves them in one batch (fast_atan2_batch).
struct CardanInputs {
  double y_alpha, x_alpha, s_beta, y_gamma, x_gamma;
};
inline double cardan_beta(double s_beta) { return std::asin(std::clamp(s_beta, -1.0, 1.0)); }
[[gnu::always_inline]] inline Vec3 cardan_angles(const CardanInputs& in) {
  return {fast_atan2(in.y_alpha, in.x_alpha), cardan_beta(in.s_beta),
          fast_atan2(in.y_gamma, in.x_gamma)};
}

// R = Rx(alpha) * Ry(beta) * Rz(gamma).
template <class M>
[[gnu::always_inline]] inline CardanInputs cardan_xyz_inputs(const M& R) {
  return {-R(1, 2), R(2, 2), R(0, 2), -R(0, 1), R(0, 0)};
}
// R = Ry(alpha) * Rx(beta) * Rz(gamma).
template <class M>
[[gnu::always_inline]] inline CardanInputs cardan_yxz_inputs(const M& R) {
  return {R(0, 2), R(2, 2), -R(1, 2), R(1, 0), R(1, 1)};
}
// R = Rz(alpha) * Rx(beta) * Ry(gamma).
template <class M>
[[gnu::always_inline]] inline CardanInputs cardan_zxy_inputs(const M& R) {
  return {-R(0, 1), R(1, 1), R(2, 1), -R(2, 0), R(2, 2)};
}

// Angles (alpha, beta, gamma) of each sequence.
template <class M>
[[gnu::always_inline]] inline Vec3 cardan_xyz(const M& R) {
  return cardan_angles(cardan_xyz_inputs(R));
}
template <class M>
[[gnu::always_inline]] inline Vec3 cardan_yxz(const M& R) {
  return cardan_angles(cardan_yxz_inputs(R));
}
template <class M>
[[gnu::always_inline]] inline Vec3 cardan_zxy(const M& R) {
  return cardan_angles(cardan_zxy_inputs(R));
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
