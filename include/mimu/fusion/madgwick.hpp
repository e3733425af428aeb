// Madgwick's MARG filter (S. Madgwick, 2010), a baseline for side-by-side
// figures. It works internally in NWU (x on magnetic north, z up), as the
// original code does, and reports orientation relative to ENU.
//
// BROAD's published figures come from Madgwick's original C code, which has a
// known slip: the variables it calls 2b_x and 2b_z hold b_x and b_z, so its
// magnetometer objective uses half the reference field. `original_form`
// (default true) keeps that slip so the published figures are reproduced;
// false gives the corrected objective.
#pragma once

#include <cmath>

#include "mimu/fusion/filter.hpp"
#include "mimu/fusion/initial_orientation.hpp"

namespace mimu::fusion {

struct MadgwickParams {
  double beta = 0.12;         // gradient-descent gain (BROAD's best single value)
  bool original_form = true;  // keep the original code's half-field slip
  bool start_from_first_sample = true;
  // BROAD's start recipe (shared/data/broad/README.md) instead of TRIAD. Only
  // for reproducing BROAD's published figures (config/madgwick_broad.json):
  // it is BROAD's convention, not a general start, and on a recording that
  // does not start level it starts tens of degrees off.
  bool broad_start = false;
};

/// BROAD's start (shared/data/broad/README.md): z = acc, x = (z x -mag) x z,
/// y = z x x, R = [x y z] as columns, converted to a quaternion. Both
/// baselines offer it (broad_start) so that BROAD's published figures are
/// reproduced. The result is the baselines' internal (NWU-type) state.
template <typename T>
math::Quat<T> broad_start_quaternion(const math::Vec3<T>& acc, const math::Vec3<T>& mag) {
  const math::Vec3<T>& z = acc;
  const math::Vec3<T> x = z.cross(-mag).cross(z);
  const math::Vec3<T> y = z.cross(x);
  math::Mat3<T> r;
  r.col(0) = x / x.norm();
  r.col(1) = y / y.norm();
  r.col(2) = z / z.norm();
  math::Quat<T> q;
  q[0] = std::sqrt(std::max(T(0), (T(1) + r.trace()) / T(4)));
  q[1] = std::copysign(std::sqrt(std::max(T(0), (T(1) + r(0, 0) - r(1, 1) - r(2, 2)) / T(4))),
                       r(2, 1) - r(1, 2));
  q[2] = std::copysign(std::sqrt(std::max(T(0), (T(1) - r(0, 0) + r(1, 1) - r(2, 2)) / T(4))),
                       r(0, 2) - r(2, 0));
  q[3] = std::copysign(std::sqrt(std::max(T(0), (T(1) - r(0, 0) - r(1, 1) + r(2, 2)) / T(4))),
                       r(1, 0) - r(0, 1));
  return math::quat_normalized(q);
}

/// NWU orientation to ENU: a +90 degree turn about the vertical.
template <typename T>
math::Quat<T> nwu_to_enu(const math::Quat<T>& q_nwu) {
  const T h = T(std::sqrt(0.5));
  return math::quat_multiply(math::Quat<T>(h, T(0), T(0), h), q_nwu);
}

template <typename T>
math::Quat<T> enu_to_nwu(const math::Quat<T>& q_enu) {
  const T h = T(std::sqrt(0.5));
  return math::quat_multiply(math::Quat<T>(h, T(0), T(0), -h), q_enu);
}

/// The general start (TRIAD, initial_orientation.hpp) in the baselines'
/// internal NWU frame: acc up, the field's horizontal part on north.
template <typename T>
math::Quat<T> start_triad_nwu(const math::Vec3<T>& acc, const math::Vec3<T>& mag) {
  math::Quat<T> q = math::identity_quat<T>();
  if (!orientation_from_acc_mag(acc, mag, q)) orientation_from_acc(acc, q);
  return enu_to_nwu(q);
}

/// Everything of Madgwick's filter that changes while it runs.
template <typename T>
struct MadgwickState {
  typename InputGate<T>::State gate;
  Quat<T> q = math::identity_quat<T>();  // sensor -> NWU
  bool started = false;
  std::uint32_t flags = 0;
};

template <typename T>
class Madgwick final : public OrientationFilter<T> {
 public:
  explicit Madgwick(MadgwickParams p = {}) : p_(p) {}

  void reset() override { st_ = {}; }
  const MadgwickState<T>& state() const { return st_; }
  void set_state(const MadgwickState<T>& st) { st_ = st; }
  /// Madgwick's filter has no internal state beyond its quaternion.
  void visit_internal_states(StateVisitor<T>&) const override {}
  const char* name() const override { return "madgwick"; }
  bool initialised() const override { return st_.started; }
  Quat<T> quaternion() const override { return nwu_to_enu(st_.q); }
  std::uint32_t flags() const override { return st_.flags; }
  const MadgwickParams& params() const { return p_; }

  void update(const ImuSample<T>& s) override {
    const auto g = gate_.check(s, st_.gate);
    st_.flags = g.flags;
    if (!g.use_gyr) return;
    if (!st_.started) {
      st_.started = true;
      if (p_.start_from_first_sample && g.use_acc && g.use_mag) {
        st_.q =
            p_.broad_start ? broad_start_quaternion(s.acc, s.mag) : start_triad_nwu(s.acc, s.mag);
      }
      return;  // the first sample only sets the state
    }
    step(s, g.dt, g.use_acc, g.use_mag);
  }

 private:
  void step(const ImuSample<T>& s, T dt, bool use_acc, bool use_mag) {
    T q0 = st_.q[0], q1 = st_.q[1], q2 = st_.q[2], q3 = st_.q[3];
    // Rate of change of the quaternion from the gyro: 0.5 q (x) [0, w].
    const T gx = s.gyr[0], gy = s.gyr[1], gz = s.gyr[2];
    T d0 = T(0.5) * (-q1 * gx - q2 * gy - q3 * gz);
    T d1 = T(0.5) * (q0 * gx + q2 * gz - q3 * gy);
    T d2 = T(0.5) * (q0 * gy - q1 * gz + q3 * gx);
    T d3 = T(0.5) * (q0 * gz + q1 * gy - q2 * gx);
    if (use_acc) {
      const Vec3<T> a = s.acc / s.acc.norm();
      // Gradient of the gravity objective f_g = C^T [0 0 1] - a.
      const T fg1 = T(2) * (q1 * q3 - q0 * q2) - a[0];
      const T fg2 = T(2) * (q0 * q1 + q2 * q3) - a[1];
      const T fg3 = T(2) * (T(0.5) - q1 * q1 - q2 * q2) - a[2];
      T s0 = -T(2) * q2 * fg1 + T(2) * q1 * fg2;
      T s1 = T(2) * q3 * fg1 + T(2) * q0 * fg2 - T(4) * q1 * fg3;
      T s2 = -T(2) * q0 * fg1 + T(2) * q3 * fg2 - T(4) * q2 * fg3;
      T s3 = T(2) * q1 * fg1 + T(2) * q2 * fg2;
      if (use_mag) {
        const Vec3<T> m = s.mag / s.mag.norm();
        // Reference field in the earth frame: the measured field rotated into
        // it, its horizontal part put on north.
        const Vec3<T> h = math::rotate(st_.q, m);
        T bx2 = std::sqrt(h[0] * h[0] + h[1] * h[1]);  // "2 b_x" in the original
        T bz2 = h[2];                                  // "2 b_z" in the original
        if (!p_.original_form) {
          bx2 *= T(2);
          bz2 *= T(2);
        }
        // f_b = C^T [b_x 0 b_z] - m, written with the doubled names.
        const T fb1 = bx2 * (T(0.5) - q2 * q2 - q3 * q3) + bz2 * (q1 * q3 - q0 * q2) - m[0];
        const T fb2 = bx2 * (q1 * q2 - q0 * q3) + bz2 * (q0 * q1 + q2 * q3) - m[1];
        const T fb3 = bx2 * (q0 * q2 + q1 * q3) + bz2 * (T(0.5) - q1 * q1 - q2 * q2) - m[2];
        s0 += -bz2 * q2 * fb1 + (-bx2 * q3 + bz2 * q1) * fb2 + bx2 * q2 * fb3;
        s1 += bz2 * q3 * fb1 + (bx2 * q2 + bz2 * q0) * fb2 + (bx2 * q3 - T(2) * bz2 * q1) * fb3;
        s2 += (-T(2) * bx2 * q2 - bz2 * q0) * fb1 + (bx2 * q1 + bz2 * q3) * fb2 +
              (bx2 * q0 - T(2) * bz2 * q2) * fb3;
        s3 += (-T(2) * bx2 * q3 + bz2 * q1) * fb1 + (-bx2 * q0 + bz2 * q2) * fb2 + bx2 * q1 * fb3;
      }
      const T sn = std::sqrt(s0 * s0 + s1 * s1 + s2 * s2 + s3 * s3);
      if (sn > T(0)) {
        const T beta = T(p_.beta);
        d0 -= beta * s0 / sn;
        d1 -= beta * s1 / sn;
        d2 -= beta * s2 / sn;
        d3 -= beta * s3 / sn;
      }
    }
    q0 += d0 * dt;
    q1 += d1 * dt;
    q2 += d2 * dt;
    q3 += d3 * dt;
    st_.q = math::quat_normalized(Quat<T>(q0, q1, q2, q3));
  }

  MadgwickParams p_;
  InputGate<T> gate_;  // its limits; its state is st_.gate
  MadgwickState<T> st_;
};

}  // namespace mimu::fusion
