#include "mimu/sim/turntable.hpp"

#include <algorithm>
#include <cmath>

namespace mimu::sim {
namespace {

// Angle and rate of one spin, tau seconds after it starts: rate w s(u) up the
// ramp, w on the plateau, w (1 - s(u)) down (s the minimum-jerk profile, so
// the angular acceleration is continuous).
void spin_angle(const TurntableSpin& s, double tau, double& angle, double& rate) {
  const double w = s.rate_rad_s, tr = s.ramp_s, th = s.hold_s;
  if (tau <= 0) {
    angle = rate = 0;
  } else if (tau < tr) {
    const double u = tau / tr;
    angle = w * tr * min_jerk_integral(u);
    rate = w * min_jerk(u).s;
  } else if (tau < tr + th) {
    angle = w * (0.5 * tr + (tau - tr));
    rate = w;
  } else {
    const double u = std::min((tau - tr - th) / tr, 1.0);
    angle = w * (0.5 * tr + th + tr * (u - min_jerk_integral(u)));
    rate = w * (1.0 - min_jerk(u).s);
  }
}

double spin_length(const TurntableSpin& s) {
  return 2 * s.ramp_s + s.hold_s + s.rest_s;
}

}  // namespace

TurntableMotion::TurntableMotion(std::vector<TurntableSpin> spins, double initial_rest_s,
                                 const Quat& q0, const Vec3& position)
    : q0_(q0), pos_(position) {
  double t = initial_rest_s;
  Quat q = q0;
  for (auto& s : spins) {
    s.axis.normalize();
    steps_.push_back({s, t, q});
    double angle = 0, rate = 0;
    spin_angle(s, 2 * s.ramp_s + s.hold_s, angle, rate);
    q = compose(fixed_rotation(q), axis_rotation(s.axis, angle, 0)).q;
    t += spin_length(s);
  }
  end_ = t;
}

RotState TurntableMotion::rotation(double t) const {
  if (steps_.empty() || t < steps_.front().t0) return fixed_rotation(q0_);
  auto it = std::upper_bound(steps_.begin(), steps_.end(), t,
                             [](double v, const Step& s) { return v < s.t0; });
  const Step& s = *(it - 1);
  double angle = 0, rate = 0;
  spin_angle(s.spin, t - s.t0, angle, rate);
  return compose(fixed_rotation(s.q_start), axis_rotation(s.spin.axis, angle, rate));
}

std::vector<TurntablePlateau> TurntableMotion::plateaus(double margin_s) const {
  std::vector<TurntablePlateau> out;
  for (const auto& s : steps_) {
    const double a = s.t0 + s.spin.ramp_s + margin_s;
    const double b = s.t0 + s.spin.ramp_s + s.spin.hold_s - margin_s;
    if (b > a) out.push_back({a, b, s.spin.axis * s.spin.rate_rad_s});
  }
  return out;
}

std::vector<TurntableSpin> TurntableMotion::six_axis_schedule(double rate_a, double rate_b) {
  std::vector<TurntableSpin> v;
  for (double r : {rate_a, rate_b})
    for (int axis = 0; axis < 3; ++axis)
      for (double sign : {1.0, -1.0}) {
        TurntableSpin s;
        s.axis = Vec3::Unit(axis);
        s.rate_rad_s = sign * r;
        v.push_back(s);
      }
  return v;
}

}  // namespace mimu::sim
