// The synthetic subject: skeleton poses as functions of time, and the inverse PiG
// constructions that place the markers (see synthetic.hpp and docs/model.md).
#include "pigstream/clients/synthetic.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <numbers>
#include <utility>

namespace pigstream::clients {
namespace {

using core::Marker;
using core::Mat3;
using core::Vec3;

constexpr double kPi = std::numbers::pi;
double rad(double deg) { return deg * kPi / 180.0; }

Mat3 rot_x(double a) { return Eigen::AngleAxisd(a, Vec3::UnitX()).toRotationMatrix(); }
Mat3 rot_y(double a) { return Eigen::AngleAxisd(a, Vec3::UnitY()).toRotationMatrix(); }
Mat3 rot_z(double a) { return Eigen::AngleAxisd(a, Vec3::UnitZ()).toRotationMatrix(); }

// 0 before t0, 1 after t1, a half cosine in between.
double smoothstep(double t, double t0, double t1) {
  if (t <= t0) return 0.0;
  if (t >= t1) return 1.0;
  return 0.5 * (1.0 - std::cos(kPi * (t - t0) / (t1 - t0)));
}
// 0 outside [t0, t1], a raised cosine peaking at 1 in the middle.
double bump(double t, double t0, double t1) {
  if (t <= t0 || t >= t1) return 0.0;
  return 0.5 * (1.0 - std::cos(2.0 * kPi * (t - t0) / (t1 - t0)));
}

// Trial timeline (seconds): 0-1 still; 1-7 arm raises, elbow flexion, head turns in place
// facing +X; 7-8 turn to face -X; from 8 walking along -X (speed ramps up over 8-9).
constexpr double kTurnStart = 7.0, kTurnEnd = 8.0, kWalkStart = 8.0, kWalkRamp = 1.0;
constexpr double kStrideHz = 0.9;

double walked_mm(double t, double speed) {
  if (t <= kWalkStart) return 0.0;
  const double u = std::min(t - kWalkStart, kWalkRamp) / kWalkRamp;
  // Integral of the smoothstep speed ramp, then constant speed.
  double d = speed * kWalkRamp * 0.5 * (u - std::sin(kPi * u) / kPi);
  if (t > kWalkStart + kWalkRamp) d += speed * (t - kWalkStart - kWalkRamp);
  return d;
}

// Thorax marker positions in the thorax frame (origin = thorax origin). They satisfy the
// PiG thorax construction exactly: mid(CLAV,C7) - mid(STRN,T10) is +Z, and
// mid(CLAV,STRN) - mid(C7,T10) is +X; CLAV sits md/2 in front of the origin.
struct ThoraxLayout {
  Vec3 CLAV, C7, STRN, T10, RBAK;
};
ThoraxLayout thorax_layout(double md) {
  const double h = md / 2.0;
  return {Vec3(h, 0, 0), Vec3(-130, 0, 60), Vec3(h + 10, 0, -170), Vec3(-140, 0, -230),
          Vec3(-110, -90, -110)};
}

// Joint parameters of one arm at an instant (degrees).
struct ArmAngles {
  double abduction = 15, flexion = 0, rotation = 0, elbow = 30, pronation = 0, wrist = 0,
         clavicle = 0;
};

struct Offsets {
  double shoulder[2], elbow[2], wrist[2], hand[2], md;
};
Offsets offsets_of(const core::Measurements& m) {
  const double md = m.marker_diameter();
  Offsets o{};
  o.md = md;
  using core::Measure;
  o.shoulder[0] = m.get(Measure::LShoulderOffset).value_or(0.0) + md / 2;
  o.shoulder[1] = m.get(Measure::RShoulderOffset).value_or(0.0) + md / 2;
  o.elbow[0] = (m.get(Measure::LElbowWidth).value_or(0.0) + md) / 2;
  o.elbow[1] = (m.get(Measure::RElbowWidth).value_or(0.0) + md) / 2;
  o.wrist[0] = (m.get(Measure::LWristWidth).value_or(0.0) + md) / 2;
  o.wrist[1] = (m.get(Measure::RWristWidth).value_or(0.0) + md) / 2;
  o.hand[0] = (m.get(Measure::LHandThickness).value_or(0.0) + md) / 2;
  o.hand[1] = (m.get(Measure::RHandThickness).value_or(0.0) + md) / 2;
  return o;
}

// +1 for the left side, -1 for the right.
double side_sign(int side) { return side == 0 ? 1.0 : -1.0; }

// The perpendicular part of a with respect to b.
Vec3 perp(const Vec3& a, const Vec3& b) { return a - b * (a.dot(b) / b.squaredNorm()); }

}  // namespace

core::Measurements SyntheticOptions::default_measurements() {
  core::Measurements m;
  using core::Measure;
  m.set(Measure::LShoulderOffset, 45);
  m.set(Measure::RShoulderOffset, 45);
  m.set(Measure::LElbowWidth, 75);
  m.set(Measure::RElbowWidth, 75);
  m.set(Measure::LWristWidth, 55);
  m.set(Measure::RWristWidth, 55);
  m.set(Measure::LHandThickness, 25);
  m.set(Measure::RHandThickness, 25);
  m.set(Measure::MarkerDiameter, 14);
  return m;
}

SyntheticSubject::SyntheticSubject(SyntheticOptions options) : options_(std::move(options)) {}

std::size_t SyntheticSubject::static_frame_count() const {
  return static_cast<std::size_t>(std::llround(options_.static_seconds * options_.rate_hz));
}
std::size_t SyntheticSubject::trial_frame_count() const {
  return static_cast<std::size_t>(std::llround(options_.trial_seconds * options_.rate_hz));
}

// The frame's `time` is frame / rate, as for every replayed take; the motion is a function
// of the time since the take's first frame.
SyntheticPose SyntheticSubject::static_pose(std::size_t index) const {
  const auto frame = static_cast<std::int64_t>(index) + 1;
  const double since_start = static_cast<double>(index) / options_.rate_hz;
  return pose_at(0.0, frame, static_cast<double>(frame) / options_.rate_hz,
                 2.0 * kPi * options_.static_motion_hz * since_start);
}

SyntheticPose SyntheticSubject::trial_pose(std::size_t index) const {
  const auto frame = static_cast<std::int64_t>(index) + 1;
  const double t = static_cast<double>(index) / options_.rate_hz;
  return pose_at(t, frame, static_cast<double>(frame) / options_.rate_hz);
}

double SyntheticSubject::travel_switch_time() const {
  const Vec3 C7_local = thorax_layout(options_.measurements.marker_diameter()).C7;
  Vec3 first = Vec3::Zero();
  for (std::size_t i = 0; i < trial_frame_count(); ++i) {
    const SyntheticPose p = trial_pose(i);
    Vec3 p_lab_C7 = p.thorax.origin + p.thorax.R_lab_segment * C7_local;
    p_lab_C7.z() = 0;
    if (i == 0) first = p_lab_C7;
    if ((p_lab_C7 - first).norm() > 800.0) return p.time;
  }
  return -1.0;
}

SyntheticPose SyntheticSubject::pose_at(double t, std::int64_t frame, double time,
                                        std::optional<double> static_motion) const {
  const SyntheticBody& b = options_.body;
  SyntheticPose pose;
  pose.frame = frame;
  pose.time = time;

  // Body root: yaw (facing), position along the walk, vertical bob.
  const double walk = smoothstep(t, kWalkStart, kWalkStart + kWalkRamp);
  const double phase = 2.0 * kPi * kStrideHz * (t - kWalkStart);
  const double yaw = kPi * smoothstep(t, kTurnStart, kTurnEnd);
  const Mat3 R_lab_root = rot_z(yaw);
  const double bob = walk * 12.0 * std::sin(2.0 * phase);
  const Vec3 p_lab_root(options_.start_x_mm - walked_mm(t, options_.walk_speed_mm_s), 0, bob);

  // Thorax: axial rotation while walking, a forward lean and a side sway in place.
  const double thorax_rot = walk * rad(5) * std::sin(phase);
  const double lean = rad(8) * bump(t, 1.0, 3.0) + walk * rad(3);
  const double sway = rad(5) * bump(t, 4.5, 6.5);
  pose.thorax.R_lab_segment = R_lab_root * rot_z(thorax_rot) * rot_y(lean) * rot_x(sway);
  pose.thorax.origin = p_lab_root + R_lab_root * Vec3(0, 0, b.thorax_height);
  const Mat3& R_lab_thorax = pose.thorax.R_lab_segment;
  const Vec3& p_lab_thorax = pose.thorax.origin;

  // Pelvis: counter-rotates while walking.
  pose.pelvis.R_lab_segment = R_lab_root * rot_z(-walk * rad(8) * std::sin(phase)) * rot_y(rad(2));
  pose.pelvis.origin = p_lab_root + R_lab_root * Vec3(40, 0, b.thorax_height - 450);

  // Head: pitched in the static (head offset), turns and nods in place.
  const double head_yaw = (t > 4.0 && t < 7.0) ? rad(35) * std::sin(2 * kPi * (t - 4.0) / 3.0) : 0;
  const double nod = static_motion ? options_.static_head_nod_rad * std::sin(*static_motion) : 0.0;
  const double head_pitch = options_.static_head_pitch_rad + rad(12) * bump(t, 1.0, 3.0) + nod;
  const double head_roll = rad(6) * bump(t, 5.0, 7.0);
  pose.head.R_lab_segment = R_lab_thorax * rot_z(head_yaw) * rot_y(head_pitch) * rot_x(head_roll);
  const Vec3 p_lab_neck = p_lab_thorax + R_lab_thorax * Vec3(-40, 0, 110);
  pose.head.origin = p_lab_neck + pose.head.R_lab_segment * Vec3(90, 0, 120);

  // Arms.
  std::array<ArmAngles, 2> arm{};
  arm[0].abduction = 15 + 70 * bump(t, 1.0, 4.0);
  arm[1].abduction = 15 + 40 * bump(t, 4.0, 7.0);
  arm[0].flexion = 30 * bump(t, 4.5, 7.0) + walk * 20 * std::sin(phase);
  arm[1].flexion = 75 * bump(t, 2.5, 5.5) - walk * 20 * std::sin(phase);
  arm[0].rotation = 20 * bump(t, 2.0, 5.0);
  arm[1].rotation = -15 * bump(t, 3.0, 6.0);
  arm[0].elbow = 30 + 90 * bump(t, 1.5, 4.5) + walk * 10 * (1 + std::sin(phase));
  arm[1].elbow = 30 + 100 * bump(t, 3.0, 6.5) + walk * 10 * (1 - std::sin(phase));
  arm[0].pronation = 30 * bump(t, 2.0, 6.0);
  arm[1].pronation = 25 * bump(t, 1.5, 5.0);
  arm[0].wrist = 15 * bump(t, 2.0, 5.0);
  arm[1].wrist = -10 * bump(t, 3.0, 6.0);
  for (int s = 0; s < 2; ++s) arm[s].clavicle = 0.15 * (arm[s].abduction - 15);
  if (static_motion) {
    const double swing = options_.static_arm_swing_deg * std::sin(*static_motion);
    arm[0].flexion += swing;
    arm[1].flexion -= swing;
  }

  for (int s = 0; s < 2; ++s) {
    const double side = side_sign(s);
    const ArmAngles& a = arm[s];
    const double e = rad(b.clavicle_elevation_deg + a.clavicle);
    const Vec3 p_lab_SJC = p_lab_thorax + R_lab_thorax * (b.clavicle_length *
                                                          Vec3(0, side * std::cos(e), std::sin(e)));
    // Humerus in PiG's frame: Z up the arm (EJC -> SJC), X the part of EJC - WJC
    // perpendicular to Z, Y = X x ... ; neutral (arm down, forearm forward) is Rz(180).
    const Mat3 R_lab_humerus = R_lab_thorax * rot_x(side * rad(a.abduction)) *
                               rot_y(-rad(a.flexion)) * rot_z(-side * rad(a.rotation)) * rot_z(kPi);
    const Vec3 X_h = R_lab_humerus.col(0), Y_h = R_lab_humerus.col(1), Z_h = R_lab_humerus.col(2);
    const Vec3 p_lab_EJC = p_lab_SJC - b.humerus_length * Z_h;
    const double phi = rad(a.elbow);
    const Vec3 forearm = -std::sin(phi) * X_h - std::cos(phi) * Z_h;  // EJC -> WJC, unit
    const Vec3 p_lab_WJC = p_lab_EJC + b.radius_length * forearm;
    const Vec3 Z_r = -forearm;
    Mat3 R_lab_radius;
    R_lab_radius.col(0) = Y_h.cross(Z_r);
    R_lab_radius.col(1) = Y_h;
    R_lab_radius.col(2) = Z_r;
    // Wrist bar side (dorsal): lateral in the neutral forearm, turned by pronation.
    const Vec3 e0 = -side * Y_h;
    const double psi = rad(a.pronation);
    const Vec3 dorsal = std::cos(psi) * e0 + std::sin(psi) * side * Z_r.cross(e0);
    const double w = rad(a.wrist);
    const Vec3 Z_hand = std::cos(w) * Z_r + std::sin(w) * dorsal;

    pose.joints[static_cast<std::size_t>(s == 0 ? core::Joint::LSJC : core::Joint::RSJC)] =
        p_lab_SJC;
    pose.joints[static_cast<std::size_t>(s == 0 ? core::Joint::LEJC : core::Joint::REJC)] =
        p_lab_EJC;
    pose.joints[static_cast<std::size_t>(s == 0 ? core::Joint::LWJC : core::Joint::RWJC)] =
        p_lab_WJC;
    pose.humerus[s] = {p_lab_EJC, R_lab_humerus};
    pose.radius[s] = {p_lab_WJC, R_lab_radius};
    pose.hand_origin[s] = p_lab_WJC - b.hand_length * Z_hand;
    pose.wrist_dorsal[s] = dorsal;
    pose.elbow_flexion_deg[s] = a.elbow;
  }
  return pose;
}

core::MarkerFrame SyntheticSubject::markers(const SyntheticPose& pose) const {
  const Offsets off = offsets_of(options_.measurements);
  const SyntheticBody& b = options_.body;
  core::MarkerFrame f;
  f.frame = pose.frame;
  f.time = pose.time;

  // Thorax.
  const Mat3& R_lab_thorax = pose.thorax.R_lab_segment;
  const Vec3& O = pose.thorax.origin;
  const ThoraxLayout tl = thorax_layout(off.md);
  const auto place = [&f](const core::SegmentPose& seg,
                          std::initializer_list<std::pair<Marker, Vec3>> local) {
    for (const auto& [m, p_seg] : local) f.set(m, seg.origin + seg.R_lab_segment * p_seg);
  };
  place(pose.thorax, {{Marker::CLAV, tl.CLAV},
                      {Marker::C7, tl.C7},
                      {Marker::STRN, tl.STRN},
                      {Marker::T10, tl.T10},
                      {Marker::RBAK, tl.RBAK}});

  // Head: front markers at the origin's sides, back markers behind on the head's X axis.
  place(pose.head, {{Marker::LFHD, Vec3(0, 55, 0)},
                    {Marker::RFHD, Vec3(0, -55, 0)},
                    {Marker::LBHD, Vec3(-170, 60, 0)},
                    {Marker::RBHD, Vec3(-170, -60, 0)}});
  // Pelvis: ASIS across the origin, PSIS (and SACR between them) behind on the X axis.
  if (options_.pelvis) {
    place(pose.pelvis, {{Marker::LASI, Vec3(0, 120, 0)},
                        {Marker::RASI, Vec3(0, -120, 0)},
                        {Marker::LPSI, Vec3(-160, 45, 0)},
                        {Marker::RPSI, Vec3(-160, -45, 0)},
                        {Marker::SACR, Vec3(-160, 0, 0)}});
  }

  const Vec3 X_thorax = R_lab_thorax.col(0);
  constexpr Marker kSHO[2] = {Marker::LSHO, Marker::RSHO};
  constexpr Marker kELB[2] = {Marker::LELB, Marker::RELB};
  constexpr Marker kWRA[2] = {Marker::LWRA, Marker::RWRA};
  constexpr Marker kWRB[2] = {Marker::LWRB, Marker::RWRB};
  constexpr Marker kFIN[2] = {Marker::LFIN, Marker::RFIN};
  for (int s = 0; s < 2; ++s) {
    const double side = side_sign(s);
    const Vec3& SJC =
        pose.joints[static_cast<std::size_t>(s == 0 ? core::Joint::LSJC : core::Joint::RSJC)];
    const Vec3& EJC =
        pose.joints[static_cast<std::size_t>(s == 0 ? core::Joint::LEJC : core::Joint::REJC)];
    const Vec3& WJC =
        pose.joints[static_cast<std::size_t>(s == 0 ? core::Joint::LWJC : core::Joint::RWJC)];

    // SHO: SJC = chord(SHO, O, wand, +so). SJC - O is perpendicular to the thorax X, so SHO
    // = SJC + so * t with t perpendicular to SJC - O in that plane; of the two directions,
    // the chord with d > 0 returns the one whose SJC lies away from the wand.
    {
      const double so = off.shoulder[s];
      const Vec3 q = SJC - O;
      const Vec3 t0 = X_thorax.cross(q).normalized();
      Vec3 SHO = SJC + so * t0;
      for (const double sign : {1.0, -1.0}) {
        const Vec3 cand = SJC + sign * so * t0;
        const Vec3 wand =
            (s == 0 ? X_thorax.cross(cand - O) : (cand - O).cross(X_thorax)).normalized();
        if ((SJC - cand).dot(wand) < 0) {
          SHO = cand;
          break;
        }
      }
      f.set(kSHO[s], SHO);
    }

    // Wrist bar: the WRI sees EJC and WJC at a right angle (|WJC - WRI| = wrist offset),
    // and the bar runs along +-(EJC - WRI) x (WJC - WRI) so that the PiG WJC returns WJC.
    const double wo = off.wrist[s];
    const double L_r = (EJC - WJC).norm();
    const Vec3 Z_r = (EJC - WJC) / L_r;
    const Vec3& dorsal = pose.wrist_dorsal[s];
    const Vec3 WRI =
        WJC + wo * ((wo / L_r) * Z_r + std::sqrt(1 - (wo / L_r) * (wo / L_r)) * dorsal);
    const Vec3 bar = side * (EJC - WRI).cross(WJC - WRI).normalized();
    f.set(kWRA[s], WRI + b.wrist_bar_half * bar);
    f.set(kWRB[s], WRI - b.wrist_bar_half * bar);

    // ELB = EJC + eo * t, t perpendicular to the humerus (so that (EJC - ELB) is
    // perpendicular to (EJC - SJC)), turned about the humerus until EJC lies in the chord
    // plane (ELB, SJC, construction point): t . (WRI - EJC) = eo (1 - h.r / |h|^2).
    {
      const double eo = off.elbow[s];
      const double d = s == 0 ? eo : -eo;
      const Vec3 h = SJC - EJC;
      const Vec3 r = WRI - EJC;
      const Vec3 n0 = -side * pose.humerus[s].R_lab_segment.col(1);  // lateral
      const Vec3 m0 = h.normalized().cross(n0);
      const double A = n0.dot(r), B = m0.dot(r);
      const double C = eo * (1 - h.dot(r) / h.squaredNorm());
      const double R = std::hypot(A, B);
      bool placed = false;
      if (std::abs(C) <= R) {
        const double base = std::atan2(B, A), delta = std::acos(C / R);
        double cands[2] = {base - delta, base + delta};
        if (std::cos(cands[1]) > std::cos(cands[0])) std::swap(cands[0], cands[1]);
        for (const double alpha : cands) {
          const Vec3 ELB = EJC + eo * (std::cos(alpha) * n0 + std::sin(alpha) * m0);
          const Vec3 n_arm = (SJC - ELB).cross(WRI - ELB).normalized();
          if ((EJC - ELB).dot(n_arm) * d < 0) {
            f.set(kELB[s], ELB);
            placed = true;
            break;
          }
        }
      }
      if (!placed) f.clear(kELB[s]);  // not constructible (never with the built-in motion)
    }

    // FIN: HO = chord(FIN, WJC, WRI, +ho): FIN = HO + ho * t, t perpendicular to HO - WJC
    // in the plane (WJC, HO, WRI), on the side that puts HO away from WRI.
    {
      const double ho = off.hand[s];
      const Vec3& HO = pose.hand_origin[s];
      const Vec3 t0 = perp(WRI - WJC, HO - WJC).normalized();
      for (const double sign : {1.0, -1.0}) {
        const Vec3 FIN = HO + sign * ho * t0;
        const Vec3 axis = WJC - FIN;
        if (perp(HO - FIN, axis).dot(perp(WRI - FIN, axis)) < 0) {
          f.set(kFIN[s], FIN);
          break;
        }
      }
    }
  }
  return f;
}

}  // namespace pigstream::clients
