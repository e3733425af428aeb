// Rigid-body kinematics with exact angular rates, the building blocks of the
// simulator's trajectories.
//
// A RotState holds an orientation q (sensor/body to ENU, the project's
// convention) together with its body-frame angular rate w, so that
// dq/dt = 1/2 q (x) [0, w]. Every trajectory is built by composing such
// states, each with an analytic rate, so the rate the gyro sees is exactly the
// derivative of the orientation (the simulator checks this by integrating w at
// a high internal rate and comparing with q; sim_test checks it again).
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "mimu/math/quaternion.hpp"

namespace mimu::sim {

using Vec3 = Eigen::Vector3d;
using Quat = Eigen::Vector4d;
using Mat3 = Eigen::Matrix3d;

struct RotState {
  Quat q = Quat(1, 0, 0, 0);
  Vec3 w = Vec3::Zero();  // body-frame angular rate, rad/s
};

/// a (x) b: rotation b expressed in (and following) frame a. The body rate of
/// the product is b's rate plus a's rate seen from b's frame.
inline RotState compose(const RotState& a, const RotState& b) {
  RotState r;
  r.q = math::quat_multiply<double>(a.q, b.q);
  r.w = math::rotate_inverse<double>(b.q, a.w) + b.w;
  return r;
}

/// A constant rotation (zero rate).
inline RotState fixed_rotation(const Quat& q) {
  return RotState{q, Vec3::Zero()};
}

/// Rotation by angle(t) about a fixed unit axis, with angle rate da.
inline RotState axis_rotation(const Vec3& unit_axis, double angle, double da) {
  const double h = 0.5 * angle;
  const Vec3 v = unit_axis * std::sin(h);
  return RotState{Quat(std::cos(h), v[0], v[1], v[2]), unit_axis * da};
}

/// exp(theta) for a rotation vector theta(t) with derivative dtheta: the body
/// rate is J_r(theta) dtheta, with J_r the right Jacobian of SO(3).
inline RotState rotation_vector_state(const Vec3& theta, const Vec3& dtheta) {
  RotState r;
  r.q = math::quat_from_rotation_vector<double>(theta);
  const double a = theta.norm();
  const Mat3 k = math::skew<double>(theta);
  Mat3 jr;
  if (a < 1e-6) {
    // Series of the coefficients below; exact to O(a^2).
    jr = Mat3::Identity() - 0.5 * k + (1.0 / 6.0) * k * k;
  } else {
    const double a2 = a * a;
    jr = Mat3::Identity() - ((1.0 - std::cos(a)) / a2) * k + ((a - std::sin(a)) / (a2 * a)) * k * k;
  }
  r.w = jr * dtheta;
  return r;
}

/// Minimum-jerk profile (Flash & Hogan): s(0) = 0, s(1) = 1, zero first and
/// second derivative at both ends; the shape of voluntary reaching movements.
struct Profile {
  double s = 0, ds = 0, dds = 0;  // value and derivatives with respect to u
};

inline Profile min_jerk(double u) {
  if (u <= 0.0) return {0, 0, 0};
  if (u >= 1.0) return {1, 0, 0};
  const double u2 = u * u, u3 = u2 * u;
  return {u3 * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - 2.0 * u + u2),
          60.0 * u * (1.0 - 3.0 * u + 2.0 * u2)};
}

/// Integral of min_jerk over [0, u] (for speeds ramped by it).
inline double min_jerk_integral(double u) {
  if (u <= 0.0) return 0.0;
  if (u >= 1.0) return 0.5 + (u - 1.0);
  const double u4 = u * u * u * u;
  return u4 * (2.5 - 3.0 * u + u * u);
}

}  // namespace mimu::sim
