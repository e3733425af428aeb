// Quaternion helpers on Eigen, in the project's one convention.
//
// A quaternion is an Eigen 4-vector [w, x, y, z]. It gives the orientation of
// the sensor frame S relative to the earth frame E: it rotates sensor-frame
// vectors into the earth frame, v_E = q (x) v_S (x) q*. The product (x) is the
// Hamilton product. We keep plain 4-vectors (not Eigen::Quaternion, whose
// storage order is x, y, z, w) because the filters differentiate with respect
// to the four components and need the left/right product matrices.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace mimu::math {

template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using Quat = Eigen::Matrix<T, 4, 1>;  // [w, x, y, z]
template <typename T>
using Mat3 = Eigen::Matrix<T, 3, 3>;
template <typename T>
using Mat4 = Eigen::Matrix<T, 4, 4>;

template <typename T>
Quat<T> identity_quat() {
  return Quat<T>(T(1), T(0), T(0), T(0));
}

/// Hamilton product a (x) b.
template <typename T>
Quat<T> quat_multiply(const Quat<T>& a, const Quat<T>& b) {
  return Quat<T>(a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                 a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                 a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                 a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]);
}

template <typename T>
Quat<T> quat_conjugate(const Quat<T>& q) {
  return Quat<T>(q[0], -q[1], -q[2], -q[3]);
}

/// Unit quaternion; the identity when q has no usable norm.
template <typename T>
Quat<T> quat_normalized(const Quat<T>& q) {
  const T n = q.norm();
  if (!(n > T(0)) || !std::isfinite(n)) return identity_quat<T>();
  return q / n;
}

/// L(a) with a (x) b = L(a) b.
template <typename T>
Mat4<T> quat_left_matrix(const Quat<T>& a) {
  Mat4<T> m;
  m << a[0], -a[1], -a[2], -a[3],  //
      a[1], a[0], -a[3], a[2],     //
      a[2], a[3], a[0], -a[1],     //
      a[3], -a[2], a[1], a[0];
  return m;
}

/// R(b) with a (x) b = R(b) a.
template <typename T>
Mat4<T> quat_right_matrix(const Quat<T>& b) {
  Mat4<T> m;
  m << b[0], -b[1], -b[2], -b[3],  //
      b[1], b[0], b[3], -b[2],     //
      b[2], -b[3], b[0], b[1],     //
      b[3], b[2], -b[1], b[0];
  return m;
}

/// Rotation matrix C(q) with v_E = C(q) v_S (q need not be exactly unit: the
/// quadratic form is used as is, which is what the filters' Jacobians assume).
template <typename T>
Mat3<T> rotation_matrix(const Quat<T>& q) {
  const T w = q[0], x = q[1], y = q[2], z = q[3];
  Mat3<T> c;
  c << w * w + x * x - y * y - z * z, T(2) * (x * y - w * z), T(2) * (x * z + w * y),  //
      T(2) * (x * y + w * z), w * w - x * x + y * y - z * z, T(2) * (y * z - w * x),   //
      T(2) * (x * z - w * y), T(2) * (y * z + w * x), w * w - x * x - y * y + z * z;
  return c;
}

/// Sensor-frame vector into the earth frame: q (x) v (x) q*.
template <typename T>
Vec3<T> rotate(const Quat<T>& q, const Vec3<T>& v) {
  return rotation_matrix(q) * v;
}

/// Earth-frame vector into the sensor frame: q* (x) v (x) q.
template <typename T>
Vec3<T> rotate_inverse(const Quat<T>& q, const Vec3<T>& v) {
  return rotation_matrix(q).transpose() * v;
}

/// Jacobian d(C(q)^T v)/dq (3x4) for a fixed earth-frame vector v: the
/// measurement Jacobian H of the filters (Eq. 11 and its magnetometer form).
template <typename T>
Eigen::Matrix<T, 3, 4> rotate_inverse_jacobian(const Quat<T>& q, const Vec3<T>& v) {
  const T w = q[0], x = q[1], y = q[2], z = q[3];
  const T a = v[0], b = v[1], c = v[2];
  Eigen::Matrix<T, 3, 4> h;
  // Row i is the gradient of (C^T v)_i = sum_j C_ji v_j.
  h(0, 0) = T(2) * (w * a + z * b - y * c);
  h(0, 1) = T(2) * (x * a + y * b + z * c);
  h(0, 2) = T(2) * (-y * a + x * b - w * c);
  h(0, 3) = T(2) * (-z * a + w * b + x * c);
  h(1, 0) = T(2) * (-z * a + w * b + x * c);
  h(1, 1) = T(2) * (y * a - x * b + w * c);
  h(1, 2) = T(2) * (x * a + y * b + z * c);
  h(1, 3) = T(2) * (-w * a - z * b + y * c);
  h(2, 0) = T(2) * (y * a - x * b + w * c);
  h(2, 1) = T(2) * (z * a - w * b - x * c);
  h(2, 2) = T(2) * (w * a + z * b - y * c);
  h(2, 3) = T(2) * (x * a + y * b + z * c);
  return h;
}

/// Exponential map of a rotation vector (axis * angle): the paper's q_delta of
/// Eq. 8 is quat_from_rotation_vector(omega_bar * dt).
template <typename T>
Quat<T> quat_from_rotation_vector(const Vec3<T>& rv) {
  const T angle = rv.norm();
  if (angle < T(1e-12)) {
    // Second-order series keeps the result unit to rounding for tiny angles.
    const Vec3<T> h = rv / T(2);
    return quat_normalized(Quat<T>(T(1) - h.squaredNorm() / T(2), h[0], h[1], h[2]));
  }
  const T s = std::sin(angle / T(2)) / angle;
  return Quat<T>(std::cos(angle / T(2)), rv[0] * s, rv[1] * s, rv[2] * s);
}

/// Rotation vector (axis * angle, angle in [0, pi]) of a unit quaternion.
template <typename T>
Vec3<T> quat_to_rotation_vector(const Quat<T>& q_in) {
  Quat<T> q = q_in[0] < T(0) ? Quat<T>(-q_in) : q_in;
  const T vn = q.template tail<3>().norm();
  if (vn < T(1e-12)) return T(2) * q.template tail<3>();
  const T angle = T(2) * std::atan2(vn, q[0]);
  return q.template tail<3>() * (angle / vn);
}

/// Unit quaternion from a proper rotation matrix (sensor to earth), robust for
/// all angles (largest-diagonal branch).
template <typename T>
Quat<T> quat_from_rotation_matrix(const Mat3<T>& c) {
  const T tr = c.trace();
  Quat<T> q;
  if (tr > c(0, 0) && tr > c(1, 1) && tr > c(2, 2)) {
    const T s = std::sqrt(T(1) + tr) * T(2);
    q << s / T(4), (c(2, 1) - c(1, 2)) / s, (c(0, 2) - c(2, 0)) / s, (c(1, 0) - c(0, 1)) / s;
  } else if (c(0, 0) > c(1, 1) && c(0, 0) > c(2, 2)) {
    const T s = std::sqrt(T(1) + c(0, 0) - c(1, 1) - c(2, 2)) * T(2);
    q << (c(2, 1) - c(1, 2)) / s, s / T(4), (c(0, 1) + c(1, 0)) / s, (c(0, 2) + c(2, 0)) / s;
  } else if (c(1, 1) > c(2, 2)) {
    const T s = std::sqrt(T(1) + c(1, 1) - c(0, 0) - c(2, 2)) * T(2);
    q << (c(0, 2) - c(2, 0)) / s, (c(0, 1) + c(1, 0)) / s, s / T(4), (c(1, 2) + c(2, 1)) / s;
  } else {
    const T s = std::sqrt(T(1) + c(2, 2) - c(0, 0) - c(1, 1)) * T(2);
    q << (c(1, 0) - c(0, 1)) / s, (c(0, 2) + c(2, 0)) / s, (c(1, 2) + c(2, 1)) / s, s / T(4);
  }
  if (q[0] < T(0)) q = -q;
  return quat_normalized(q);
}

/// Angle (rad, in [0, pi]) of the rotation between two unit quaternions.
template <typename T>
T quat_angle_between(const Quat<T>& a, const Quat<T>& b) {
  // atan2 of the relative rotation's parts keeps full precision at small
  // angles, where 2 acos(|a . b|) loses half the digits.
  const Quat<T> d = quat_multiply(a, quat_conjugate(b));
  return T(2) * std::atan2(d.template tail<3>().norm(), std::abs(d[0]));
}

template <typename T>
Mat3<T> skew(const Vec3<T>& v) {
  Mat3<T> m;
  m << T(0), -v[2], v[1], v[2], T(0), -v[0], -v[1], v[0], T(0);
  return m;
}

}  // namespace mimu::math
