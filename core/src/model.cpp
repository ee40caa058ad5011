// The Plug-in Gait upper-body model (docs/model.md): joint centres,
// segments and angles of one frame. Every output is computed only from the markers it
// needs, so an occluded marker nulls exactly its dependents.
#include "pigstream/core/model.hpp"
#include "pigstream/core/nexus.hpp"

#include "pigstream/core/rotation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace pigstream::core {
namespace {

constexpr int kL = 0;
constexpr int kR = 1;
constexpr int X = 0, Y = 1, Z = 2;

// Below this length (mm) a direction is degenerate.
constexpr double kMinLength = 1e-9;

[[gnu::always_inline]] inline bool finite(const Vec3& v) {
  return std::isfinite(v.x() + v.y() + v.z());
}

[[gnu::always_inline]] inline bool normalized(const Vec3& v, Vec3& unit) {
  const double n2 = v.squaredNorm();
  if (!(n2 > kMinLength * kMinLength) || !std::isfinite(n2)) return false;
  unit = v * (1.0 / std::sqrt(n2));
  return true;
}

// Two square roots, and two quotients, each in one packed instruction where the CPU has
// SSE2: IEEE 754 rounds every lane as the scalar instruction does, so the results are
// bit-for-bit those of two std::sqrt / two divisions, at half the divider time (the
// divider is the model's busiest unit).
struct Two {
  double a, b;
};
inline Two sqrt2(double a, double b) {
#if defined(__SSE2__)
  const __m128d r = _mm_sqrt_pd(_mm_set_pd(b, a));
  return {_mm_cvtsd_f64(r), _mm_cvtsd_f64(_mm_unpackhi_pd(r, r))};
#else
  return {std::sqrt(a), std::sqrt(b)};
#endif
}
// 1 / sqrt(a), 1 / sqrt(b): each lane's square root, then its quotient, in the register.
inline Two inv_sqrt2(double a, double b) {
#if defined(__SSE2__)
  const __m128d r = _mm_div_pd(_mm_set1_pd(1.0), _mm_sqrt_pd(_mm_set_pd(b, a)));
  return {_mm_cvtsd_f64(r), _mm_cvtsd_f64(_mm_unpackhi_pd(r, r))};
#else
  return {1.0 / std::sqrt(a), 1.0 / std::sqrt(b)};
#endif
}
inline Two div2(double na, double da, double nb, double db) {
#if defined(__SSE2__)
  const __m128d r = _mm_div_pd(_mm_set_pd(nb, na), _mm_set_pd(db, da));
  return {_mm_cvtsd_f64(r), _mm_cvtsd_f64(_mm_unpackhi_pd(r, r))};
#else
  return {na / da, nb / db};
#endif
}

// A right-handed frame whose axis `ia` is along `primary`, axis `ib` along the part of
// `secondary` orthogonal to it, and the third by the right-hand rule. Columns of R_lab
// are the axes. False when degenerate (zero or parallel directions). The third axis is
// normalised from primary x secondary, so both square roots are independent.
template <int ia, int ib>
[[gnu::always_inline]] inline bool frame_from(const Vec3& primary, const Vec3& secondary,
                                              Mat3& R_lab) {
  constexpr bool cyclic = ib == (ia + 1) % 3;
  const Vec3 c = cyclic ? Vec3(primary.cross(secondary)) : Vec3(secondary.cross(primary));
  const double p2 = primary.squaredNorm(), c2 = c.squaredNorm();
  // Degenerate: zero primary, or a secondary (nearly) parallel to it.
  if (!(p2 > kMinLength * kMinLength) || !std::isfinite(p2) || !std::isfinite(c2) ||
      !(c2 > kMinLength * kMinLength * p2 * std::max(1.0, secondary.squaredNorm()))) {
    return false;
  }
  const Two inv = inv_sqrt2(p2, c2);
  const Vec3 ea = primary * inv.a;
  const Vec3 ec = c * inv.b;
  constexpr int ic = 3 - ia - ib;
  R_lab.col(ia) = ea;
  R_lab.col(ic) = ec;
  R_lab.col(ib) = cyclic ? ec.cross(ea) : ea.cross(ec);
  return true;
}

// (measurement + md) / 2; a measurement of 0 gives md / 2 (no division by it).
inline double offset_mm(const Measurements& m, Measure which, double md) {
  return (m.get(which).value_or(0.0) + md) / 2.0;
}

// Which markers are usable this frame: present and finite.
struct Usable {
  std::bitset<kMarkerCount> bits;
  bool operator()(Marker m) const { return bits.test(static_cast<std::size_t>(m)); }
  // One mask test (a chain of bit tests otherwise).
  template <class... M>
  bool all(M... m) const {
    const unsigned long mask = ((1ul << static_cast<unsigned>(m)) | ...);
    return (bits.to_ulong() & mask) == mask;
  }
};

inline Usable usable_markers(const MarkerFrame& in) {
  // Fast path: x * 0 is 0 for every finite x and NaN otherwise, so one sum tells whether
  // all positions are finite.
  double probe = 0.0;
#if defined(__SSE2__)
  // Two markers per step: their x, y and z gathered from three loads, summed as finite()
  // sums them ((x + y) + z), in two accumulators.
  static_assert(sizeof(in.p_lab) == 3 * kMarkerCount * sizeof(double), "packed positions");
  static_assert(kMarkerCount % 4 == 0, "two steps of two markers");
  const double* p = in.p_lab[0].data();
  const __m128d zero = _mm_setzero_pd();
  __m128d acc[2] = {zero, zero};
  for (std::size_t m = 0; m < kMarkerCount; m += 2, p += 6) {
    const __m128d a = _mm_loadu_pd(p), b = _mm_loadu_pd(p + 2), c = _mm_loadu_pd(p + 4);
    const __m128d x = _mm_shuffle_pd(a, b, 2), y = _mm_shuffle_pd(a, c, 1),
                  z = _mm_shuffle_pd(b, c, 2);
    acc[(m / 2) & 1] =
        _mm_add_pd(acc[(m / 2) & 1], _mm_mul_pd(_mm_add_pd(_mm_add_pd(x, y), z), zero));
  }
  const __m128d sum = _mm_add_pd(acc[0], acc[1]);
  probe = _mm_cvtsd_f64(sum) + _mm_cvtsd_f64(_mm_unpackhi_pd(sum, sum));
#else
  for (const Vec3& p : in.p_lab) probe += (p.x() + p.y() + p.z()) * 0.0;
#endif
  Usable u;
  u.bits = in.present;
  if (probe == 0.0) return u;
  for (std::size_t i = 0; i < kMarkerCount; ++i) {
    u.bits[i] = in.present.test(i) && finite(in.p_lab[i]);
  }
  return u;
}

inline Vec3 mid(const Vec3& a, const Vec3& b) { return (a + b) * 0.5; }

// Head frame without offset: origin Front, X = Front - Back, Y ~ Left - Right.
[[gnu::always_inline]] inline bool head_frame(const MarkerFrame& in, SegmentPose& head) {
  const Vec3& lf = in.at(Marker::LFHD);
  const Vec3& rf = in.at(Marker::RFHD);
  const Vec3& lb = in.at(Marker::LBHD);
  const Vec3& rb = in.at(Marker::RBHD);
  const Vec3 front = mid(lf, rf);
  const Vec3 back = mid(lb, rb);
  head.origin = front;
  return frame_from<X, Y>(front - back, mid(lf, lb) - mid(rf, rb), head.R_lab_segment);
}

struct Arm {
  Marker sho, elb, wra, wrb, fin;
  Joint sjc, ejc, wjc;
  Segment clavicle, humerus, radius, hand;
  nexus::Side side;
  nexus::ArmSigns sign;
};
constexpr Arm kArms[2] = {
    {Marker::LSHO, Marker::LELB, Marker::LWRA, Marker::LWRB, Marker::LFIN, Joint::LSJC, Joint::LEJC,
     Joint::LWJC, Segment::LClavicle, Segment::LHumerus, Segment::LRadius, Segment::LHand,
     nexus::Side::Left, nexus::arm_signs(nexus::Side::Left)},
    {Marker::RSHO, Marker::RELB, Marker::RWRA, Marker::RWRB, Marker::RFIN, Joint::RSJC, Joint::REJC,
     Joint::RWJC, Segment::RClavicle, Segment::RHumerus, Segment::RRadius, Segment::RHand,
     nexus::Side::Right, nexus::arm_signs(nexus::Side::Right)},
};

inline std::size_t idx(Joint j) { return static_cast<std::size_t>(j); }
inline std::size_t idx(Segment s) { return static_cast<std::size_t>(s); }
inline std::size_t idx(Angle a) { return static_cast<std::size_t>(a); }

inline void set_joint(Kinematics& out, Joint j, const Vec3& p) {
  if (!finite(p)) return;
  out.joints[idx(j)] = p;
  out.joint_valid.set(idx(j));
}

// A frame_from() that succeeded has finite unit axes (its squared lengths were checked
// finite), so only the origin can still be non-finite (an overflowing midpoint).
inline bool finite_pose(const SegmentPose& s) { return finite(s.origin); }

// One angle output from its Nexus components in radians: degrees wrapped to (-180, 180],
// null unless finite.
inline void set_angle(Kinematics& out, Angle a, const Vec3& rad) {
  const Vec3 deg(wrap_deg(rad.x() * kDegPerRad), wrap_deg(rad.y() * kDegPerRad),
                 wrap_deg(rad.z() * kDegPerRad));
  if (!finite(deg)) return;
  out.angles_deg[idx(a)] = deg;
  out.angle_valid.set(idx(a));
}

// AngleOutputs::set_both's layout: every right-side angle right after its left one, the
// left one at an even index.
constexpr bool left_right_adjacent() {
  constexpr Angle left[] = {Angle::LHead,     Angle::LThorax, Angle::LNeck, Angle::LSpine,
                            Angle::LShoulder, Angle::LElbow,  Angle::LWrist};
  constexpr Angle right[] = {Angle::RHead,     Angle::RThorax, Angle::RNeck, Angle::RSpine,
                             Angle::RShoulder, Angle::RElbow,  Angle::RWrist};
  for (std::size_t i = 0; i < std::size(left); ++i) {
    const auto l = static_cast<int>(left[i]);
    if (l % 2 != 0 || static_cast<int>(right[i]) != l + 1) return false;
  }
  return true;
}
static_assert(left_right_adjacent(), "angles come in left/right pairs");

// The frame's angle outputs in radians, converted together by finish(): the same values
// as set_angle() one by one, 42 components two per SSE2 instruction when every one is
// within (-540, 540) degrees, i.e. one turn off (-180, 180] at most (always, for atan2 and
// asin outputs; otherwise set_angle() for each).
struct AngleOutputs {
  alignas(16) double rad[3 * kAngleCount];
  std::bitset<kAngleCount> computed;

  [[gnu::always_inline]] void set(Angle a, const Vec3& r) {
    Eigen::Map<Vec3>(rad + 3 * idx(a)) = r;
    computed.set(idx(a));
  }
  // A left/right pair (left's index even: its six components start 16-byte aligned) in
  // three 16-byte stores, so that finish()'s 16-byte loads are forwarded from them (a load
  // across two 8-byte stores waits for both to reach the cache).
  [[gnu::always_inline]] void set_both(Angle left, const Vec3& l, const Vec3& r) {
    double* p = rad + 3 * idx(left);
#if defined(__SSE2__)
    _mm_store_pd(p, _mm_set_pd(l.y(), l.x()));
    _mm_store_pd(p + 2, _mm_set_pd(r.x(), l.z()));
    _mm_store_pd(p + 4, _mm_set_pd(r.z(), r.y()));
#else
    Eigen::Map<Vec3> left_components(p), right_components(p + 3);
    left_components = l;
    right_components = r;
#endif
    computed.set(idx(left)).set(idx(left) + 1);
  }
  [[gnu::always_inline]] void finish(Kinematics& out) {
    for (auto missing = ~computed.to_ulong() & ((1ul << kAngleCount) - 1); missing;
         missing &= missing - 1) {
      Eigen::Map<Vec3>(rad + 3 * static_cast<std::size_t>(__builtin_ctzl(missing))).setZero();
    }
#if defined(__SSE2__)
    static_assert(sizeof(out.angles_deg) == sizeof(rad), "angles are 42 packed doubles");
    const __m128d to_deg = _mm_set1_pd(kDegPerRad), half_turn = _mm_set1_pd(180.0),
                  minus_half_turn = _mm_set1_pd(-180.0), turn = _mm_set1_pd(360.0),
                  minus_turn = _mm_set1_pd(-360.0), three_halves = _mm_set1_pd(540.0),
                  sign = _mm_set1_pd(-0.0);
    double* deg = out.angles_deg[0].data();  // rad is kept for the fallback below
    __m128d in_range = _mm_castsi128_pd(_mm_set1_epi32(-1));
    for (std::size_t i = 0; i < 3 * kAngleCount; i += 2) {
      const __m128d d = _mm_mul_pd(_mm_load_pd(rad + i), to_deg);
      // wrap_deg's one-turn cases: d - 360 on (180, 540], d + 360 on (-540, -180]; |d| < 540
      // is within them (and false for NaN). d = 540 goes to set_angle, which gives the same.
      in_range = _mm_and_pd(in_range, _mm_cmplt_pd(_mm_andnot_pd(sign, d), three_halves));
      const __m128d shift = _mm_or_pd(_mm_and_pd(_mm_cmpgt_pd(d, half_turn), turn),
                                      _mm_and_pd(_mm_cmple_pd(d, minus_half_turn), minus_turn));
      _mm_storeu_pd(deg + i, _mm_sub_pd(d, shift));
    }
    if (_mm_movemask_pd(in_range) == 3) {  // every component finite and wrapped
      out.angle_valid = computed;
      return;
    }
#endif
    for (std::size_t i = 0; i < kAngleCount; ++i) {
      if (computed.test(i))
        set_angle(out, static_cast<Angle>(i), Eigen::Map<const Vec3>(rad + 3 * i));
    }
  }
};

// Left/right pair of Nexus angle outputs (`left` and the next angle, its right side) from
// one Cardan decomposition (radians), by the side's convention in nexus.hpp.
template <class Convention>
[[gnu::always_inline]] inline void set_pair(AngleOutputs& angles, Angle left, const Vec3& c,
                                            Convention convention) {
  angles.set_both(left, convention(nexus::Side::Left, c), convention(nexus::Side::Right, c));
}

// chord() inlined into the model: its arguments are fresh temporaries there, and passing
// them through memory to a call stalled on store forwarding.
[[gnu::always_inline]] inline std::optional<Vec3> chord_inline(const Vec3& M, const Vec3& P,
                                                               const Vec3& R, double d) {
  // J = M + d (cos t u + sin t w), u = v/|v|, w = n x u, n = unit((R - M) x v),
  // cos t = d/|v|, sin t = sqrt(|v|^2 - d^2)/|v|, i.e.
  // J = M + (d/|v|^2) (d v + sqrt(|v|^2 - d^2)/|c| (c x v)) with c = (R - M) x v:
  // the square roots and the division do not wait on each other. Scalar on purpose
  // (two cross products of 3-vectors are cheaper unvectorised).
  const double vx = P.x() - M.x(), vy = P.y() - M.y(), vz = P.z() - M.z();
  const double L2 = vx * vx + vy * vy + vz * vz;
  if (!(L2 > kMinLength * kMinLength) || !std::isfinite(L2) || !std::isfinite(d)) {
    return std::nullopt;
  }
  const double h2 = L2 - d * d;
  if (h2 < 0.0) return std::nullopt;  // |d| > |PM|
  const double ax = R.x() - M.x(), ay = R.y() - M.y(), az = R.z() - M.z();
  const double cx = ay * vz - az * vy, cy = az * vx - ax * vz, cz = ax * vy - ay * vx;
  const double c2 = cx * cx + cy * cy + cz * cz;
  if (!(c2 > kMinLength * kMinLength) || !std::isfinite(c2)) return std::nullopt;  // R on PM
  const double ex = cy * vz - cz * vy, ey = cz * vx - cx * vz, ez = cx * vy - cy * vx;
  const Two roots = sqrt2(h2, c2);
  const Two q = div2(d, L2, roots.a, roots.b);
  const double k = q.a, h_over_c = q.b;
  const Vec3 J(M.x() + k * (d * vx + h_over_c * ex), M.y() + k * (d * vy + h_over_c * ey),
               M.z() + k * (d * vz + h_over_c * ez));
  if (!finite(J)) return std::nullopt;
  return J;
}

// Angles solved together: each decomposition's inputs gathered first, then every
// arctangent in one fast_atan2_batch (the same values as fast_atan2 one
// after the other, with their latency chains side by side). Pairs are written with one
// 16-byte store each so that the batch's loads are forwarded from them.
template <int kSlots>
struct AngleBatch {
  static constexpr int kAtans = 2 * kSlots;
  CardanInputs inputs[kSlots];
  bool ok[kSlots];
  alignas(16) double y[kAtans], x[kAtans], angle[kAtans];

  // Slot k: alpha and gamma in arctangents 2k and 2k + 1.
  template <class InputsOf>
  [[gnu::always_inline]] void gather(int k, bool slot_ok, InputsOf inputs_of) {
    ok[k] = slot_ok;
    inputs[k] = slot_ok ? inputs_of() : CardanInputs{0.0, 1.0, 0.0, 0.0, 1.0};
    store_pair(2 * k, inputs[k].y_alpha, inputs[k].y_gamma, inputs[k].x_alpha, inputs[k].x_gamma);
  }
  [[gnu::always_inline]] void solve() { fast_atan2_batch(y, x, angle); }
  Vec3 cardan(int k) const {
    return {angle[2 * k], cardan_beta(inputs[k].s_beta), angle[2 * k + 1]};
  }

 private:
  [[gnu::always_inline]] void store_pair(int i, double y0, double y1, double x0, double x1) {
#if defined(__SSE2__)
    _mm_store_pd(y + i, _mm_set_pd(y1, y0));
    _mm_store_pd(x + i, _mm_set_pd(x1, x0));
#else
    y[i] = y0, y[i + 1] = y1, x[i] = x0, x[i + 1] = x1;
#endif
  }
};

#if defined(__SSE2__)
// Both arms in the two lanes of SSE2 registers: lane 0 the left side, lane 1 the right.
// Every lane runs the scalar code's IEEE operations in the scalar code's order (the right
// side's swapped cross products swap their operands in lane 1 only), so each lane's result
// is bit for bit the scalar one. A packed stage writes its outputs only when every check
// passes in both lanes; otherwise the scalar stage below it runs (occlusion, degeneracy).
struct V2 {
  __m128d x, y, z;
};
[[gnu::always_inline]] inline V2 operator+(const V2& a, const V2& b) {
  return {_mm_add_pd(a.x, b.x), _mm_add_pd(a.y, b.y), _mm_add_pd(a.z, b.z)};
}
[[gnu::always_inline]] inline V2 operator-(const V2& a, const V2& b) {
  return {_mm_sub_pd(a.x, b.x), _mm_sub_pd(a.y, b.y), _mm_sub_pd(a.z, b.z)};
}
[[gnu::always_inline]] inline V2 operator*(const V2& a, __m128d k) {
  return {_mm_mul_pd(a.x, k), _mm_mul_pd(a.y, k), _mm_mul_pd(a.z, k)};
}
[[gnu::always_inline]] inline V2 load2(const Vec3& l, const Vec3& r) {
  return {_mm_set_pd(r.x(), l.x()), _mm_set_pd(r.y(), l.y()), _mm_set_pd(r.z(), l.z())};
}
[[gnu::always_inline]] inline V2 broadcast(const Vec3& v) {
  return {_mm_set1_pd(v.x()), _mm_set1_pd(v.y()), _mm_set1_pd(v.z())};
}
// Lane 0 of `lane0`, lane 1 of `lane1`.
[[gnu::always_inline]] inline V2 pick(const V2& lane0, const V2& lane1) {
  return {_mm_move_sd(lane1.x, lane0.x), _mm_move_sd(lane1.y, lane0.y),
          _mm_move_sd(lane1.z, lane0.z)};
}
// a x b as Eigen's cross() computes it.
[[gnu::always_inline]] inline V2 cross(const V2& a, const V2& b) {
  return {_mm_sub_pd(_mm_mul_pd(a.y, b.z), _mm_mul_pd(a.z, b.y)),
          _mm_sub_pd(_mm_mul_pd(a.z, b.x), _mm_mul_pd(a.x, b.z)),
          _mm_sub_pd(_mm_mul_pd(a.x, b.y), _mm_mul_pd(a.y, b.x))};
}
// (x^2 + y^2) + z^2, as squaredNorm() and the chord's sums.
[[gnu::always_inline]] inline __m128d squared_norm(const V2& a) {
  return _mm_add_pd(_mm_add_pd(_mm_mul_pd(a.x, a.x), _mm_mul_pd(a.y, a.y)), _mm_mul_pd(a.z, a.z));
}
// a . b as Eigen's dot() of two Vec3 columns computes it: (ax bx + ay by) + az bz.
[[gnu::always_inline]] inline __m128d dot(const V2& a, const V2& b) {
  return _mm_add_pd(_mm_add_pd(_mm_mul_pd(a.x, b.x), _mm_mul_pd(a.y, b.y)), _mm_mul_pd(a.z, b.z));
}
// All ones in the lanes where std::isfinite(v).
[[gnu::always_inline]] inline __m128d finite_lanes(__m128d v) {
  return _mm_cmpeq_pd(_mm_sub_pd(v, v), _mm_setzero_pd());
}
// finite() per lane: the sum (x + y) + z finite.
[[gnu::always_inline]] inline __m128d finite_lanes(const V2& v) {
  return finite_lanes(_mm_add_pd(_mm_add_pd(v.x, v.y), v.z));
}
// Lanes where a > kMinLength^2 and a is finite.
[[gnu::always_inline]] inline __m128d long_enough(__m128d a) {
  return _mm_and_pd(_mm_cmpgt_pd(a, _mm_set1_pd(kMinLength * kMinLength)), finite_lanes(a));
}
[[gnu::always_inline]] inline bool both(__m128d ok) { return _mm_movemask_pd(ok) == 3; }
// Lane 0 to l[0..2], lane 1 to r[0..2].
[[gnu::always_inline]] inline void store2(const V2& v, double* l, double* r) {
  _mm_storeu_pd(l, _mm_unpacklo_pd(v.x, v.y));
  _mm_store_sd(l + 2, v.z);
  _mm_storeu_pd(r, _mm_unpackhi_pd(v.x, v.y));
  _mm_storeh_pd(r + 2, v.z);
}
[[gnu::always_inline]] inline void store2(const V2& v, Vec3& l, Vec3& r) {
  store2(v, l.data(), r.data());
}

// normalized() per lane.
[[gnu::always_inline]] inline V2 normalized2(const V2& v, __m128d& ok) {
  const __m128d n2 = squared_norm(v);
  ok = _mm_and_pd(ok, long_enough(n2));
  return v * _mm_div_pd(_mm_set1_pd(1.0), _mm_sqrt_pd(n2));
}

// chord_inline() per lane.
[[gnu::always_inline]] inline V2 chord2(const V2& M, const V2& P, const V2& R, __m128d d,
                                        __m128d& ok) {
  const V2 v = P - M;
  const __m128d L2 = squared_norm(v);
  const __m128d h2 = _mm_sub_pd(L2, _mm_mul_pd(d, d));
  const V2 c = cross(R - M, v);
  const __m128d c2 = squared_norm(c);
  ok = _mm_and_pd(ok, _mm_and_pd(_mm_and_pd(long_enough(L2), finite_lanes(d)),
                                 _mm_and_pd(_mm_cmpnlt_pd(h2, _mm_setzero_pd()), long_enough(c2))));
  const V2 e = cross(c, v);
  const __m128d k = _mm_div_pd(d, L2);
  const __m128d h_over_c = _mm_div_pd(_mm_sqrt_pd(h2), _mm_sqrt_pd(c2));
  const V2 J = M + (v * d + e * h_over_c) * k;
  ok = _mm_and_pd(ok, finite_lanes(J));
  return J;
}

// frame_from()'s axes per lane: ea along primary, ec the normalised cross product (primary
// x secondary when `cyclic`, secondary x primary otherwise) and eb the third by the
// right-hand rule.
template <bool cyclic>
[[gnu::always_inline]] inline void frame_axes2(const V2& primary, const V2& secondary, V2& ea,
                                               V2& eb, V2& ec, __m128d& ok) {
  const V2 c = cyclic ? cross(primary, secondary) : cross(secondary, primary);
  const __m128d p2 = squared_norm(primary), c2 = squared_norm(c);
  const __m128d floor = _mm_mul_pd(_mm_mul_pd(_mm_set1_pd(kMinLength * kMinLength), p2),
                                   _mm_max_pd(squared_norm(secondary), _mm_set1_pd(1.0)));
  ok = _mm_and_pd(
      ok, _mm_and_pd(long_enough(p2), _mm_and_pd(finite_lanes(c2), _mm_cmpgt_pd(c2, floor))));
  const __m128d one = _mm_set1_pd(1.0);
  ea = primary * _mm_div_pd(one, _mm_sqrt_pd(p2));
  ec = c * _mm_div_pd(one, _mm_sqrt_pd(c2));
  eb = cyclic ? cross(ec, ea) : cross(ea, ec);
}
// frame_from<ia, ib>() per lane: the columns of both sides' R_lab.
template <int ia, int ib>
[[gnu::always_inline]] inline void frame2(const V2& primary, const V2& secondary, V2 (&col)[3],
                                          __m128d& ok) {
  constexpr int ic = 3 - ia - ib;
  frame_axes2<ib == (ia + 1) % 3>(primary, secondary, col[ia], col[ib], col[ic], ok);
}
[[gnu::always_inline]] inline void store_frame(const V2 (&col)[3], Mat3& l, Mat3& r) {
  static_assert(!Mat3::IsRowMajor, "columns are contiguous");
  for (int k = 0; k < 3; ++k) store2(col[k], l.data() + 3 * k, r.data() + 3 * k);
}
[[gnu::always_inline]] inline __m128d lanes(double l, double r) { return _mm_set_pd(r, l); }
#endif

// The arm angles of both sides solved in one fast_atan2_batch, every pair of arctangents
// the left side (lane 0) and the right (lane 1) of one quantity: pairs 0 and 1 the
// shoulders' (XYZ) alpha and gamma, 2 and 3 the wrists' (YXZ), 4 the elbows' lone
// arctangent. So the packed stages' axes (V2) give the inputs without a shuffle; the
// scalar gather fills the same pairs. Each pair is written with one 16-byte store so that
// the batch's loads are forwarded from it.
struct ArmAngleBatch {
  static constexpr int kShoulder = 0, kWrist = 1;
  alignas(16) double y[10], x[10], angle[10];
  alignas(16) double s_beta[2][2];  // [decomposition][side]

  [[gnu::always_inline]] void store_lanes(int pair, double y_l, double y_r, double x_l,
                                          double x_r) {
#if defined(__SSE2__)
    _mm_store_pd(y + 2 * pair, _mm_set_pd(y_r, y_l));
    _mm_store_pd(x + 2 * pair, _mm_set_pd(x_r, x_l));
#else
    y[2 * pair] = y_l, y[2 * pair + 1] = y_r, x[2 * pair] = x_l, x[2 * pair + 1] = x_r;
#endif
  }
  // Decomposition `d` of both sides (an unused side's inputs are any finite values).
  [[gnu::always_inline]] void gather(int d, const CardanInputs& l, const CardanInputs& r) {
    store_lanes(2 * d, l.y_alpha, r.y_alpha, l.x_alpha, r.x_alpha);
    store_lanes(2 * d + 1, l.y_gamma, r.y_gamma, l.x_gamma, r.x_gamma);
    s_beta[d][kL] = l.s_beta;
    s_beta[d][kR] = r.s_beta;
  }
  [[gnu::always_inline]] void gather_elbows(double y_l, double x_l, double y_r, double x_r) {
    store_lanes(4, y_l, y_r, x_l, x_r);
  }
#if defined(__SSE2__)
  // The same from registers: alpha = atan2(y_alpha, x_alpha) ... per lane.
  [[gnu::always_inline]] void gather(int d, __m128d y_alpha, __m128d x_alpha, __m128d s,
                                     __m128d y_gamma, __m128d x_gamma) {
    _mm_store_pd(y + 4 * d, y_alpha);
    _mm_store_pd(x + 4 * d, x_alpha);
    _mm_store_pd(y + 4 * d + 2, y_gamma);
    _mm_store_pd(x + 4 * d + 2, x_gamma);
    _mm_store_pd(s_beta[d], s);
  }
  [[gnu::always_inline]] void gather_elbows(__m128d y_elbow, __m128d x_elbow) {
    _mm_store_pd(y + 8, y_elbow);
    _mm_store_pd(x + 8, x_elbow);
  }
#endif
  [[gnu::always_inline]] void solve() { fast_atan2_batch(y, x, angle); }
  Vec3 cardan(int d, int side) const {
    return {angle[4 * d + side], cardan_beta(s_beta[d][side]), angle[4 * d + 2 + side]};
  }
  double elbow(int side) const { return angle[8 + side]; }
};

}  // namespace

std::optional<Vec3> chord(const Vec3& M, const Vec3& P, const Vec3& R, double d) {
  return chord_inline(M, P, R, d);
}

FixedValues fixed_values(const Measurements& m) {
  FixedValues f;
  const double md = m.marker_diameter();
  f.marker_diameter = md;
  constexpr Measure so[2] = {Measure::LShoulderOffset, Measure::RShoulderOffset};
  constexpr Measure ew[2] = {Measure::LElbowWidth, Measure::RElbowWidth};
  constexpr Measure ww[2] = {Measure::LWristWidth, Measure::RWristWidth};
  constexpr Measure ht[2] = {Measure::LHandThickness, Measure::RHandThickness};
  for (int s = 0; s < 2; ++s) {
    f.shoulder_ok[s] = m.has(so[s]);
    f.elbow_ok[s] = m.has(ew[s]);
    f.wrist_ok[s] = m.has(ww[s]);
    f.hand_ok[s] = m.has(ht[s]);
    f.shoulder_offset[s] = f.shoulder_ok[s] ? *m.get(so[s]) + md / 2.0 : 0.0;
    f.elbow_offset[s] = f.elbow_ok[s] ? offset_mm(m, ew[s], md) : 0.0;
    f.wrist_offset[s] = f.wrist_ok[s] ? offset_mm(m, ww[s], md) : 0.0;
    f.hand_offset[s] = f.hand_ok[s] ? offset_mm(m, ht[s], md) : 0.0;
    f.side_ok[s] = f.shoulder_ok[s] && f.elbow_ok[s] && f.wrist_ok[s] && f.hand_ok[s];
  }
  return f;
}

namespace {
// R_lab_progression's four matrices, built once: the model reads the frame's one in place
// (no call, no matrix built per frame).
struct ProgressionTable {
  Mat3 R[4];
  ProgressionTable() {
    R[static_cast<int>(Axis::PosX)] << 1, 0, 0, 0, 1, 0, 0, 0, 1;
    R[static_cast<int>(Axis::NegX)] << -1, 0, 0, 0, -1, 0, 0, 0, 1;
    R[static_cast<int>(Axis::PosY)] << 0, -1, 0, 1, 0, 0, 0, 0, 1;
    R[static_cast<int>(Axis::NegY)] << 0, 1, 0, -1, 0, 0, 0, 0, 1;
  }
};
// Built on first use (so also from another translation unit's static initialisation).
inline const Mat3& progression_matrix(Axis a) {
  static const ProgressionTable table;
  return table.R[static_cast<int>(a)];
}
}  // namespace

Mat3 R_lab_progression(Axis a) { return progression_matrix(a); }

std::optional<double> head_offset_angle(const MarkerFrame& in) {
  const Usable u = usable_markers(in);
  if (!u.all(Marker::LFHD, Marker::RFHD, Marker::LBHD, Marker::RBHD)) return std::nullopt;
  SegmentPose head;
  if (!head_frame(in, head)) return std::nullopt;
  const double a = nexus::head_offset_of(head.R_lab_segment);
  if (!std::isfinite(a)) return std::nullopt;
  return a;
}

Vec3 continuous_angle_deg_full(Angle a, const Vec3& principal, const Vec3& previous) {
  if (a == Angle::LElbow || a == Angle::RElbow) {
    // Nexus writes (beta, 0, 0) and hides alpha and gamma, which differ by 180 between the
    // two solutions: the continuous one is the unfolded flexion compute_kinematics takes
    // with atan2 (beyond 90 deg), only unwrapped.
    return {unwrap_deg(principal.x(), previous.x()), principal.y(), principal.z()};
  }
  // The principal solution, unwrapped. When no component is more than 90 deg from the
  // previous one the other solution cannot be nearer: each of its alpha/gamma components
  // is 180 - |principal - previous| >= 90 away.
  const Vec3 p(unwrap_deg(principal.x(), previous.x()), unwrap_deg(principal.y(), previous.y()),
               unwrap_deg(principal.z(), previous.z()));
  const double dp = (p - previous).cwiseAbs().maxCoeff();
  if (dp <= 90.0) return p;
  // The component holding beta: x for the Shoulder, y for the others (pig-upper-body
  // conventions table: Thorax, Head, Neck, Spine, Wrist).
  const int beta = (a == Angle::LShoulder || a == Angle::RShoulder) ? 0 : 1;
  Vec3 o;
  double d_o = 0.0;
  for (int i = 0; i < 3; ++i) {
    const double other = i == beta ? 180.0 - principal[i] : principal[i] + 180.0;
    o[i] = unwrap_deg(other, previous[i]);
    d_o = std::max(d_o, std::abs(o[i] - previous[i]));
  }
  return d_o < dp ? o : p;
}

std::optional<Vec3> thorax_facing(const MarkerFrame& in) {
  const Usable u = usable_markers(in);
  if (!u.all(Marker::T10, Marker::CLAV, Marker::STRN)) return std::nullopt;
  return Vec3(mid(in.at(Marker::CLAV), in.at(Marker::STRN)) - in.at(Marker::T10));
}

std::optional<Axis> snap_to_axis(const Vec3& v) {
  const double x = v.x(), y = v.y();
  if (!std::isfinite(x) || !std::isfinite(y) || (x == 0.0 && y == 0.0)) return std::nullopt;
  if (std::abs(x) >= std::abs(y)) return x > 0 ? Axis::PosX : Axis::NegX;
  return y > 0 ? Axis::PosY : Axis::NegY;
}

void compute_kinematics(const MarkerFrame& in, const FixedValues& fixed, const ModelParams& params,
                        Kinematics& out) {
  out.frame = in.frame;
  out.time = in.time;
  out.state = params.state;
  out.progression = params.progression;
  out.joint_valid.reset();
  out.segment_valid.reset();
  out.angle_valid.reset();

  const Usable u = usable_markers(in);

  // ---- head and thorax
  // Segments are built in place in `out` (an invalid one's value is unspecified).
  SegmentPose& head = out.segments[idx(Segment::Head)];
  SegmentPose& thorax = out.segments[idx(Segment::Thorax)];
  bool head_ok = false, thorax_ok = false;
  const bool head_offset_known =
      params.head_offset_rad ? std::isfinite(*params.head_offset_rad) : !params.head_needs_offset;
  const bool head_inputs =
      head_offset_known && u.all(Marker::LFHD, Marker::RFHD, Marker::LBHD, Marker::RBHD);
  const bool thorax_inputs = u.all(Marker::C7, Marker::T10, Marker::CLAV, Marker::STRN);
  const Vec3& c7 = in.at(Marker::C7);
  const Vec3& t10 = in.at(Marker::T10);
  const Vec3& clav = in.at(Marker::CLAV);
  const Vec3& strn = in.at(Marker::STRN);
  bool head_framed = false, thorax_framed = false;
#if defined(__SSE2__)
  if (head_inputs && thorax_inputs) {
    // Both frames in the two SSE2 lanes, the head's (head_frame: frame_from<X, Y>) in lane 0
    // and the thorax's (frame_from<Z, X>) in lane 1: each is mid(A, B) - mid(C, D) along
    // its first axis, mid(A, C) - mid(B, D) towards its second, and both axis orders are
    // cyclic, so the lanes run the same operations as the scalar code.
    const V2 A = load2(in.at(Marker::LFHD), clav), B = load2(in.at(Marker::RFHD), c7),
             C = load2(in.at(Marker::LBHD), strn), D = load2(in.at(Marker::RBHD), t10);
    const __m128d half = _mm_set1_pd(0.5);
    const V2 front = (A + B) * half;  // lane 0: the head origin
    __m128d ok = _mm_castsi128_pd(_mm_set1_epi32(-1));
    V2 first, second, third;
    frame_axes2<true>(front - (C + D) * half, (A + C) * half - (B + D) * half, first, second, third,
                      ok);
    if (both(ok)) {
      store2(first, head.R_lab_segment.col(X).data(), thorax.R_lab_segment.col(Z).data());
      store2(second, head.R_lab_segment.col(Y).data(), thorax.R_lab_segment.col(X).data());
      store2(third, head.R_lab_segment.col(Z).data(), thorax.R_lab_segment.col(Y).data());
      _mm_storeu_pd(head.origin.data(), _mm_unpacklo_pd(front.x, front.y));
      _mm_store_sd(head.origin.data() + 2, front.z);
      head_framed = thorax_framed = true;
    }
  }
#endif
  if (!head_framed && head_inputs) head_framed = head_frame(in, head);
  if (head_framed) {
    if (params.head_offset_rad) {
      // A subject's offset is fixed once locked: its cosine and sine are kept per thread.
      thread_local double last_offset = std::numeric_limits<double>::quiet_NaN(), cos_offset = 1.0,
                          sin_offset = 0.0;
      if (*params.head_offset_rad != last_offset) {
        last_offset = *params.head_offset_rad;
        cos_offset = std::cos(last_offset);
        sin_offset = std::sin(last_offset);
      }
      head.R_lab_segment = nexus::head_with_offset(head.R_lab_segment, cos_offset, sin_offset);
    }
    head_ok = finite_pose(head);
    out.segment_valid[idx(Segment::Head)] = head_ok;
  }
  if (!thorax_framed && thorax_inputs) {
    thorax_framed = frame_from<Z, X>(mid(clav, c7) - mid(strn, t10), mid(clav, strn) - mid(c7, t10),
                                     thorax.R_lab_segment);
  }
  if (thorax_framed) {
    thorax.origin = clav - (fixed.marker_diameter / 2.0) * thorax.R_lab_segment.col(X);
    thorax_ok = finite_pose(thorax);
    out.segment_valid[idx(Segment::Thorax)] = thorax_ok;
  }

  // ---- pelvis (optional, Spine angles only)
  SegmentPose& pelvis = out.segments[idx(Segment::Pelvis)];
  bool pelvis_ok = false;
  if (u.all(Marker::LASI, Marker::RASI) && (u(Marker::SACR) || u.all(Marker::LPSI, Marker::RPSI))) {
    const Vec3 sacrum =
        u(Marker::SACR) ? in.at(Marker::SACR) : mid(in.at(Marker::LPSI), in.at(Marker::RPSI));
    pelvis.origin = mid(in.at(Marker::LASI), in.at(Marker::RASI));
    if (frame_from<Y, X>(in.at(Marker::LASI) - in.at(Marker::RASI), pelvis.origin - sacrum,
                         pelvis.R_lab_segment)) {
      pelvis_ok = finite_pose(pelvis);
      out.segment_valid[idx(Segment::Pelvis)] = pelvis_ok;
    }
  }

  // ---- arms
  // Stage by stage for both sides together: each side is a long chain of square roots and
  // divisions, and two independent chains side by side overlap in the CPU (the same
  // arithmetic as one side after the other, so the same results).
  SegmentPose* humerus[2] = {&out.segments[idx(Segment::LHumerus)],
                             &out.segments[idx(Segment::RHumerus)]};
  SegmentPose* radius[2] = {&out.segments[idx(Segment::LRadius)],
                            &out.segments[idx(Segment::RRadius)]};
  SegmentPose* hand[2] = {&out.segments[idx(Segment::LHand)], &out.segments[idx(Segment::RHand)]};
  bool humerus_ok[2] = {false, false}, radius_ok[2] = {false, false}, hand_ok[2] = {false, false};
  bool sjc_ok[2] = {false, false}, wjc_ok[2] = {false, false};
  Vec3 sjc[2], ejc[2], wjc[2], wri[2];
  // Each stage first in the two SSE2 lanes when both sides have their inputs (see V2);
  // when a lane fails a check the packed stage writes nothing and the scalar one runs.
  bool packed = false;
#if defined(__SSE2__)
  // The packed stages' joint centres, kept in registers for the next packed stages (the
  // same values as sjc[], ejc[], wjc[], wri[]; otherwise those are loaded).
  V2 sjc_lanes{}, ejc_lanes{}, wjc_lanes{}, wri_lanes{};
  bool sjc_packed = false, wjc_packed = false;
  const __m128d all_lanes = _mm_castsi128_pd(_mm_set1_epi32(-1));
  if (thorax_ok && fixed.shoulder_ok[kL] && fixed.shoulder_ok[kR] &&
      u.all(Marker::LSHO, Marker::RSHO)) {
    __m128d ok = all_lanes;
    const V2 O = broadcast(thorax.origin);
    const V2 X_thorax = broadcast(thorax.R_lab_segment.col(X));
    const V2 sho = load2(in.at(Marker::LSHO), in.at(Marker::RSHO));
    const V2 to_sho = sho - O;
    // Left X_thorax x (SHO - O), right (SHO - O) x X_thorax.
    const V2 wand_dir = normalized2(cross(pick(X_thorax, to_sho), pick(to_sho, X_thorax)), ok);
    const V2 j = chord2(sho, O, O + wand_dir,
                        lanes(fixed.shoulder_offset[kL], fixed.shoulder_offset[kR]), ok);
    V2 clavicle[3];
    frame2<Z, Y>(O - j,
                 wand_dir * lanes(kArms[kL].sign.clavicle_wand, kArms[kR].sign.clavicle_wand),
                 clavicle, ok);
    if (both(ok)) {
      packed = true;
      store2(j, sjc[kL], sjc[kR]);
      sjc_lanes = j;
      sjc_packed = true;
      store_frame(clavicle, out.segments[idx(Segment::LClavicle)].R_lab_segment,
                  out.segments[idx(Segment::RClavicle)].R_lab_segment);
      for (int s = kL; s <= kR; ++s) {
        sjc_ok[s] = true;
        out.joints[idx(kArms[s].sjc)] = sjc[s];
        out.joint_valid.set(idx(kArms[s].sjc));
        out.segments[idx(kArms[s].clavicle)].origin = sjc[s];
        out.segment_valid.set(idx(kArms[s].clavicle));
      }
    }
  }
#endif
  for (int s = kL; s <= kR && !packed; ++s) {
    const Arm& arm = kArms[s];
    if (!thorax_ok || !fixed.shoulder_ok[s] || !u(arm.sho)) continue;
    const Vec3& O = thorax.origin;
    const Vec3 X_thorax = thorax.R_lab_segment.col(X);
    const Vec3& sho = in.at(arm.sho);
    Vec3 wand_dir;
    const Vec3 wand_raw = s == kL ? Vec3(X_thorax.cross(sho - O)) : Vec3((sho - O).cross(X_thorax));
    if (!normalized(wand_raw, wand_dir)) continue;
    const auto j = chord_inline(sho, O, O + wand_dir, fixed.shoulder_offset[s]);
    if (!j) continue;
    sjc[s] = *j;
    sjc_ok[s] = true;
    set_joint(out, arm.sjc, sjc[s]);

    SegmentPose& clavicle = out.segments[idx(arm.clavicle)];
    clavicle.origin = sjc[s];
    if (frame_from<Z, Y>(O - sjc[s], arm.sign.clavicle_wand * wand_dir, clavicle.R_lab_segment)) {
      out.segment_valid[idx(arm.clavicle)] = finite_pose(clavicle);
    }
  }
  AngleOutputs angles;
  // Elbow and wrist joint centres.
  packed = false;
#if defined(__SSE2__)
  if (sjc_ok[kL] && sjc_ok[kR] && fixed.elbow_ok[kL] && fixed.elbow_ok[kR] && fixed.wrist_ok[kL] &&
      fixed.wrist_ok[kR] &&
      u.all(Marker::LELB, Marker::LWRA, Marker::LWRB, Marker::RELB, Marker::RWRA, Marker::RWRB)) {
    __m128d ok = all_lanes;
    const V2 S = sjc_packed ? sjc_lanes : load2(sjc[kL], sjc[kR]);
    const V2 elb = load2(in.at(Marker::LELB), in.at(Marker::RELB));
    const V2 wra = load2(in.at(Marker::LWRA), in.at(Marker::RWRA));
    const V2 wrb = load2(in.at(Marker::LWRB), in.at(Marker::RWRB));
    const V2 W_mid = (wra + wrb) * _mm_set1_pd(0.5);
    const V2 construction_dir = normalized2(cross(S - elb, W_mid - elb), ok);
    const V2 e = chord2(elb, S, elb + construction_dir,
                        lanes(kArms[kL].sign.elbow_chord * fixed.elbow_offset[kL],
                              kArms[kR].sign.elbow_chord * fixed.elbow_offset[kR]),
                        ok);
    const V2 wrist_dir = normalized2(cross(wra - wrb, e - W_mid), ok);
    const V2 w = W_mid + wrist_dir * lanes(kArms[kL].sign.wrist_offset * fixed.wrist_offset[kL],
                                           kArms[kR].sign.wrist_offset * fixed.wrist_offset[kR]);
    ok = _mm_and_pd(ok, finite_lanes(w));
    if (both(ok)) {
      packed = true;
      store2(W_mid, wri[kL], wri[kR]);
      store2(e, ejc[kL], ejc[kR]);
      store2(w, wjc[kL], wjc[kR]);
      wri_lanes = W_mid;
      ejc_lanes = e;
      wjc_lanes = w;
      wjc_packed = true;
      for (int s = kL; s <= kR; ++s) {
        wjc_ok[s] = true;
        out.joints[idx(kArms[s].ejc)] = ejc[s];
        out.joints[idx(kArms[s].wjc)] = wjc[s];
        out.joint_valid.set(idx(kArms[s].ejc));
        out.joint_valid.set(idx(kArms[s].wjc));
      }
    }
  }
#endif
  for (int s = kL; s <= kR && !packed; ++s) {
    const Arm& arm = kArms[s];
    if (!sjc_ok[s] || !fixed.elbow_ok[s] || !fixed.wrist_ok[s] || !u.all(arm.elb, arm.wra, arm.wrb))
      continue;
    const Vec3& elb = in.at(arm.elb);
    const Vec3& wra = in.at(arm.wra);
    const Vec3& wrb = in.at(arm.wrb);
    wri[s] = mid(wra, wrb);
    Vec3 construction_dir;
    if (!normalized((sjc[s] - elb).cross(wri[s] - elb), construction_dir)) continue;
    const auto e = chord_inline(elb, sjc[s], elb + construction_dir,
                                arm.sign.elbow_chord * fixed.elbow_offset[s]);
    if (!e) continue;
    Vec3 wrist_dir;
    if (!normalized((wra - wrb).cross(*e - wri[s]), wrist_dir)) continue;
    ejc[s] = *e;
    wjc[s] = wri[s] + arm.sign.wrist_offset * fixed.wrist_offset[s] * wrist_dir;
    wjc_ok[s] = true;
    set_joint(out, arm.ejc, ejc[s]);
    set_joint(out, arm.wjc, wjc[s]);
  }
  // ---- angles of the trunk and head (Nexus conventions, nexus.hpp), here between the
  // arm stages: independent work beside the arms' chains of square roots and divisions.
  // After the elbow and wrist stage: of the places tried, the fastest (docs/benchmarks.md,
  // "The < 0.5 µs campaign", fourth round).
  {
    AngleBatch<4> trunk;
    const bool prog = params.progression.has_value();
    const Mat3& R_lab_prog = progression_matrix(prog ? *params.progression : Axis::PosX);
    trunk.gather(0, prog && thorax_ok, [&] {
      return cardan_yxz_inputs(RelativeRotation{R_lab_prog, thorax.R_lab_segment});
    });
    trunk.gather(1, prog && head_ok, [&] {
      return cardan_yxz_inputs(RelativeRotation{R_lab_prog, head.R_lab_segment});
    });
    trunk.gather(2, head_ok && thorax_ok, [&] {
      return cardan_zxy_inputs(RelativeRotation{thorax.R_lab_segment, head.R_lab_segment});
    });
    trunk.gather(3, pelvis_ok && thorax_ok, [&] {
      return cardan_zxy_inputs(RelativeRotation{pelvis.R_lab_segment, thorax.R_lab_segment});
    });
    trunk.solve();
    if (trunk.ok[0]) set_pair(angles, Angle::LThorax, trunk.cardan(0), nexus::thorax_angles);
    if (trunk.ok[1]) set_pair(angles, Angle::LHead, trunk.cardan(1), nexus::head_angles);
    if (trunk.ok[2]) set_pair(angles, Angle::LNeck, trunk.cardan(2), nexus::neck_spine_angles);
    if (trunk.ok[3]) set_pair(angles, Angle::LSpine, trunk.cardan(3), nexus::neck_spine_angles);
  }
  packed = false;
#if defined(__SSE2__)
  // The packed stages' humerus, radius and hand axes, kept for the arm angles.
  V2 hum[3], rad[3], hnd[3];
  bool segments_packed = false;  // humerus and radius packed (then hands_packed may be)
  bool hands_packed = false;
  if (wjc_ok[kL] && wjc_ok[kR]) {
    const V2 S = sjc_packed ? sjc_lanes : load2(sjc[kL], sjc[kR]);
    const V2 E = wjc_packed ? ejc_lanes : load2(ejc[kL], ejc[kR]);
    const V2 W = wjc_packed ? wjc_lanes : load2(wjc[kL], wjc[kR]);
    __m128d ok = _mm_and_pd(finite_lanes(E), finite_lanes(W));  // the segments' origins
    frame2<Z, X>(S - E, E - W, hum, ok);  // humerus_secondary_x(EJC, WJC) = EJC - WJC
    frame2<Z, Y>(E - W, hum[Y], rad, ok);
    if (both(ok)) {
      packed = segments_packed = true;
      store_frame(hum, humerus[kL]->R_lab_segment, humerus[kR]->R_lab_segment);
      store_frame(rad, radius[kL]->R_lab_segment, radius[kR]->R_lab_segment);
      for (int s = kL; s <= kR; ++s) {
        humerus[s]->origin = ejc[s];
        radius[s]->origin = wjc[s];
        humerus_ok[s] = radius_ok[s] = true;
        out.segment_valid.set(idx(kArms[s].humerus));
        out.segment_valid.set(idx(kArms[s].radius));
      }
    }
  }
#endif
  for (int s = kL; s <= kR && !packed; ++s) {
    const Arm& arm = kArms[s];
    if (!wjc_ok[s]) continue;
    humerus[s]->origin = ejc[s];
    if (!frame_from<Z, X>(sjc[s] - ejc[s], nexus::humerus_secondary_x(ejc[s], wjc[s]),
                          humerus[s]->R_lab_segment)) {
      continue;
    }
    humerus_ok[s] = finite_pose(*humerus[s]);
    if (!humerus_ok[s]) continue;
    out.segment_valid[idx(arm.humerus)] = true;

    radius[s]->origin = wjc[s];
    if (!frame_from<Z, Y>(ejc[s] - wjc[s], humerus[s]->R_lab_segment.col(Y),
                          radius[s]->R_lab_segment)) {
      continue;
    }
    radius_ok[s] = finite_pose(*radius[s]);
    if (!radius_ok[s]) continue;
    out.segment_valid[idx(arm.radius)] = true;
  }
  // Hands.
  packed = false;
#if defined(__SSE2__)
  if (radius_ok[kL] && radius_ok[kR] && fixed.hand_ok[kL] && fixed.hand_ok[kR] &&
      u.all(Marker::LFIN, Marker::RFIN)) {
    __m128d ok = all_lanes;
    const V2 W = wjc_packed ? wjc_lanes : load2(wjc[kL], wjc[kR]);
    const V2 W_mid = wjc_packed ? wri_lanes : load2(wri[kL], wri[kR]);
    const V2 ho = chord2(load2(in.at(Marker::LFIN), in.at(Marker::RFIN)), W, W_mid,
                         lanes(fixed.hand_offset[kL], fixed.hand_offset[kR]), ok);
    frame2<Z, Y>(W - ho,
                 (W_mid - load2(in.at(Marker::LWRA), in.at(Marker::RWRA))) *
                     lanes(kArms[kL].sign.hand_y, kArms[kR].sign.hand_y),
                 hnd, ok);
    if (both(ok)) {
      packed = true;
      hands_packed = segments_packed;
      store2(ho, hand[kL]->origin, hand[kR]->origin);
      store_frame(hnd, hand[kL]->R_lab_segment, hand[kR]->R_lab_segment);
      for (int s = kL; s <= kR; ++s) {
        hand_ok[s] = true;
        out.segment_valid.set(idx(kArms[s].hand));
      }
    }
  }
#endif
  for (int s = kL; s <= kR && !packed; ++s) {
    const Arm& arm = kArms[s];
    if (!radius_ok[s] || !fixed.hand_ok[s] || !u(arm.fin)) continue;
    const auto ho = chord_inline(in.at(arm.fin), wjc[s], wri[s], fixed.hand_offset[s]);
    if (!ho) continue;
    hand[s]->origin = *ho;
    if (!frame_from<Z, Y>(wjc[s] - *ho, arm.sign.hand_y * (wri[s] - in.at(arm.wra)),
                          hand[s]->R_lab_segment))
      continue;
    hand_ok[s] = finite_pose(*hand[s]);
    out.segment_valid[idx(arm.hand)] = hand_ok[s];
  }
  // ---- angles of the arms
  ArmAngleBatch arm_angles;
  bool shoulder_ok[2], wrist_ok[2], elbow_ok[2];
  for (int s = kL; s <= kR; ++s) {
    shoulder_ok[s] = thorax_ok && humerus_ok[s];
    wrist_ok[s] = radius_ok[s] && hand_ok[s];
    // The radius shares the humerus Y axis: a pure rotation about Y, taken with atan2
    // so that flexion beyond 90 deg is not folded (equals the XYZ beta below 90 deg).
    elbow_ok[s] = humerus_ok[s] && radius_ok[s];
  }
  bool gathered = false;
#if defined(__SSE2__)
  if (hands_packed) {
    // Every arm segment of both sides is in registers (and the thorax valid, which the
    // shoulder stage needed): the relative rotations' elements R(i, j) = a_i . b_j per
    // lane, the same products and sums as RelativeRotation's dot().
    const __m128d sign = _mm_set1_pd(-0.0);
    const V2 T[3] = {broadcast(thorax.R_lab_segment.col(X)), broadcast(thorax.R_lab_segment.col(Y)),
                     broadcast(thorax.R_lab_segment.col(Z))};
    // cardan_xyz_inputs(R_thorax_humerus): -R(1,2), R(2,2), R(0,2), -R(0,1), R(0,0).
    arm_angles.gather(ArmAngleBatch::kShoulder, _mm_xor_pd(dot(T[Y], hum[Z]), sign),
                      dot(T[Z], hum[Z]), dot(T[X], hum[Z]), _mm_xor_pd(dot(T[X], hum[Y]), sign),
                      dot(T[X], hum[X]));
    // cardan_yxz_inputs(R_radius_hand): R(0,2), R(2,2), -R(1,2), R(1,0), R(1,1).
    arm_angles.gather(ArmAngleBatch::kWrist, dot(rad[X], hnd[Z]), dot(rad[Z], hnd[Z]),
                      _mm_xor_pd(dot(rad[Y], hnd[Z]), sign), dot(rad[Y], hnd[X]),
                      dot(rad[Y], hnd[Y]));
    // R_humerus_radius(0, 2) and (2, 2).
    arm_angles.gather_elbows(dot(hum[X], rad[Z]), dot(hum[Z], rad[Z]));
    gathered = true;
  }
#endif
  if (!gathered) {
    constexpr CardanInputs kUnused{0.0, 1.0, 0.0, 0.0, 1.0};
    CardanInputs shoulder[2], wrist[2];
    double elbow_y[2] = {0.0, 0.0}, elbow_x[2] = {1.0, 1.0};
    for (int s = kL; s <= kR; ++s) {
      shoulder[s] =
          shoulder_ok[s]
              ? cardan_xyz_inputs(RelativeRotation{thorax.R_lab_segment, humerus[s]->R_lab_segment})
              : kUnused;
      wrist[s] = wrist_ok[s] ? cardan_yxz_inputs(RelativeRotation{radius[s]->R_lab_segment,
                                                                  hand[s]->R_lab_segment})
                             : kUnused;
      if (elbow_ok[s]) {
        const RelativeRotation R{humerus[s]->R_lab_segment, radius[s]->R_lab_segment};
        elbow_y[s] = R(0, 2);
        elbow_x[s] = R(2, 2);
      }
    }
    arm_angles.gather(ArmAngleBatch::kShoulder, shoulder[kL], shoulder[kR]);
    arm_angles.gather(ArmAngleBatch::kWrist, wrist[kL], wrist[kR]);
    arm_angles.gather_elbows(elbow_y[kL], elbow_x[kL], elbow_y[kR], elbow_x[kR]);
  }
  arm_angles.solve();
  constexpr Angle kShoulder[2] = {Angle::LShoulder, Angle::RShoulder};
  constexpr Angle kElbow[2] = {Angle::LElbow, Angle::RElbow};
  constexpr Angle kWrist[2] = {Angle::LWrist, Angle::RWrist};
  if (shoulder_ok[kL] && shoulder_ok[kR] && elbow_ok[kL] && elbow_ok[kR] && wrist_ok[kL] &&
      wrist_ok[kR]) {
    // Every arm angle of both sides: each left/right pair with set_both's 16-byte stores
    // (finish() reads them right after).
    constexpr int kS = ArmAngleBatch::kShoulder, kW = ArmAngleBatch::kWrist;
    angles.set_both(Angle::LShoulder,
                    nexus::shoulder_angles(nexus::Side::Left, arm_angles.cardan(kS, kL)),
                    nexus::shoulder_angles(nexus::Side::Right, arm_angles.cardan(kS, kR)));
    angles.set_both(Angle::LWrist,
                    nexus::wrist_angles(nexus::Side::Left, arm_angles.cardan(kW, kL)),
                    nexus::wrist_angles(nexus::Side::Right, arm_angles.cardan(kW, kR)));
    angles.set_both(Angle::LElbow, Vec3(arm_angles.elbow(kL), 0.0, 0.0),
                    Vec3(arm_angles.elbow(kR), 0.0, 0.0));
    angles.finish(out);
    return;
  }
  for (int s = kL; s <= kR; ++s) {
    if (shoulder_ok[s]) {
      angles.set(kShoulder[s], nexus::shoulder_angles(
                                   kArms[s].side, arm_angles.cardan(ArmAngleBatch::kShoulder, s)));
    }
    if (elbow_ok[s]) angles.set(kElbow[s], Vec3(arm_angles.elbow(s), 0.0, 0.0));
    if (wrist_ok[s]) {
      angles.set(kWrist[s],
                 nexus::wrist_angles(kArms[s].side, arm_angles.cardan(ArmAngleBatch::kWrist, s)));
    }
  }
  angles.finish(out);
}

void to_lab_mm(const InputConvention& c, MarkerFrame& frame) {
  const double scale = c.units == Units::Metres ? 1000.0 : 1.0;
  for (auto& p : frame.p_lab) {
    if (c.up == UpAxis::Y) p = Vec3(p.x(), -p.z(), p.y());
    p *= scale;
  }
}

}  // namespace pigstream::core
