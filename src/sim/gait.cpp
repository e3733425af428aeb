#include "mimu/sim/gait.hpp"

#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <numbers>

#include "mimu/math/euler.hpp"
#include "mimu/math/units.hpp"
#include "mimu/sim/random.hpp"

namespace mimu::sim {
namespace {

// Each model's own number, for the stance-anchor cache below.
std::atomic<std::uint64_t> g_next_gait_model{1};

const Vec3 kX(1, 0, 0), kY(0, 1, 0), kZ(0, 0, 1);
// Share of the stride over which the joint angles pass from the stance leg's
// to the swing's curves after a stance, and back before the next (at most
// half the swing): long enough that lift-off and landing stay gentle.
constexpr double kSwingPin = 0.3;
// The same for the foot's own hold on its target (what the leg's inverse
// kinematics cannot reach: the sideways offset, the reach beyond a straight
// knee), over a shorter window, since by then the leg has nearly reached it.
constexpr double kFootPin = 0.08;
// Share of the stance after which the hip passes over the ankle: the foot
// lands ahead of the body and pushes off behind it, the push-off reach
// lengthened by the heel rise (Novacheck 1998).
constexpr double kOverFoot = 0.4;
// Heel and toe (the metatarsal heads' rolling point) from the ankle along the
// foot, m: the foot's levers for the roll over the heel and the toes.
constexpr double kHeelM = 0.05, kToeM = 0.15;

// A periodic bump of the phase (von Mises shape), peak 1 at phase c: value
// and derivative with respect to the phase.
struct Val {
  double v = 0, d = 0;
  Val& operator+=(const Val& o) {
    v += o.v;
    d += o.d;
    return *this;
  }
};
Val bump(double phi, double c, double kappa, double amp) {
  const double a = 2 * std::numbers::pi * (phi - c);
  const double b = std::exp(kappa * (std::cos(a) - 1.0));
  return {amp * b, amp * b * (-kappa * 2 * std::numbers::pi * std::sin(a))};
}
Val cosine(double phi, double c, double amp, double harmonic = 1) {
  const double a = 2 * std::numbers::pi * harmonic * (phi - c);
  return {amp * std::cos(a), -amp * 2 * std::numbers::pi * harmonic * std::sin(a)};
}
Val constant(double c) {
  return {c, 0};
}

// Curves in degrees of the phase (right heel strike at phase 0), after the
// shape of normative sagittal gait curves (hip, knee, ankle).
Val hip_flexion(GaitKind k, double phi) {
  // Running: about 30 deg at contact, full extension of about -18 deg at
  // toe-off, peak flexion of about 42 deg late in the swing (Novacheck 1998).
  Val v = k == GaitKind::kWalking ? constant(12) : constant(12);
  v += k == GaitKind::kWalking ? cosine(phi, 0.90, 22) : cosine(phi, 0.85, 30);
  return v;
}
Val knee_flexion(GaitKind k, double phi) {
  Val v = constant(k == GaitKind::kWalking ? 5 : 12);
  if (k == GaitKind::kWalking) {
    v += bump(phi, 0.15, 20, 15);  // loading response
    v += bump(phi, 0.72, 12, 55);  // swing
  } else {
    // Stance: from about 20 deg at contact to 40-45 at mid-stance; swing:
    // a broad flexion to about 105 deg (Novacheck 1998), wide enough that the
    // foot swings through at up to twice the running speed, not more.
    v += bump(phi, 0.14, 5, 28);
    v += bump(phi, 0.68, 2.5, 95);
  }
  return v;
}
Val ankle_dorsiflexion(GaitKind k, double phi) {
  Val v;
  if (k == GaitKind::kWalking) {
    v += bump(phi, 0.07, 25, -5);
    v += bump(phi, 0.42, 10, 10);
    v += bump(phi, 0.63, 30, -18);
  } else {
    v += bump(phi, 0.05, 25, -10);
    v += bump(phi, 0.25, 15, 20);
    v += bump(phi, 0.45, 20, -25);
  }
  return v;
}
Val hip_abduction(double phi) {
  return cosine(phi, 0.2, 3);
}

// angle(t) = e(t) * curve(phi(t)) in radians, with its time derivative.
RotState scaled_axis(const Vec3& axis, double sign, const Val& c, double e, double de,
                     double dphi) {
  const double a = sign * math::kRadPerDeg * e * c.v;
  const double da = sign * math::kRadPerDeg * (de * c.v + e * c.d * dphi);
  return axis_rotation(axis, a, da);
}

}  // namespace

const std::array<std::string, kSegmentCount>& segment_names() {
  static const std::array<std::string, kSegmentCount> names = {
      "pelvis", "thigh_r", "shank_r", "foot_r", "thigh_l", "shank_l", "foot_l"};
  return names;
}

GaitModel::GaitModel(const GaitParams& p, std::uint64_t seed)
    : p_(p), id_(g_next_gait_model.fetch_add(1)) {
  const bool walk = p.kind == GaitKind::kWalking;
  if (!(p_.stride_hz > 0)) p_.stride_hz = walk ? 0.95 : 1.4;
  if (!(p_.speed_m_s > 0)) p_.speed_m_s = walk ? 1.3 : 3.2;
  if (!(p_.ramp_s > 0)) p_.ramp_s = 1e-3;
  if (!(p_.duty_factor > 0)) p_.duty_factor = walk ? 0.6 : 0.33;
  if (!(p_.touchdown_speed_m_s > 0)) p_.touchdown_speed_m_s = walk ? 0.25 : 0.6;
  gait_start_s_ = p_.initial_rest_s + (p_.functional_calibration ? fs_.total_s() : 0.0);
  if (!(p_.stop_ramp_s > 0)) p_.stop_ramp_s = 1e-3;
  if (std::isfinite(p_.stop_s)) {
    stop_s_ = std::max(p_.stop_s, gait_start_s_ + p_.ramp_s);
    if (!std::isnan(p_.restart_s)) restart_s_ = std::max(p_.restart_s, stop_s_ + p_.stop_ramp_s);
  }
  auto reach_at = [&](double knee_deg) {
    const double l1 = p_.thigh_m, l2 = p_.shank_m, k = math::kRadPerDeg * knee_deg;
    return std::sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * std::cos(k));
  };
  reach_bent_ = reach_at(20);
  reach_straight_ = reach_at(3);
  Rng rng(seed, 201);
  psi0_ = rng.uniform(-std::numbers::pi, std::numbers::pi);
  sigma_ = rng.uniform() < 0.5 ? -1.0 : 1.0;
  // Circle through the origin, tangent to the initial heading.
  centre_ = -p_.path_radius_m * Vec3(sigma_ * std::sin(psi0_), -sigma_ * std::cos(psi0_), 0);
}

namespace {
// The derivative at 0 from samples at -2h, -h, h, 2h: the five-point central
// difference, exact to h^4 (at h = 10 us far below the simulator's RK4).
double five_point(double m2, double m1, double p1, double p2, double h) {
  return (m2 - 8 * m1 + 8 * p1 - p2) / (12 * h);
}
constexpr double kDiffS = 1e-5;
}  // namespace

namespace {
// Whether phase() keeps its per-thread cache (set_phase_cache).
thread_local bool t_phase_cache_on = true;
// Time offset of neighbour j (0..3) of the rates' five-point differences.
double neighbour_dt(int j) {
  return kDiffS * (j < 2 ? j - 2 : j - 1);
}
}  // namespace

// The phases of the last few times asked for, per thread: the segments of a
// chain, their rotations and their poses all ask for the same times (the
// nodes of a chain simulated in step, SimChainSource), and each leg's
// inverse kinematics at five neighbouring times is most of the simulator's
// work. Keyed by the model and the time's exact bits, each part (the legs,
// the feet) computed once when first needed: the same code on the same
// inputs, so a hit returns exactly what computing anew would.
struct GaitModel::PhaseCache {
  struct Entry {
    std::uint64_t model = 0;  // GaitModel::id_; 0: empty
    std::uint64_t t_bits = 0;
    bool leg[2] = {false, false}, foot[2] = {false, false};
    Phase ph{};
    StanceIk ik[2];
  };
  // Enough for a sample's ten rotations at the default internal rate (10
  // kHz at 1 kHz) and its pose, for every node of a chain simulated in step.
  static constexpr std::size_t kEntries = 16;
  std::array<Entry, kEntries> entries{};
  std::size_t next = 0;
};

GaitModel::PhaseCache& GaitModel::thread_cache() {
  // On the heap: a large static thread-local block can keep a module that
  // links the library from loading.
  thread_local std::unique_ptr<PhaseCache> cache;
  if (!cache) cache = std::make_unique<PhaseCache>();
  return *cache;
}

void GaitModel::set_phase_cache(bool on) {
  t_phase_cache_on = on;
}

GaitModel::Phase GaitModel::phase(double t, int seg) const {
  // Only what segment `seg` needs (-1: everything): the pelvis no leg, a
  // thigh or shank its own leg's hip and knee, a foot its ankle too.
  const bool all = seg < 0;
  const bool legs[2] = {all || (seg >= 1 && seg <= 3), all || seg >= 4};
  const bool feet[2] = {all || seg == 3, all || seg == 6};
  if (!t_phase_cache_on) {
    Phase ph = base_phase(t);
    StanceIk ik[2];
    for (int side = 0; side < 2; ++side)
      if (legs[side]) leg_phase(t, ph, side, ik[side]);
    for (int side = 0; side < 2; ++side)
      if (feet[side]) foot_phase(ph, side, ik[side]);
    return ph;
  }
  PhaseCache& c = thread_cache();
  const auto bits = std::bit_cast<std::uint64_t>(t);
  PhaseCache::Entry* e = nullptr;
  for (PhaseCache::Entry& x : c.entries)
    if (x.model == id_ && x.t_bits == bits) e = &x;
  if (!e) {
    e = &c.entries[c.next];
    c.next = (c.next + 1) % PhaseCache::kEntries;
    e->model = id_;
    e->t_bits = bits;
    e->leg[0] = e->leg[1] = e->foot[0] = e->foot[1] = false;
    e->ph = base_phase(t);
  }
  for (int side = 0; side < 2; ++side) {
    if ((legs[side] || feet[side]) && !e->leg[side]) {
      leg_phase(t, e->ph, side, e->ik[side]);
      e->leg[side] = true;
    }
    if (feet[side] && !e->foot[side]) {
      foot_phase(e->ph, side, e->ik[side]);
      e->foot[side] = true;
    }
  }
  return e->ph;
}

void GaitModel::foot_phase(Phase& ph, int side, const StanceIk& ik) const {
  const double phi = ph.phi + 0.5 * side;
  const Val c = ankle_dorsiflexion(p_.kind, phi);
  const Timed curve{ph.e * c.v, ph.de * c.v + ph.e * c.d * ph.dphi};
  ph.ankle_flex[side] = curve;
  ph.ankle_inv[side] = ph.ankle_rot[side] = Timed{};
  const Timed h = stance_hold(ph, side, swing_blend());
  const Timed b{ph.e * h.v, ph.de * h.v + ph.e * h.d};
  if (b.v <= 0) return;
  // Through the stance the ankle is whatever keeps the foot planted
  // (heading and pitch from the ground, no roll) under the shank, blended
  // by the stance hold so that it joins the curve in the swing; rates by
  // central difference, as the stance leg's, at the same neighbouring
  // times, whose inverse kinematics leg_phase kept: its stance hold is this
  // one (the base phase's alone), so the leg kept them whenever b > 0.
  constexpr double dt = kDiffS;
  Vec3 at[4];
  for (int j = 0; j < 4; ++j) {
    Phase pj = ik.at[j];
    double hip = 0, knee = 0;
    stance_leg_angles(pj, side, ik.hip[j], ik.knee[j], hip, knee);
    pj.hip_flex[side] = {hip, 0};
    pj.knee_flex[side] = {knee, 0};
    at[j] = planted_ankle(pj, side);
  }
  const Vec3 a0 = planted_ankle(ph, side);
  auto blend = [&](const Timed& n, int i) {
    const Timed kk{a0[i], five_point(at[0][i], at[1][i], at[2][i], at[3][i], dt)};
    return Timed{(1 - b.v) * n.v + b.v * kk.v, (1 - b.v) * n.d + b.v * kk.d + b.d * (kk.v - n.v)};
  };
  ph.ankle_flex[side] = blend(curve, 0);
  ph.ankle_inv[side] = blend(Timed{}, 1);
  ph.ankle_rot[side] = blend(Timed{}, 2);
}

Vec3 GaitModel::planted_ankle(const Phase& ph, int side) const {
  // The shank from the chain, the foot at its heading on the ground and its
  // pitch: the ankle rotation between them as ISB ankle angles (Z X Y in
  // ISB axes, i.e. about the sim's -y, x, z), so that its first angle is
  // the dorsiflexion the body layer reads.
  double psi = 0, at_m = 0;
  stance_anchor(side, ph.phi, &psi, &at_m);
  const RotState shank = compose(compose(pelvis(ph), thigh(ph, side)), knee(ph, side));
  const Quat foot = math::quat_multiply<double>(
      axis_rotation(kZ, psi, 0).q,
      axis_rotation(kY, math::kRadPerDeg * foot_pitch_deg(ph, side).v, 0).q);
  const Quat rel = math::quat_multiply<double>(math::quat_conjugate<double>(shank.q), foot);
  const double h = std::sqrt(0.5);
  const Quat to_isb(h, h, 0, 0);
  const Quat rel_isb = math::quat_multiply<double>(
      math::quat_multiply<double>(math::quat_conjugate<double>(to_isb), rel), to_isb);
  const auto e = math::euler_zxy_from_quat<double>(rel_isb);
  return Vec3(e.yaw, e.pitch, e.roll) / math::kRadPerDeg;
}

void GaitModel::stance_leg_angles(const Phase& ph, int side, double ik_hip, double ik_knee,
                                  double& hip, double& knee) const {
  // The leg's hip and knee (values only) as leg_phase blends them, from the
  // inverse kinematics' ik_hip and ik_knee at ph.
  const double phi = ph.phi + 0.5 * side;
  const double h = ph.e * stance_hold(ph, side, swing_blend()).v;
  hip = ph.e * hip_flexion(p_.kind, phi).v;
  knee = ph.e * knee_flexion(p_.kind, phi).v;
  if (h <= 0) return;
  hip = (1 - h) * hip + h * ik_hip;
  knee = (1 - h) * knee + h * ik_knee;
}

void GaitModel::leg_phase(double t, Phase& ph, int side, StanceIk& ik) const {
  const double phi = ph.phi + 0.5 * side;
  auto timed = [&](const Val& c) { return Timed{ph.e * c.v, ph.de * c.v + ph.e * c.d * ph.dphi}; };
  const Timed hip = timed(hip_flexion(p_.kind, phi)), kn = timed(knee_flexion(p_.kind, phi));
  ph.hip_flex[side] = hip;
  ph.knee_flex[side] = kn;
  const Timed h = stance_hold(ph, side, swing_blend());
  const Timed b{ph.e * h.v, ph.de * h.v + ph.e * h.d};
  if (b.v <= 0) return;
  // The stance leg's angles and their rates (central difference: the
  // inverse kinematics is smooth, and at 10 us the difference is exact to
  // far below the simulator's integration error).
  constexpr double dt = kDiffS;
  double hip0 = 0, knee0 = 0;
  stance_leg(ph, side, hip0, knee0);
  for (int j = 0; j < 4; ++j) {
    ik.at[j] = base_phase(t + neighbour_dt(j));
    stance_leg(ik.at[j], side, ik.hip[j], ik.knee[j]);
  }
  const Timed ih{hip0, five_point(ik.hip[0], ik.hip[1], ik.hip[2], ik.hip[3], dt)},
      ikn{knee0, five_point(ik.knee[0], ik.knee[1], ik.knee[2], ik.knee[3], dt)};
  auto blend = [&](const Timed& n, const Timed& k) {
    return Timed{(1 - b.v) * n.v + b.v * k.v, (1 - b.v) * n.d + b.v * k.d + b.d * (k.v - n.v)};
  };
  ph.hip_flex[side] = blend(hip, ih);
  ph.knee_flex[side] = blend(kn, ikn);
}

namespace {

// The anchor of the stance each side stood in last, per thread: it is the
// same for every sample of a stance (and for the neighbouring times of the
// rates' differences), and computing it (the ramp's inverse, the path and
// the pelvis at mid-stance) took most of the simulator's time.
struct StanceAnchorCache {
  std::uint64_t model = 0;  // GaitModel::id_; 0: empty
  double stance = 0;
  Vec3 hip = Vec3::Zero();
  double heading = 0, distance = 0;
};
thread_local std::array<StanceAnchorCache, 2> t_stance_anchor;

}  // namespace

Vec3 GaitModel::stance_anchor(int side, double phi, double* heading, double* distance) const {
  const double d = p_.duty_factor;
  const double u = phi + 0.5 * side;
  // The stance under way or just ended until mid-swing, the next after.
  const double f = u - std::floor(u);
  const double n = std::floor(u) + (f < 0.5 * (1 + d) ? 0.0 : 1.0);
  StanceAnchorCache& c = t_stance_anchor[static_cast<std::size_t>(side)];
  if (c.model != id_ || c.stance != n) {
    const double mid = n + kOverFoot * d - 0.5 * side;
    const Phase ph = base_phase(time_at_phase(mid));
    c.model = id_;
    c.stance = n;
    c.heading = ph.psi;
    c.distance = ph.s;
    c.hip =
        pelvis_offset(ph) +
        math::rotate<double>(
            pelvis(ph).q, Vec3(0, side == 0 ? -p_.pelvis_half_width_m : p_.pelvis_half_width_m, 0));
  }
  if (heading) *heading = c.heading;
  if (distance) *distance = c.distance;
  return Vec3(c.hip[0], c.hip[1], p_.ankle_height_m);
}

Vec3 GaitModel::chord(double from_m, double to_m) const {
  // 2 r sin(half the turn) along the mean heading: exact, and free of the
  // cancellation of subtracting two points far out on a large circle.
  const double r = p_.path_radius_m;
  const double mean = psi0_ + sigma_ * (from_m + to_m) / (2 * r);
  return 2 * r * std::sin((to_m - from_m) / (2 * r)) * Vec3(std::cos(mean), std::sin(mean), 0);
}

Vec3 GaitModel::stance_target(const Phase& ph, int side) const {
  double psi = 0, at_m = 0;
  const Vec3 off = stance_anchor(side, ph.phi, &psi, &at_m);
  const Vec3 a = chord(ph.s, at_m) + off;  // from the path point at ph
  // The foot pivots about its heel while the toes are up and about its toes
  // once the heel rises; flat, both touch. Foot frame: x forward, z up, the
  // ankle at the origin.
  const double g = math::kRadPerDeg * foot_pitch_deg(ph, side).v;
  const Vec3 pivot =
      g < 0 ? Vec3(-kHeelM, 0, -p_.ankle_height_m) : Vec3(kToeM, 0, -p_.ankle_height_m);
  const Vec3 r(-pivot[0] * std::cos(g) - pivot[2] * std::sin(g), 0,
               pivot[0] * std::sin(g) - pivot[2] * std::cos(g));
  const Vec3 local = pivot + r;  // the ankle from where it stands flat
  const Vec3 fwd(std::cos(psi), std::sin(psi), 0), left(-std::sin(psi), std::cos(psi), 0);
  return a + local[0] * fwd + local[1] * left + Vec3(0, 0, local[2]);
}

void GaitModel::stance_leg(const Phase& ph, int side, double& hip, double& knee) const {
  const double phi = ph.phi + 0.5 * side;
  const RotState pel = pelvis(ph);
  const Vec3 joint =
      pelvis_offset(ph) +
      math::rotate<double>(
          pel.q, Vec3(0, side == 0 ? -p_.pelvis_half_width_m : p_.pelvis_half_width_m, 0));
  const RotState plane =
      compose(pel, scaled_axis(kX, side == 0 ? -1 : 1, hip_abduction(phi), ph.e, ph.de, ph.dphi));
  const Vec3 d = math::rotate_inverse<double>(plane.q, Vec3(stance_target(ph, side) - joint));
  // In the thigh's plane (x forward, z up): ankle = l1 (sin h, -cos h) +
  // l2 (sin(h - k), -cos(h - k)).
  const double l1 = p_.thigh_m, l2 = p_.shank_m;
  // Beyond the reach of a knee bent 20 deg the reach saturates smoothly
  // (tanh) short of a knee bent 3 deg (reach_bent_, reach_straight_): the
  // acos below is steep at a straight knee, and the foot's own hold covers
  // the rest.
  const double r0 = reach_bent_, r1 = reach_straight_;
  double reach = std::hypot(d[0], d[2]);
  if (reach > r0) reach = r0 + (r1 - r0) * std::tanh((reach - r0) / (r1 - r0));
  const double c = std::clamp((reach * reach - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0);
  const double k = std::acos(c);
  const double beta = std::atan2(d[0], -d[2]);
  hip = (beta + std::atan2(l2 * std::sin(k), l1 + l2 * std::cos(k))) / math::kRadPerDeg;
  knee = k / math::kRadPerDeg;
}

double GaitModel::gait_integral(double t) const {
  double i = p_.ramp_s * min_jerk_integral((t - gait_start_s_) / p_.ramp_s);
  if (std::isfinite(stop_s_)) {
    i -= p_.stop_ramp_s * min_jerk_integral((t - stop_s_) / p_.stop_ramp_s);
    if (std::isfinite(restart_s_)) i += p_.ramp_s * min_jerk_integral((t - restart_s_) / p_.ramp_s);
  }
  return i;
}

double GaitModel::time_shift_s() const {
  // Full gait from restart_s + ramp_s in both: the time the uninterrupted
  // gait walked as far is earlier by the rest and half of each ramp.
  if (!std::isfinite(restart_s_)) return 0.0;
  return restart_s_ - stop_s_ + 0.5 * (p_.ramp_s - p_.stop_ramp_s);
}

GaitModel::Phase GaitModel::base_phase(double t) const {
  Phase ph{};
  const double u = (t - gait_start_s_) / p_.ramp_s;
  const Profile pr = min_jerk(u);
  ph.e = pr.s;
  ph.de = pr.ds / p_.ramp_s;
  if (std::isfinite(stop_s_)) {
    // The envelope is the start's ramp, less the stop's, plus the walk
    // on's: 1 - 1 = 0 exactly once stopped.
    const Profile d = min_jerk((t - stop_s_) / p_.stop_ramp_s);
    ph.e -= d.s;
    ph.de -= d.ds / p_.stop_ramp_s;
    if (std::isfinite(restart_s_)) {
      const Profile r = min_jerk((t - restart_s_) / p_.ramp_s);
      ph.e += r.s;
      ph.de += r.ds / p_.ramp_s;
    }
  }
  const double integral = gait_integral(t);  // seconds of full gait
  ph.phi = p_.stride_hz * integral;
  ph.dphi = p_.stride_hz * ph.e;
  ph.s = p_.speed_m_s * integral;
  ph.psi = psi0_ + sigma_ * ph.s / p_.path_radius_m;
  ph.dpsi = sigma_ * p_.speed_m_s * ph.e / p_.path_radius_m;
  functional_angles(t, ph);
  ph.pelvis = pelvis_rotation(ph);
  return ph;
}

double GaitModel::time_at_phase(double phi) const {
  if (phi <= 0) return gait_start_s_;
  const double per_ramp = p_.stride_hz * p_.ramp_s;  // phase per unit of min_jerk_integral
  if (std::isfinite(stop_s_) && phi / p_.stride_hz > gait_integral(stop_s_)) {
    // Reached in the stop or after it: the envelope's integral is
    // non-decreasing, so bisect over the stop, the rest and the walk on's
    // ramp, or add the time at full gait after it.
    const double target = phi / p_.stride_hz;
    const double end =
        std::isfinite(restart_s_) ? restart_s_ + p_.ramp_s : stop_s_ + p_.stop_ramp_s;
    if (std::isfinite(restart_s_) && target >= gait_integral(end))
      return end + (target - gait_integral(end));
    double lo = stop_s_, hi = end;
    for (int i = 0; i < 60; ++i) {
      const double mid = 0.5 * (lo + hi);
      (gait_integral(mid) < target ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
  }
  if (phi >= 0.5 * per_ramp) return gait_start_s_ + 0.5 * p_.ramp_s + phi / p_.stride_hz;
  // Inside the ramp: min_jerk_integral is increasing, so bisect.
  double lo = 0, hi = 1;
  for (int i = 0; i < 50; ++i) {
    const double mid = 0.5 * (lo + hi);
    (per_ramp * min_jerk_integral(mid) < phi ? lo : hi) = mid;
  }
  return gait_start_s_ + 0.5 * (lo + hi) * p_.ramp_s;
}

bool GaitModel::stance(int side, double t) const {
  const Phase ph = base_phase(t);
  if (ph.e <= 0) return true;
  const double u = ph.phi + 0.5 * side;
  return u - std::floor(u) < p_.duty_factor;
}

Vec3 GaitModel::heel_pad(int side, double t, double phi) const {
  // The heel lands at touchdown_speed_m_s straight down and the pad stops
  // it: x(s) = v s exp(-(s / tau)^2) after touchdown (s > 0), a dip of
  // 0.43 v tau and back, the deceleration peaking at 1.9 v / tau after
  // 0.45 tau. Before it, the foot closes in on the ground faster than the
  // chain by v s w(s), w a minimum-jerk window from 0 to 1 over approach_s.
  // Position, velocity and acceleration are continuous at touchdown (an
  // impact force rises over milliseconds, not in a step).
  const double u = phi + 0.5 * side;
  const double n = std::round(u);
  if (n < 1) return Vec3::Zero();
  const double s = t - time_at_phase(n - 0.5 * side);
  const double v = -p_.touchdown_speed_m_s, tau = p_.heel_pad_s;
  constexpr double approach_s = 0.08;
  if (s < 0) {
    if (s <= -approach_s) return Vec3::Zero();
    return Vec3(0, 0, v * s * min_jerk(1 + s / approach_s).s);
  }
  const double x = s / tau;
  if (x > 6) return Vec3::Zero();  // exp(-36)
  return Vec3(0, 0, v * s * std::exp(-x * x));
}

void GaitModel::functional_angles(double t, Phase& ph) const {
  ph.functional = false;
  for (int i = 0; i < 2; ++i) ph.hip[i] = ph.dhip[i] = ph.knee[i] = ph.dknee[i] = 0;
  for (int i = 0; i < 2; ++i) ph.ankle[i] = ph.dankle[i] = 0;
  if (!p_.functional_calibration) return;
  double tau = t - p_.initial_rest_s;
  // n humps of sin^2 over a window of length T: zero angle and rate at both
  // ends, so the movement joins the rests smoothly.
  auto humps = [](double tt, double length, int n, double& g, double& dg) {
    const double a = std::numbers::pi * n * tt / length;
    g = std::sin(a) * std::sin(a);
    dg = std::numbers::pi * n / length * std::sin(2 * a);
  };
  double g = 0, dg = 0;
  for (int side = 0; side < 2; ++side) {
    if (tau >= 0 && tau < fs_.swing_s) {
      // Hip flexion swing of one leg, the knee following loosely; the other
      // leg stands straight.
      humps(tau, fs_.swing_s, fs_.swings, g, dg);
      ph.functional = true;
      ph.hip[side] = 40 * math::kRadPerDeg * g;
      ph.dhip[side] = 40 * math::kRadPerDeg * dg;
      ph.knee[side] = 45 * math::kRadPerDeg * g * g;
      ph.dknee[side] = 45 * math::kRadPerDeg * 2 * g * dg;
      return;
    }
    tau -= fs_.swing_s + fs_.pause_s;
  }
  if (tau >= 0 && tau < fs_.squat_s) {
    // Squats with the feet flat: ankle dorsiflexion = knee - hip flexion.
    humps(tau, fs_.squat_s, fs_.squats, g, dg);
    ph.functional = true;
    for (int side = 0; side < 2; ++side) {
      ph.hip[side] = 70 * math::kRadPerDeg * g;
      ph.dhip[side] = 70 * math::kRadPerDeg * dg;
      ph.knee[side] = 100 * math::kRadPerDeg * g;
      ph.dknee[side] = 100 * math::kRadPerDeg * dg;
      ph.ankle[side] = 30 * math::kRadPerDeg * g;
      ph.dankle[side] = 30 * math::kRadPerDeg * dg;
    }
  }
}

LegAngles GaitModel::leg_angles(int side, double t) const {
  const Phase ph = phase(t);
  const double phi = ph.phi + 0.5 * side;
  LegAngles a;
  a.hip_flexion = ph.hip_flex[side].v + ph.hip[side] / math::kRadPerDeg;
  a.hip_abduction = ph.e * hip_abduction(phi).v;
  a.knee_flexion = ph.knee_flex[side].v + ph.knee[side] / math::kRadPerDeg;
  a.ankle_dorsiflexion = ph.ankle_flex[side].v + ph.ankle[side] / math::kRadPerDeg;
  return a;
}

RotState GaitModel::pelvis_rotation(const Phase& ph) const {
  // Heading plus pelvic rotation (about z), tilt (about the lateral y) and
  // obliquity (about the forward x), all with the stride.
  const double amp = p_.kind == GaitKind::kWalking ? 1.0 : 1.5;
  const Val rot = cosine(ph.phi, 0.0, 5 * amp);
  const double a = ph.psi + math::kRadPerDeg * ph.e * rot.v;
  const double da = ph.dpsi + math::kRadPerDeg * (ph.de * rot.v + ph.e * rot.d * ph.dphi);
  RotState st = axis_rotation(kZ, a, da);
  st = compose(st, scaled_axis(kY, 1, cosine(ph.phi, 0.1, 2 * amp, 2), ph.e, ph.de, ph.dphi));
  // Obliquity: in right mid-stance (phase 0.25) the pelvis drops on the
  // swinging left side, so its left side is lowest at 0.25 and highest at
  // 0.75 (left mid-stance).
  st = compose(st, scaled_axis(kX, 1, cosine(ph.phi, 0.75, 4 * amp), ph.e, ph.de, ph.dphi));
  return st;
}

RotState GaitModel::thigh(const Phase& ph, int side) const {
  const double phi = ph.phi + 0.5 * side;
  // Positive rotation about +y swings a hanging limb backwards, so flexion
  // is negative; abduction moves the right leg to -y, the left to +y.
  RotState st = scaled_axis(kX, side == 0 ? -1 : 1, hip_abduction(phi), ph.e, ph.de, ph.dphi);
  st = compose(st, axis_rotation(kY, -math::kRadPerDeg * ph.hip_flex[side].v,
                                 -math::kRadPerDeg * ph.hip_flex[side].d));
  if (ph.functional) st = compose(st, axis_rotation(kY, -ph.hip[side], -ph.dhip[side]));
  return st;
}

RotState GaitModel::knee(const Phase& ph, int side) const {
  RotState st = axis_rotation(kY, math::kRadPerDeg * ph.knee_flex[side].v,
                              math::kRadPerDeg * ph.knee_flex[side].d);
  if (ph.functional) st = compose(st, axis_rotation(kY, ph.knee[side], ph.dknee[side]));
  return st;
}

double GaitModel::swing_blend() const {
  // The two windows (after one stance, before the next) must not overlap.
  return std::min(kSwingPin, 0.5 * (1 - p_.duty_factor));
}

GaitModel::Timed GaitModel::stance_hold(const Phase& ph, int side, double window) const {
  const double u = ph.phi + 0.5 * side, f = u - std::floor(u), d = p_.duty_factor;
  if (f < d) return {1, 0};
  const Profile off = min_jerk(1 - (f - d) / window), on = min_jerk((f - (1 - window)) / window);
  if (off.s >= on.s) return {off.s, -off.ds / window * ph.dphi};
  return {on.s, on.ds / window * ph.dphi};
}

GaitModel::Timed GaitModel::foot_pitch_deg(const Phase& ph, int side) const {
  // The standing foot's pitch (about its lateral axis, positive heel up):
  // heel strike with the toes up, foot flat from 20 % of the stance, heel
  // rise from half the stance to the push-off (Perry & Burnfield 2010).
  const bool walk = p_.kind == GaitKind::kWalking;
  const double strike = walk ? -20 : -15, push_off = walk ? 30 : 30;
  const double u = ph.phi + 0.5 * side, d = p_.duty_factor;
  // In the swing, the pitch the foot is let go at (the push-off) or caught
  // at (the next strike).
  const double f = u - std::floor(u);
  const double s = f < d ? f / d : (f < 0.5 * (1 + d) ? 1.0 : 0.0);  // stance fraction
  const double ds = f < d ? ph.dphi / d : 0.0;
  const Profile a = min_jerk(s / 0.2), b = min_jerk((s - 0.5) / 0.5);
  return {strike * (1 - a.s) + push_off * b.s, (-strike * a.ds / 0.2 + push_off * b.ds / 0.5) * ds};
}

RotState GaitModel::ankle(const Phase& ph, int side) const {
  const double k = math::kRadPerDeg;
  const Timed a = ph.ankle_flex[side], b = ph.ankle_inv[side], c = ph.ankle_rot[side];
  RotState st = axis_rotation(kY, -k * a.v, -k * a.d);
  if (b.v != 0 || b.d != 0 || c.v != 0 || c.d != 0)
    st = compose(compose(st, axis_rotation(kX, k * b.v, k * b.d)),
                 axis_rotation(kZ, k * c.v, k * c.d));
  if (ph.functional) st = compose(st, axis_rotation(kY, -ph.ankle[side], -ph.dankle[side]));
  return st;
}

RotState GaitModel::segment_rotation(int seg, double t) const {
  const Phase ph = phase(t, seg);
  RotState st = pelvis(ph);
  if (seg == 0) return st;
  const int side = seg <= 3 ? 0 : 1;
  const int depth = seg <= 3 ? seg : seg - 3;  // 1 thigh, 2 shank, 3 foot
  st = compose(st, thigh(ph, side));
  if (depth >= 2) st = compose(st, knee(ph, side));
  if (depth >= 3) st = compose(st, ankle(ph, side));
  return st;
}

Vec3 GaitModel::path_point(const Phase& ph) const {
  const double r = p_.path_radius_m;
  return centre_ + r * Vec3(sigma_ * std::sin(ph.psi), -sigma_ * std::cos(ph.psi), 0);
}

Vec3 GaitModel::pelvis_offset(const Phase& ph) const {
  const Vec3 left(-std::sin(ph.psi), std::cos(ph.psi), 0);
  const bool walk = p_.kind == GaitKind::kWalking;
  // Two vertical oscillations per stride; lateral sway once per stride, the
  // pelvis over the standing foot: furthest right in right mid-stance
  // (phase 0.25), furthest left in left mid-stance. Walking vaults over the
  // stiff stance leg, highest in mid-stance; running compresses the stance
  // leg like a spring, lowest in mid-stance and highest in the flight, about
  // 8 cm below and up to standing height (Novacheck 1998).
  const double bounce =
      walk ? 0.02 * std::cos(4 * std::numbers::pi * (ph.phi - 0.3))
           : -0.055 - 0.02 * std::cos(4 * std::numbers::pi * (ph.phi - kOverFoot * p_.duty_factor));
  const double sway = -(walk ? 0.025 : 0.015) * std::sin(2 * std::numbers::pi * ph.phi);
  const double height = p_.thigh_m + p_.shank_m + p_.ankle_height_m;
  Vec3 p = Vec3(0, 0, height) + ph.e * (bounce * Vec3(0, 0, 1) + sway * left);
  if (ph.functional && ph.hip[0] > 0 && ph.hip[1] > 0) {
    // Squatting: the pelvis drops and moves back so that the ankles stay put.
    const double h = ph.hip[0], k = ph.knee[0];
    const Vec3 forward(std::cos(ph.psi), std::sin(ph.psi), 0);
    p += Vec3(0, 0, p_.thigh_m * (std::cos(h) - 1) + p_.shank_m * (std::cos(k - h) - 1));
    p -= forward * (p_.thigh_m * std::sin(h) - p_.shank_m * std::sin(k - h));
  }
  return p;
}

Vec3 GaitModel::chain_pose(const Phase& ph, int seg, RotState* rot) const {
  Vec3 p = path_point(ph) + pelvis_offset(ph);
  RotState st = pelvis(ph);
  if (seg == 0) {
    if (rot) *rot = st;
    return p;
  }
  const int side = seg <= 3 ? 0 : 1;
  const int depth = seg <= 3 ? seg : seg - 3;
  p += math::rotate<double>(
      st.q, Vec3(0, side == 0 ? -p_.pelvis_half_width_m : p_.pelvis_half_width_m, 0));
  st = compose(st, thigh(ph, side));
  if (depth >= 2) {
    p += math::rotate<double>(st.q, Vec3(0, 0, -p_.thigh_m));
    st = compose(st, knee(ph, side));
  }
  if (depth >= 3) {
    p += math::rotate<double>(st.q, Vec3(0, 0, -p_.shank_m));
    st = compose(st, ankle(ph, side));
  }
  if (rot) *rot = st;
  return p;
}

Vec3 GaitModel::segment_pose(int seg, double t, RotState* rot) const {
  const Phase ph = phase(t, seg);
  Vec3 p = chain_pose(ph, seg, rot);
  if ((seg != 3 && seg != 6) || ph.e <= 0) return p;
  // The foot stands where it landed: through its stance its ankle is held at
  // the stance's anchor; it is let go over the first swing_pin of the swing
  // and caught again over the last, so that the foot lifts off and lands
  // with zero velocity and acceleration relative to the ground, plus the
  // heel pad's impact. Before the gait reaches full amplitude the hold is
  // scaled by the gait envelope, so that the rest stays still.
  const int side = seg == 3 ? 0 : 1;
  p += ph.e * stance_hold(ph, side, kFootPin).v * (path_point(ph) + stance_target(ph, side) - p);
  p += ph.e * heel_pad(side, t, ph.phi);
  return p;
}

}  // namespace mimu::sim
