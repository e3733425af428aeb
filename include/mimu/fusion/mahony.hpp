// Mahony's explicit complementary filter with magnetometer (the widely used
// C implementation's form), a baseline for side-by-side figures. Works in NWU
// internally as that code does; reports orientation relative to ENU.
#pragma once

#include <cmath>

#include "mimu/fusion/filter.hpp"
#include "mimu/fusion/madgwick.hpp"

namespace mimu::fusion {

struct MahonyParams {
  double kp = 0.74;    // proportional gain; enters the update as 2 kp (BROAD's best value)
  double ki = 0.0012;  // integral gain; enters the update as 2 ki
  bool start_from_first_sample = true;
  // BROAD's start recipe instead of TRIAD: only for reproducing BROAD's
  // published figures (config/mahony_broad.json), see MadgwickParams.
  bool broad_start = false;
};

/// Everything of Mahony's filter that changes while it runs.
template <typename T>
struct MahonyState {
  typename InputGate<T>::State gate;
  Quat<T> q = math::identity_quat<T>();  // sensor -> NWU
  Vec3<T> integral = Vec3<T>::Zero();    // integral feedback, rad/s
  bool started = false;
  std::uint32_t flags = 0;
};

template <typename T>
class Mahony final : public OrientationFilter<T> {
 public:
  explicit Mahony(MahonyParams p = {}) : p_(p) {}

  void reset() override { st_ = {}; }
  const char* name() const override { return "mahony"; }
  bool initialised() const override { return st_.started; }
  Quat<T> quaternion() const override { return nwu_to_enu(st_.q); }
  std::uint32_t flags() const override { return st_.flags; }
  const MahonyParams& params() const { return p_; }
  const MahonyState<T>& state() const { return st_; }
  void set_state(const MahonyState<T>& st) { st_ = st; }
  void visit_internal_states(StateVisitor<T>& v) const override {
    v.vector("integral_feedback", st_.integral);  // rad/s
  }

  void update(const ImuSample<T>& s) override {
    const auto g = gate_.check(s, st_.gate);
    st_.flags = g.flags;
    if (!g.use_gyr) return;
    if (!st_.started) {
      st_.started = true;
      if (p_.start_from_first_sample && g.use_acc && g.use_mag)
        st_.q =
            p_.broad_start ? broad_start_quaternion(s.acc, s.mag) : start_triad_nwu(s.acc, s.mag);
      return;
    }
    Vec3<T> w = s.gyr;
    if (g.use_acc) {
      const Vec3<T> a = s.acc / s.acc.norm();
      const T q0 = st_.q[0], q1 = st_.q[1], q2 = st_.q[2], q3 = st_.q[3];
      // Half the estimated gravity direction in the sensor frame.
      const Vec3<T> half_v(q1 * q3 - q0 * q2, q0 * q1 + q2 * q3, q0 * q0 - T(0.5) + q3 * q3);
      Vec3<T> half_e = a.cross(half_v);
      if (g.use_mag) {
        const Vec3<T> m = s.mag / s.mag.norm();
        const Vec3<T> h = math::rotate(st_.q, m);
        const T bx = std::sqrt(h[0] * h[0] + h[1] * h[1]);
        const T bz = h[2];
        // Half the estimated field direction in the sensor frame.
        const Vec3<T> half_w(bx * (T(0.5) - q2 * q2 - q3 * q3) + bz * (q1 * q3 - q0 * q2),
                             bx * (q1 * q2 - q0 * q3) + bz * (q0 * q1 + q2 * q3),
                             bx * (q0 * q2 + q1 * q3) + bz * (T(0.5) - q1 * q1 - q2 * q2));
        half_e += m.cross(half_w);
      }
      if (p_.ki > 0) {
        st_.integral += T(2 * p_.ki) * half_e * g.dt;
        w += st_.integral;
      } else {
        st_.integral.setZero();
      }
      w += T(2 * p_.kp) * half_e;
    }
    const Vec3<T> hw = w * (T(0.5) * g.dt);
    const T q0 = st_.q[0], q1 = st_.q[1], q2 = st_.q[2], q3 = st_.q[3];
    st_.q = math::quat_normalized(Quat<T>(
        q0 + (-q1 * hw[0] - q2 * hw[1] - q3 * hw[2]), q1 + (q0 * hw[0] + q2 * hw[2] - q3 * hw[1]),
        q2 + (q0 * hw[1] - q1 * hw[2] + q3 * hw[0]), q3 + (q0 * hw[2] + q1 * hw[1] - q2 * hw[0])));
  }

 private:
  MahonyParams p_;
  InputGate<T> gate_;  // its limits; its state is st_.gate
  MahonyState<T> st_;
};

}  // namespace mimu::fusion
